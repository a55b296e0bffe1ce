"""Ultrasound range finder looking along body +z (down) at flat ground (world z = 0).

    d = h / cos θ + σ_d z,     cos θ = R(q)[2][2] = 1 − 2 (q_x² + q_y²),    h = −p_w[2]

Tilt θ lengthens the slant range. The reading is valid only when cos θ > cos θ_max (beyond the
maximum incidence the echo misses the transducer) and min_range ≤ d ≤ max_range; otherwise
``valid`` is False and the distance is clamped to the nearer limit (max_range when the echo
is lost), as DISTANCE_SENSOR reports an out-of-range value.
"""

from __future__ import annotations

import math
from typing import Sequence

from mavhil.measurements import RangeSample
from sitl.sensors.config import RangeConfig

__all__ = ["RangeFinder"]


class RangeFinder:
    """Downward ultrasound sensor (m)."""

    def __init__(self, config: RangeConfig):
        self.config = config
        self._cos_max = math.cos(math.radians(config.max_incidence_deg))

    def measure(self, t: float, p_w: Sequence[float], q_wb: Sequence[float],
                z: float) -> RangeSample:
        """Sample at time t (s) for position p_w (m NED) and attitude q_wb; z: standard normal."""
        c = self.config
        _, x, y, _ = q_wb
        cos_tilt = 1.0 - 2.0 * (x * x + y * y)
        lo, hi = c.min_range, c.max_range
        if cos_tilt <= self._cos_max:
            return RangeSample(t=t, distance=hi, valid=False, min_range=lo, max_range=hi)
        d = max(-p_w[2], 0.0) / cos_tilt + c.noise * z
        if d < lo:
            return RangeSample(t=t, distance=lo, valid=False, min_range=lo, max_range=hi)
        if d > hi:
            return RangeSample(t=t, distance=hi, valid=False, min_range=lo, max_range=hi)
        return RangeSample(t=t, distance=d, valid=True, min_range=lo, max_range=hi)
