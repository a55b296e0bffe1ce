"""Vertical delay compensation: height and climb rate predicted to when the next thrust acts.

The attitude's compensation (delay.py) moves the attitude forward over the loop latency ``L``
with the moments already commanded; the height had only ``h + ḣ L``, blind to the thrust in
flight, and at 100 ms each way ALT_HOLD limit-cycled ±1.1 m with the motors 0 ↔ 100 %. This is
the same prediction for the vertical channel. Over ``[t_e, t_e + L]`` in ``substep`` steps:

- the thrust acting ``T`` follows the command in effect, ``T_cmd(τ)`` = the newest thrust whose
  answered sample ``t_i`` has ``t_i + L ≤ τ``, through the motors' lag ``τ_m Ṫ + T = T_cmd``,
  from ``T(t_e)`` = the thrust the rotors make at the sample (the motor model's, or the
  command in effect then);
- the climb acceleration is the one measured at the sample plus what the change of thrust
  adds: ``ḧ = a_up(t_e) + (T − T(t_e)) K_tilt / m``, ``K_tilt = cos φ cos θ`` of the estimate,
  with ``a_up = −((R(q) f_b)_z + g)`` from the frame's accelerometer. Only the change of thrust
  goes through the model, so a mass or thrust-constant error scales the correction, it does
  not bias the height (an absolute ``T K_tilt / m − g`` would, by ``(m/m̂ − 1) g L²/2``);
- ``ḣ ← ḣ + ḧ h``, ``h ← h + ḣ h`` (the midpoint).

Units: N, m, m/s, m/s², s; height and climb rate up positive. The substep loop runs compiled
when numba is there (delay_kernels.vertical, bit for bit the plain-float loop here).
"""

from __future__ import annotations

import math
from bisect import bisect_right

from companion.estimate import Estimate, with_height
from companion.estimators.delay import CommandHistory, compiled_delay

__all__ = ["VerticalPredictor", "climb_acceleration"]

GRAVITY = 9.80665


def climb_acceleration(q_wb, f_b, g: float = GRAVITY) -> float:
    """``a_up = −((R(q) f_b)_z + g)`` (m/s², up), the body's specific force ``f_b`` in NED."""
    w, x, y, z = q_wb
    fz_w = (2.0 * (x * z - w * y) * f_b[0] + 2.0 * (y * z + w * x) * f_b[1]
            + (1.0 - 2.0 * (x * x + y * y)) * f_b[2])
    return -(fz_w + g)


class VerticalPredictor:
    """``record(t_answered, thrust)`` each command; ``predict(est, L, a_up, thrust_now)``."""

    def __init__(self, mass: float, motor_tau: float = 0.05, substep: float = 0.005,
                 history: int = 64):
        if not mass > 0.0:
            raise ValueError(f"mass must be positive, got {mass!r}")
        self.mass = float(mass)
        self.motor_tau = motor_tau
        self.substep = substep
        self._cmds = CommandHistory(history, 1)  # (t_answered, thrust N)
        self._compiled = compiled_delay()  # delay_kernels.vertical, or None: the Python loop

    def reset(self) -> None:
        self._cmds.clear()

    def record(self, t_answered: float, thrust: float) -> None:
        """A thrust command (N) sent in answer to the sample taken at t_answered (s)."""
        if not (math.isfinite(t_answered) and math.isfinite(thrust)):
            return
        if self._cmds and t_answered < self._cmds.newest_time:
            return  # out of order: the plant would have applied the newer one
        self._cmds.append(t_answered, (float(thrust),))

    def predict(self, est: Estimate, latency: float, a_up: float | None,
                thrust_now: float | None = None) -> Estimate:
        """``est`` with its altitude and climb rate moved from ``est.t`` to ``est.t + L``.
        Without a measured ``a_up`` or a command yet: the height at the climb rate,
        ``h + ḣ L``; without a height or a climb rate, or no latency: ``est`` unchanged."""
        if not (latency > 0.0 and math.isfinite(latency)) or est.altitude is None or \
                est.climb_rate is None:
            return est
        if a_up is None or not math.isfinite(a_up) or not self._cmds:
            return with_height(est, est.altitude + est.climb_rate * latency, est.climb_rate)
        n = max(1, int(math.ceil(latency / self.substep)))
        h = latency / n
        a = 1.0 if self.motor_tau <= 0.0 else 1.0 - math.exp(-h / self.motor_tau)
        _, x, y, _ = est.q_wb
        gain = (1.0 - 2.0 * (x * x + y * y)) / self.mass  # K_tilt / m
        given = thrust_now is not None and math.isfinite(thrust_now)
        k = self._compiled
        if k is not None:
            hist = self._cmds
            alt, climb = k.vertical(hist.times, hist.values, hist.lo, hist.hi, est.t, latency,
                                    n, h, a, given, thrust_now if given else 0.0, gain, a_up,
                                    est.altitude, est.climb_rate)
        else:
            alt, climb = self._substeps(est, latency, n, h, a, thrust_now if given else None,
                                        gain, a_up)
        return with_height(est, alt, climb)

    def _substeps(self, est: Estimate, latency: float, n: int, h: float, a: float,
                  thrust_now: float | None, gain: float, a_up: float) -> tuple[float, float]:
        """The substep loop in plain floats (delay_kernels.vertical compiles the same):
        ``(altitude, climb_rate)``."""
        times, rows = self._cmds.lists()
        thrusts = [r[0] for r in rows]
        last = len(times) - 1
        i = bisect_right(times, est.t - latency) - 1
        t0 = thrust_now if thrust_now is not None else thrusts[i] if i >= 0 else thrusts[0]
        thrust, climb, alt = t0, est.climb_rate, est.altitude
        i = bisect_right(times, est.t + 0.5 * h - latency) - 1
        cmd = thrusts[i] if i >= 0 else t0
        tau = est.t + 0.5 * h - latency
        for _ in range(n):
            if i < last and times[i + 1] <= tau:
                while i < last and times[i + 1] <= tau:
                    i += 1
                cmd = thrusts[i]
            thrust += a * (cmd - thrust)
            acc = a_up + (thrust - t0) * gain
            alt += (climb + 0.5 * h * acc) * h
            climb += acc * h
            tau += h
        return alt, climb
