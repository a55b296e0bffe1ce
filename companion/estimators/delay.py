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
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections import deque

from companion.estimate import Estimate
from mavhil.geometry import quat_exp

__all__ = ["DelayCompensator"]

Vec3 = tuple[float, float, float]


class DelayCompensator:
    def __init__(self, inertia: Vec3, motor_tau: float = 0.05, substep: float = 0.002,
                 history: int = 64):
        if any(not (i > 0.0) for i in inertia):
            raise ValueError(f"inertia must be positive, got {inertia!r}")
        self.inertia = tuple(float(i) for i in inertia)
        self.motor_tau = motor_tau
        self.substep = substep
        self._cmds: deque = deque(maxlen=history)  # (t_answered, moment_b)

    def reset(self) -> None:
        self._cmds.clear()

    def record(self, t_answered: float, moment_b: Vec3) -> None:
        """A command (body moment, N·m) sent in answer to the sample taken at t_answered (s)."""
        if not (math.isfinite(t_answered) and all(math.isfinite(m) for m in moment_b)):
            return
        if self._cmds and t_answered < self._cmds[-1][0]:
            return  # out of order: the plant would have applied the newer one
        self._cmds.append((t_answered, tuple(moment_b)))

    def _command_at(self, times, tau: float) -> Vec3:
        i = bisect_right(times, tau) - 1
        return self._cmds[i][1] if i >= 0 else (0.0, 0.0, 0.0)

    def predict(self, est: Estimate, latency: float, moment_now: Vec3 | None = None) -> Estimate:
        """The estimate moved from ``est.t`` to ``est.t + latency`` (s)."""
        if not (latency > 0.0 and math.isfinite(latency)):
            return est
        cmds = self._cmds
        times = [c[0] for c in cmds]
        last = len(times) - 1
        ixx, iyy, izz = self.inertia
        n = max(1, int(math.ceil(latency / self.substep)))
        h = latency / n
        a = 1.0 if self.motor_tau <= 0.0 else 1.0 - math.exp(-h / self.motor_tau)
        m = moment_now if moment_now is not None else self._command_at(times, est.t - latency)
        mx, my, mz = m
        wx, wy, wz = est.omega_b
        qw, qx, qy, qz = est.q_wb
        t = est.t
        # the command in effect at each substep's midpoint τ: the newest with t_i + L ≤ τ;
        # τ only grows, so walk an index forward instead of bisecting each substep
        i = bisect_right(times, t + 0.5 * h - latency) - 1
        cx, cy, cz = cmds[i][1] if i >= 0 else (0.0, 0.0, 0.0)
        half_h = 0.5 * h
        for _ in range(n):
            tau = t + 0.5 * h - latency
            if i < last and times[i + 1] <= tau:
                while i < last and times[i + 1] <= tau:
                    i += 1
                cx, cy, cz = cmds[i][1]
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
        q = (qw, qx, qy, qz)
        nq = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
        q = (q[0] / nq, q[1] / nq, q[2] / nq, q[3] / nq)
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
