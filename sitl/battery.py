"""LiPo battery: open-circuit voltage falling with state of charge, sag under load.

Model (the issue's "battery voltage that sags with load"; DESIGN.md, Models):

    OCV(soc) = cells · [v_empty + (v_full − v_empty) g(soc)]       V
    V        = OCV − I R_internal                                  V, at the terminals
    soc'     = −I / (3.6 capacity_mah)                             1/s

``g`` is a normalised LiPo discharge curve (steep below 10 % and above 90 %, flat between;
the shape of a typical cell at low C-rate, 3.27 V … 4.20 V, rescaled to the spec's empty/full).
The motors draw electrical power ``P`` (W), so ``V I = P`` and V solves
``V² − OCV V + R P = 0``: ``V = (OCV + √(OCV² − 4 R P)) / 2``. Past the pack's maximum power
(``OCV² < 4 R P``) the voltage collapses to ``OCV / 2``, the most it can deliver.
"""

from __future__ import annotations

import math
from bisect import bisect_right

from mavhil.airframe import BatterySpec

__all__ = ["Battery", "open_circuit_fraction"]

# A typical LiPo cell at rest (soc → V), normalised to 0 … 1 between its empty and full voltage.
_SOC = (0.0, 0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 1.0)
_CELL = (3.27, 3.61, 3.69, 3.73, 3.77, 3.79, 3.82, 3.87, 3.93, 4.00, 4.08, 4.20)
_G = tuple((v - _CELL[0]) / (_CELL[-1] - _CELL[0]) for v in _CELL)


def open_circuit_fraction(soc: float) -> float:
    """g(soc) ∈ [0, 1]: where the open-circuit voltage sits between empty (0) and full (1)."""
    if soc <= 0.0:
        return 0.0
    if soc >= 1.0:
        return 1.0
    i = bisect_right(_SOC, soc) - 1
    s0, s1 = _SOC[i], _SOC[i + 1]
    return _G[i] + (_G[i + 1] - _G[i]) * (soc - s0) / (s1 - s0)


class Battery:
    """A battery pack integrated at the physics rate.

    ``update(power, dt)`` draws ``power`` watts (electrical) for ``dt`` seconds; afterwards
    ``voltage`` (V, terminals), ``current`` (A) and ``soc`` (0..1) describe the pack.
    """

    def __init__(self, spec: BatterySpec, soc: float = 1.0):
        if not 0.0 <= soc <= 1.0:
            raise ValueError(f"battery soc must be within [0, 1], got {soc!r}")
        self.spec = spec
        self._v_empty = spec.cells * spec.cell_empty_v
        self._v_span = spec.cells * (spec.cell_full_v - spec.cell_empty_v)
        self._r = spec.r_internal
        self._per_coulomb = 1.0 / (3.6 * spec.capacity_mah)  # soc per ampere-second
        self.soc = soc
        self._lo = self._hi = 0.0  # the curve segment [lo, hi) that _a + _b soc describes
        self._a = self._b = 0.0
        self.current = 0.0
        self.voltage = self.ocv()

    def ocv(self) -> float:
        """Open-circuit voltage (V) at the present state of charge."""
        soc = self.soc
        if not self._lo <= soc < self._hi:
            self._segment(soc)
        return self._a + self._b * soc

    def _segment(self, soc: float) -> None:
        """Cache the linear piece of the OCV curve around ``soc`` (ends: flat)."""
        self._lo, self._hi, self._a, self._b = self.segment(soc)

    def segment(self, soc: float) -> tuple[float, float, float, float]:
        """The linear piece ``OCV = a + b soc`` on ``[lo, hi)`` around ``soc`` (ends: flat):
        ``(lo, hi, a, b)``."""
        if soc >= 1.0:
            return 1.0, math.inf, self._v_empty + self._v_span, 0.0
        if soc < 0.0:
            return -math.inf, 0.0, self._v_empty, 0.0
        i = bisect_right(_SOC, soc) - 1
        s0, s1 = _SOC[i], _SOC[i + 1]
        b = self._v_span * (_G[i + 1] - _G[i]) / (s1 - s0)
        return s0, s1, self._v_empty + self._v_span * _G[i] - b * s0, b

    def update(self, power: float, dt: float) -> None:
        """Deliver ``power`` W for ``dt`` s: terminal voltage, current, then soc."""
        ocv = self.ocv()
        if power <= 0.0:
            v, i = ocv, 0.0
        elif self._r == 0.0:
            v, i = ocv, power / ocv
        else:
            disc = ocv * ocv - 4.0 * self._r * power
            v = 0.5 * (ocv + math.sqrt(disc)) if disc > 0.0 else 0.5 * ocv
            i = (ocv - v) / self._r
        self.voltage, self.current = v, i
        soc = self.soc - i * dt * self._per_coulomb
        self.soc = soc if soc > 0.0 else 0.0
