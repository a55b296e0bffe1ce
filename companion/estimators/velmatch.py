"""Tilt from GPS velocity, delay-aligned: the multirotor-safe substitute for "f ≈ −g".

Over a baseline ``[t1, t2]`` of GPS measurement times (GpsSample.t, not arrival), the velocity
change predicted from the accelerometer is ``F + g Δt`` with ``F = ∫ R̂ f_b dt`` (world NED,
accumulated with the estimate at the time). A world attitude error δθ (``R = exp([δθ]×) R̂``)
adds ``δθ × F``, so the GPS residual ``e = Δv_gps − (F + g Δt)`` gives
``δθ⊥ = F × e / |F|²`` — the tilt error, whatever the vehicle's acceleration, since the
acceleration is in both sides. The component along F (mostly heading) is unobservable here.

That is the small-angle form, clamped (0.5 rad a component): what a filter steers by. A filter
that has lost its attitude (started in flight at identity with the vehicle at π/4, where the
accelerometer reads thrust and agrees with any estimate) re-aligns in one step instead. The
estimate's world is the true one turned by a constant E (``R̂ = E R``, both turned by the same
gyro), so ``F = E F_true`` with ``F_true = Δv_gps − g Δt``, and the field the estimate sees,
``R̂ m_b = E m_w``. :meth:`VelocityMatcher.realigned` solves the two pairs by TRIAD — F onto
``F_true`` exactly (the tilt), ``R̂ m_b`` onto ``m_w`` only about it — and returns
``E⁻¹ ⊗ q̂``; without a field reading, the shortest rotation of F onto ``F_true``. When the
vehicle is tilted, F is too, so the rotation about F the match cannot see mixes tilt and
heading: the field is what resolves it.
"""

from __future__ import annotations

import math
from collections import deque

from companion.estimators.base import GRAVITY, finite
from companion.estimators.quest import triad
from mavhil.geometry import quat_canonical, quat_mul, quat_normalize, quat_rotate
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
        # the last match, world NED (m/s): F = ∫ R̂ f dt and what GPS says it was, Δv − g Δt
        self.force = (0.0, 0.0, 0.0)
        self.force_true = (0.0, 0.0, 0.0)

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
        self.force, self.force_true = (fx, fy, fz), (fx + ex, fy + ey, fz + ez)
        lim = 0.5
        d = ((fy * ez - fz * ey) / f2, (fz * ex - fx * ez) / f2, (fx * ey - fy * ex) / f2)
        return tuple(min(lim, max(-lim, c)) for c in d)

    def mismatch_deg(self) -> float:
        """The angle between F and F_true of the last match, degrees."""
        a, b = self.force, self.force_true
        c = math.sqrt(sum(x * x for x in _cross(a, b)))
        return math.degrees(math.atan2(c, sum(x * y for x, y in zip(a, b))))

    def realigned(self, q_wb, m_b=None, m_w=None):
        """The attitude the last match says, from the estimate ``q_wb`` it was integrated with
        and a field reading ``m_b`` (body) of ``m_w`` (world), or None (module docstring)."""
        if m_b is not None and m_w is not None and finite(m_b) and any(m_b):
            try:
                e_inv = triad(self.force, quat_rotate(q_wb, m_b), self.force_true, m_w)
            except ValueError:  # the field along F
                e_inv = _shortest(self.force, self.force_true)
        else:
            e_inv = _shortest(self.force, self.force_true)
        return quat_canonical(quat_normalize(quat_mul(e_inv, q_wb)))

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


def _cross(a, b) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _shortest(a, b) -> tuple[float, float, float, float]:
    """The quaternion of the shortest rotation turning the direction of a onto that of b."""
    na = math.sqrt(sum(x * x for x in a))
    nb = math.sqrt(sum(x * x for x in b))
    c = _cross(a, b)
    w = na * nb + sum(x * y for x, y in zip(a, b))
    return quat_normalize((w, c[0], c[1], c[2])) if w > 1e-12 * na * nb else (1.0, 0.0, 0.0, 0.0)
