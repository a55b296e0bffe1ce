"""The ISA troposphere's barometric formula, shared by the plant's barometer and the estimators.

    p = p0 (1 − L h / T0)^5.2561,   L = 0.0065 K/m,  5.2561 = g M / (R L)

with p0 the pressure and T0 the temperature at the reference level (default ISA sea level,
101325 Pa and 288.15 K); h in metres above that level, p in Pa.
"""

from __future__ import annotations

__all__ = ["pressure_from_altitude", "altitude_from_pressure", "LAPSE_RATE", "EXPONENT"]

LAPSE_RATE = 0.0065  # K/m, ISA troposphere
EXPONENT = 5.2561  # g M / (R L)


def pressure_from_altitude(h: float, p0: float = 101325.0, T0: float = 288.15) -> float:
    """Static pressure (Pa) at altitude h (m above the p0 reference level)."""
    return p0 * (1.0 - LAPSE_RATE * h / T0) ** EXPONENT


def altitude_from_pressure(p: float, p0: float = 101325.0, T0: float = 288.15) -> float:
    """Altitude (m above the p0 reference level) at static pressure p (Pa); inverse of
    :func:`pressure_from_altitude`."""
    return (T0 / LAPSE_RATE) * (1.0 - (p / p0) ** (1.0 / EXPONENT))
