"""Barometer: static pressure from altitude by the ISA troposphere formula, noise, temperature.

    p = p0 (1 − L h / T0)^5.2561 + p_off + σ_p z,     L = 0.0065 K/m
    T = T0 − L h  (reported in °C, plus σ_T z)

h is the altitude above mean sea level (m): the start point's ``ground_altitude`` plus the
vehicle's height −p_w[2]; p0 = 101325 Pa and T0 = 288.15 K are the sea-level reference values
(BaroConfig). The exponent 5.2561 = g M / (R L). :func:`altitude_from_pressure` is the exact
inverse, ``h = (T0 / L) (1 − (p / p0)^(1/5.2561))``, which the companion needs too.
"""

from __future__ import annotations

from mavhil.atmosphere import EXPONENT, LAPSE_RATE, altitude_from_pressure, pressure_from_altitude
from mavhil.measurements import BaroSample
from sitl.sensors.config import BaroConfig

__all__ = ["Barometer", "pressure_from_altitude", "altitude_from_pressure", "LAPSE_RATE",
           "EXPONENT"]

class Barometer:
    """Static-pressure sensor; ``measure`` returns one BaroSample (Pa, °C)."""

    def __init__(self, config: BaroConfig):
        self.config = config

    def measure(self, t: float, height: float, z_p: float, z_t: float) -> BaroSample:
        """Sample at time t (s) for a height height (m, −p_w[2]) above the start point."""
        c = self.config
        h = c.ground_altitude + height
        p = pressure_from_altitude(h, c.p0, c.T0) + c.offset + c.noise * z_p
        temp = c.T0 - LAPSE_RATE * h - 273.15 + c.temperature_noise * z_t
        return BaroSample(t=t, pressure=p, temperature=temp)
