"""GPS receiver: position and velocity in the local NED frame, at a low rate, with a slowly
wandering error, white noise, and a latency between measurement and report.

    p̃_w(t_m) = p_w(t_m) + e(t_m) + σ_p z,     ṽ_w(t_m) = v_w(t_m) + σ_v z
    e_{k+1} = a e_k + σ_w √(τ/2 · (1 − a²)) z,  a = e^(−Δt/τ)            (first-order Gauss–Markov)

per axis, horizontal and vertical with their own σ (GpsConfig); with τ = ∞ the error is a
pure random walk ``e += σ_w √Δt z``, otherwise it starts at, and stays around, its stationary
spread σ_w √(τ/2). A measurement taken at t_m is reported at the first frame at or after
t_m + delay (delay ± a uniform jitter), so the sample's ``t`` is the measurement time and the
consumer knows how old it is. Without ``enabled`` (or before ``time_to_fix``) the receiver
still reports at its rate, with ``fix`` False, zero position and velocity, and 9999 m accuracy.
Positions are metres NED from the start point; the MAVLink edge converts to lat/lon/alt.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Sequence

import numpy as np

from mavhil.measurements import GpsSample
from sitl.sensors.config import GpsConfig
from sitl.sensors.schedule import Schedule

__all__ = ["Gps"]

_NO_FIX_ACC = 9999.0  # m


class Gps:
    """GPS with its own 5 Hz schedule and report queue. ``update`` once per frame needs 10
    standard normals: 3 white position, 3 error drive, 3 velocity, 1 for the delay jitter."""

    draws = 10

    def __init__(self, config: GpsConfig, rng: np.random.Generator):
        self.config = config
        self.schedule = Schedule(config.rate)
        c = config
        finite = math.isfinite(c.walk_tau)
        s_h = c.walk_h * math.sqrt(c.walk_tau / 2.0) if finite else 0.0
        s_v = c.walk_v * math.sqrt(c.walk_tau / 2.0) if finite else 0.0
        z0 = rng.standard_normal(3).tolist()  # drawn whatever σ (sitl/sensors/suite.py)
        self.error = [s_h * z0[0], s_h * z0[1], s_v * z0[2]]  # m, NED, current wander
        self._t_last: float | None = None
        self._queue: deque[tuple[float, GpsSample]] = deque()
        self._last_release = -math.inf

    def _advance(self, dt: float, z: Sequence[float]) -> None:
        c = self.config
        if dt <= 0.0:
            return
        if math.isfinite(c.walk_tau):
            a = math.exp(-dt / c.walk_tau)
            g = math.sqrt(c.walk_tau / 2.0 * (1.0 - a * a))
        else:
            a, g = 1.0, math.sqrt(dt)
        e = self.error
        e[0] = a * e[0] + c.walk_h * g * z[0]
        e[1] = a * e[1] + c.walk_h * g * z[1]
        e[2] = a * e[2] + c.walk_v * g * z[2]

    def _accuracy(self, t: float) -> tuple[float, float]:
        c = self.config
        if math.isfinite(c.walk_tau):
            var_h, var_v = c.walk_h ** 2 * c.walk_tau / 2.0, c.walk_v ** 2 * c.walk_tau / 2.0
        else:
            var_h, var_v = c.walk_h ** 2 * t, c.walk_v ** 2 * t
        return (max(math.sqrt(c.noise_h ** 2 + var_h), 0.01),
                max(math.sqrt(c.noise_v ** 2 + var_v), 0.01))

    def measure(self, t: float, p_w: Sequence[float], v_w: Sequence[float],
                z: Sequence[float]) -> GpsSample:
        """Take a measurement now (advancing the error since the last one) and queue it."""
        c = self.config
        self._advance(t - self._t_last if self._t_last is not None else 0.0, z[3:6])
        self._t_last = t
        if c.enabled and t + 1e-9 >= c.time_to_fix:
            e, h, v = self.error, c.noise_h, c.noise_v
            h_acc, v_acc = self._accuracy(t)
            sample = GpsSample(
                t=t,
                p_w=(p_w[0] + e[0] + h * z[0], p_w[1] + e[1] + h * z[1], p_w[2] + e[2] + v * z[2]),
                v_w=(v_w[0] + c.noise_vel * z[6], v_w[1] + c.noise_vel * z[7],
                     v_w[2] + c.noise_vel * z[8]),
                fix=True, h_acc=h_acc, v_acc=v_acc)
        else:
            sample = GpsSample(t=t, p_w=(0.0, 0.0, 0.0), v_w=(0.0, 0.0, 0.0), fix=False,
                               h_acc=_NO_FIX_ACC, v_acc=_NO_FIX_ACC)
        delay = c.delay
        if c.delay_jitter > 0.0:
            u = 0.5 * (1.0 + math.erf(z[9] / math.sqrt(2.0)))  # uniform (0, 1) from a normal
            delay += c.delay_jitter * (2.0 * u - 1.0)
        release = max(t + delay, self._last_release)  # reports never overtake each other
        self._last_release = release
        self._queue.append((release, sample))
        return sample

    def update(self, t: float, p_w: Sequence[float], v_w: Sequence[float],
               z: Sequence[float]) -> GpsSample | None:
        """Once per frame at time t: measure when due, then return the newest report whose
        release time has come (None if none)."""
        if self.schedule.due(t):
            self.measure(t, p_w, v_w, z)
        out = None
        q = self._queue
        while q and q[0][0] <= t + 1e-9:
            out = q.popleft()[1]
        return out
