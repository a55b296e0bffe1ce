"""Tilt from GPS velocity, delay-aligned: the multirotor-safe substitute for "f ≈ −g".

Over a baseline ``[t1, t2]`` of GPS measurement times (GpsSample.t, not arrival), the velocity
change predicted from the accelerometer is ``F + g Δt`` with ``F = ∫ R̂ f_b dt`` (world NED,
accumulated with the estimate at the time). A world attitude error δθ (``R = exp([δθ]×) R̂``)
adds ``δθ × F``, so the GPS residual ``e = Δv_gps − (F + g Δt)`` gives
``δθ⊥ = F × e / |F|²`` — the tilt error, whatever the vehicle's acceleration, since the
acceleration is in both sides. The component along F (mostly heading) is unobservable here.
"""

from __future__ import annotations

import math
from collections import deque

from companion.estimators.base import GRAVITY, finite
from mavhil.geometry import quat_rotate
from mavhil.measurements import GpsSample

__all__ = ["VelocityMatcher"]


class VelocityMatcher:
    def __init__(self, baseline: float = 1.0, gravity: float = GRAVITY, history: int = 200):
        self.baseline = baseline
        self.gravity = gravity
        self._s = (0.0, 0.0, 0.0)
        self._s_hist: deque = deque(maxlen=history)  # (t, Sx, Sy, Sz)
        self._gps_hist: deque = deque(maxlen=60)  # (t, v_w)
        self._last_t = -math.inf
        self.rejected = 0

    def record(self, t: float, q_wb, f_b, dt: float) -> None:
        """Accumulate ``∫ R̂ f dt`` up to IMU time t (s)."""
        fw = quat_rotate(q_wb, f_b)
        s = self._s
        self._s = (s[0] + fw[0] * dt, s[1] + fw[1] * dt, s[2] + fw[2] * dt)
        self._s_hist.append((t, *self._s))

    def gps(self, gps: GpsSample):
        """δθ⊥ (world rotation vector, rad) from this sample, or None (no baseline yet / bad)."""
        horizontal = gps.v_w[:2]
        if not (gps.fix and finite(horizontal) and math.isfinite(gps.t)) or \
                max(abs(v) for v in horizontal) > 100.0:
            self.rejected += 1
            return None
        if gps.t <= self._last_t:
            return None
        self._last_t = gps.t
        hist = self._gps_hist
        hist.append((gps.t, gps.v_w))
        base = self.baseline
        old = None
        for t1, v1 in hist:
            if gps.t - t1 <= base * 1.25:
                if gps.t - t1 >= base * 0.5:
                    old = (t1, v1)
                break
        if old is None:
            return None
        s1 = self._interp(old[0])
        s2 = self._interp(gps.t)
        if s1 is None or s2 is None:
            return None
        t1, v1 = old
        dt = gps.t - t1
        fx, fy, fz = s2[0] - s1[0], s2[1] - s1[1], s2[2] - s1[2]
        ex = (gps.v_w[0] - v1[0]) - fx
        ey = (gps.v_w[1] - v1[1]) - fy
        # without a vertical speed (GPS_RAW_INT has none) take the vertical residual as zero:
        # with F nearly vertical it barely moves the tilt (δθ = F × e / |F|²)
        ez = (gps.v_w[2] - v1[2]) - (fz + self.gravity * dt)
        if not math.isfinite(ez):
            ez = 0.0
        f2 = fx * fx + fy * fy + fz * fz
        if f2 < (0.3 * self.gravity * dt) ** 2:
            return None
        lim = 0.5
        d = ((fy * ez - fz * ey) / f2, (fz * ex - fx * ez) / f2, (fx * ey - fy * ex) / f2)
        return tuple(min(lim, max(-lim, c)) for c in d)

    def noise(self, sigma_v: float) -> float:
        """1σ of δθ (rad) for a GPS velocity 1σ ``sigma_v`` (m/s) over the baseline."""
        return math.sqrt(2.0) * sigma_v / (self.gravity * self.baseline)

    def _interp(self, t: float):
        hist = self._s_hist
        if not hist or t < hist[0][0] or t > hist[-1][0] + 0.05:
            return None
        prev = hist[0]
        for item in reversed(hist):
            if item[0] <= t:
                prev = item
                break
            nxt = item
        else:
            return None
        if prev is hist[-1]:
            return prev[1:]
        a = (t - prev[0]) / (nxt[0] - prev[0])
        return tuple(prev[i] + a * (nxt[i] - prev[i]) for i in (1, 2, 3))
