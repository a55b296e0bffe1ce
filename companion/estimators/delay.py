"""Delay compensation: predict the estimate forward to the moment the next command acts.

The estimate describes the vehicle at the time ``t_e`` its sensors were sampled. The command
computed from it acts ``L`` later (the measured loop latency: downlink + computation + uplink),
and meanwhile the commands already sent but not yet applied keep acting. Commands are recorded
with the sample time they answered (the ``time_usec`` a setpoint carries, DESIGN.md §Time), so
a command answering sample ``t_i`` acts from ``t_i + L``.

Model (plain floats), over ``[t_e, t_e + L]`` in ``substep`` steps:
- moment actually applied ``M`` follows the command in effect, ``M_cmd(τ)`` = the newest
  command with ``t_i + L ≤ τ``, through the motors' first-order lag ``τ_m Ṁ + M = M_cmd``;
- body rates ``J ω̇ = M − ω × J ω`` (principal inertia ``J = diag(Ixx, Iyy, Izz)``, kg·m²);
- attitude ``q ← q ⊗ exp(ω h)``; position ``p ← p + v h`` when the estimate has them.
The moment already acting at ``t_e`` is taken as the command in effect then (``M_cmd(t_e)``),
or the moment the caller measured/estimated (``moment_now``).

The substep loop runs compiled when numba is there (delay_kernels.attitude: the same numbers,
bit for bit; it runs before every setpoint); :meth:`DelayCompensator._substeps` is the same loop
in plain floats. The commands are kept in a :class:`CommandHistory` the kernels read.
"""

from __future__ import annotations

import math
from bisect import bisect_right

import numpy as np

from companion.estimate import Estimate
from mavhil.geometry import quat_exp
from mavhil.jit import load_once

__all__ = ["CommandHistory", "DelayCompensator", "compiled_delay"]

Vec3 = tuple[float, float, float]


def compiled_delay():
    """companion/estimators/delay_kernels.py compiled and warmed up, or None (no numba,
    ``MAVHIL_JIT=0``, a failure): the compensators then run their Python loops."""
    return load_once("delay", _compile)


def _compile():
    from companion.estimators import delay_kernels as k  # imports numba
    times, values = np.zeros(2), np.zeros((2, 3))
    k.attitude(times, values, 0, 2, 1.0, 0.04, 8, 0.005, 0.1, False, 0.0, 0.0, 0.0, 0.1, 0.0,
               0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0)
    k.vertical(times, values[:, :1].copy(), 0, 2, 1.0, 0.04, 8, 0.005, 0.1, True, 1.0, 0.8,
               0.0, 0.0, 0.0)
    return k


class CommandHistory:
    """The newest ``size`` commands a compensator recorded, oldest first, as arrays the
    compiled loops read: ``times[lo:hi]`` (s, the sample each answered, non-decreasing) and
    ``values[lo:hi]`` (one row of ``width`` per command). The arrays hold twice ``size``, so
    the window slides along them and is copied back to the start once every ``size``
    commands, not at each."""

    def __init__(self, size: int, width: int):
        self.size, self.width = size, width
        self.times = np.zeros(2 * size)
        self.values = np.zeros((2 * size, width))
        self.lo = self.hi = 0
        # element writes through memoryviews: quicker than numpy's item assignment
        self._times = memoryview(self.times)
        self._flat = memoryview(self.values.reshape(-1))

    def __len__(self) -> int:
        return self.hi - self.lo

    def clear(self) -> None:
        self.lo = self.hi = 0

    @property
    def newest_time(self) -> float:
        return self._times[self.hi - 1]

    def append(self, t: float, values) -> None:
        lo, hi = self.lo, self.hi
        if hi == len(self.times):  # the end of the arrays: the window back to the start
            n = hi - lo
            self.times[:n] = self.times[lo:hi]
            self.values[:n] = self.values[lo:hi]
            lo, hi = 0, n
        self._times[hi] = t
        flat, i = self._flat, hi * self.width
        for v in values:
            flat[i] = v
            i += 1
        hi += 1
        self.lo, self.hi = max(lo, hi - self.size), hi

    def lists(self) -> tuple[list, list]:
        """(times, values) as lists of floats, for the Python loops."""
        lo, hi = self.lo, self.hi
        return self.times[lo:hi].tolist(), self.values[lo:hi].tolist()


class DelayCompensator:
    def __init__(self, inertia: Vec3, motor_tau: float = 0.05, substep: float = 0.002,
                 history: int = 64):
        if any(not (i > 0.0) for i in inertia):
            raise ValueError(f"inertia must be positive, got {inertia!r}")
        self.inertia = tuple(float(i) for i in inertia)
        self.motor_tau = motor_tau
        self.substep = substep
        self._cmds = CommandHistory(history, 3)  # (t_answered, moment_b)
        self._compiled = compiled_delay()

    def reset(self) -> None:
        self._cmds.clear()

    def record(self, t_answered: float, moment_b: Vec3) -> None:
        """A command (body moment, N·m) sent in answer to the sample taken at t_answered (s)."""
        if not (math.isfinite(t_answered) and all(math.isfinite(m) for m in moment_b)):
            return
        if self._cmds and t_answered < self._cmds.newest_time:
            return  # out of order: the plant would have applied the newer one
        self._cmds.append(t_answered, moment_b)

    def predict(self, est: Estimate, latency: float, moment_now: Vec3 | None = None) -> Estimate:
        """The estimate moved from ``est.t`` to ``est.t + latency`` (s)."""
        if not (latency > 0.0 and math.isfinite(latency)):
            return est
        n = max(1, int(math.ceil(latency / self.substep)))
        h = latency / n
        a = 1.0 if self.motor_tau <= 0.0 else 1.0 - math.exp(-h / self.motor_tau)
        k = self._compiled
        if k is not None:
            hist = self._cmds
            mx, my, mz = (0.0, 0.0, 0.0) if moment_now is None else moment_now
            qw, qx, qy, qz, wx, wy, wz = k.attitude(
                hist.times, hist.values, hist.lo, hist.hi, est.t, latency, n, h, a,
                moment_now is not None, mx, my, mz, *est.omega_b, *est.q_wb, *self.inertia)
        else:
            qw, qx, qy, qz, wx, wy, wz = self._substeps(est, latency, n, h, a, moment_now)
        nq = math.sqrt(qw ** 2 + qx ** 2 + qy ** 2 + qz ** 2)
        q = (qw / nq, qx / nq, qy / nq, qz / nq)
        p = est.p_w
        if p is not None and est.v_w is not None:
            v = est.v_w
            p = (p[0] + v[0] * latency, p[1] + v[1] * latency, p[2] + v[2] * latency)
        alt = est.altitude
        if alt is not None and est.climb_rate is not None:
            alt = alt + est.climb_rate * latency
        # all fields given: dataclasses.replace's introspection costs µs before the setpoint
        return Estimate(est.t + latency, q, (wx, wy, wz), est.gyro_bias_b, p, est.v_w, alt,
                        est.climb_rate, est.health)

    def _substeps(self, est: Estimate, latency: float, n: int, h: float, a: float,
                  moment_now: Vec3 | None) -> tuple[float, ...]:
        """The substep loop in plain floats (delay_kernels.attitude compiles the same):
        ``(qw, qx, qy, qz, wx, wy, wz)``, the quaternion not yet normalised."""
        times, moments = self._cmds.lists()
        last = len(times) - 1
        ixx, iyy, izz = self.inertia
        if moment_now is not None:
            mx, my, mz = moment_now
        else:  # the command in effect at t_e − L
            j = bisect_right(times, est.t - latency) - 1
            mx, my, mz = moments[j] if j >= 0 else (0.0, 0.0, 0.0)
        wx, wy, wz = est.omega_b
        qw, qx, qy, qz = est.q_wb
        t = est.t
        # the command in effect at each substep's midpoint τ: the newest with t_i + L ≤ τ;
        # τ only grows, so walk an index forward instead of bisecting each substep
        i = bisect_right(times, t + 0.5 * h - latency) - 1
        cx, cy, cz = moments[i] if i >= 0 else (0.0, 0.0, 0.0)
        half_h = 0.5 * h
        for _ in range(n):
            tau = t + 0.5 * h - latency
            if i < last and times[i + 1] <= tau:
                while i < last and times[i + 1] <= tau:
                    i += 1
                cx, cy, cz = moments[i]
            mx += a * (cx - mx)
            my += a * (cy - my)
            mz += a * (cz - mz)
            # J ω̇ = M − ω × Jω
            dwx = (mx - (iyy - izz) * wy * wz) / ixx
            dwy = (my - (izz - ixx) * wz * wx) / iyy
            dwz = (mz - (ixx - iyy) * wx * wy) / izz
            # midpoint rates for the attitude step: q ← q ⊗ exp(ω_mid h), inline
            rx = (wx + half_h * dwx) * h
            ry = (wy + half_h * dwy) * h
            rz = (wz + half_h * dwz) * h
            angle = math.sqrt(rx * rx + ry * ry + rz * rz)
            if angle < 1e-8:
                ew, ex, ey, ez = quat_exp((rx, ry, rz))
            else:
                k = math.sin(0.5 * angle) / angle
                ew, ex, ey, ez = math.cos(0.5 * angle), k * rx, k * ry, k * rz
            qw, qx, qy, qz = (qw * ew - qx * ex - qy * ey - qz * ez,
                              qw * ex + qx * ew + qy * ez - qz * ey,
                              qw * ey - qx * ez + qy * ew + qz * ex,
                              qw * ez + qx * ey - qy * ex + qz * ew)
            wx, wy, wz = wx + h * dwx, wy + h * dwy, wz + h * dwz
            t += h
        return qw, qx, qy, qz, wx, wy, wz
