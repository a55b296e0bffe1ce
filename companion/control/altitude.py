"""Altitude hold: PID on height with gravity feed-forward and tilt compensation.

The off-board testbed (quaternion-offboard-controller.txt, §VI.D, eq. 43–44) commands

    T = (m g + F_PID) / K_tilt,    K_tilt = cos φ cos θ = 1 − 2(q_x² + q_y²)

(the vertical component of body −z, from the estimate's q_wb), as does the lecture's altitude
mode (``T = −T_z / (cos φ cos θ)``). With height h (m, up) and climb rate ḣ (m/s, up):

    F_PID = K_p e + K_i ∫ e dt + K_d (ḣ_d − ḣ),   e = h_d − h

written as ``F_PID = K_d (v_c − ḣ) + K_i ∫e``, ``v_c = clamp(ḣ_d + (K_p/K_d) e, −v_down, v_up)``,
which is exactly the PID above while ``v_c`` is inside the climb-rate limits and otherwise
climbs or descends at the limit (N; derivative on the measured climb rate). K_tilt is floored
at ``k_tilt_min`` so a steep tilt does not demand unbounded thrust; T is limited to
``[thrust_min, thrust_max]``; the integrator is bounded by ``i_max`` (N) and held while T
is saturated in the direction the error pushes.

Climb-rate mode (``AltitudeSetpoint(altitude=None, climb_rate=…)``): the target height starts
where the estimate is and moves at the (limited) commanded climb rate.

Height comes from ``estimate.altitude`` / ``climb_rate``, else ``−p_w.z`` / ``−v_w.z``.
``update`` returns the thrust T (N, along −z body) to put in an :class:`AttitudeSetpoint`.
Units: K_p N/m, K_i N/(m·s), K_d N·s/m, mass kg.
"""

from __future__ import annotations

from dataclasses import dataclass

from mavhil.airframe import G

from companion.control.base import BOUND, GAIN, AltitudeSetpoint, LawBase, ranged
from companion.estimate import Estimate

__all__ = ["AltitudeGains", "AltitudeController"]


@dataclass(frozen=True)
class AltitudeGains:
    # ranges (companion/params.py): K_p, K_d a 20th to 20 times the airframe's default; K_i
    # and i_max 0 to 20 times theirs; the thrust limit a 10th of the airframe's full thrust to
    # all of it (no more: the rotors cannot give it), the floor 0 to half of it
    mass: float = 1.25  # kg
    kp: float = ranged(20.0, GAIN)  # N/m  (defaults = for_airframe(quad-1250): ωn = 4, ζ = 0.9)
    ki: float = ranged(2.0, BOUND)  # N/(m·s)
    kd: float = ranged(9.0, GAIN)  # N·s/m
    i_max: float = ranged(3.0, BOUND)  # N
    # m, integrate only while |e| < i_range (integral separation)
    i_range: float = ranged(0.1, lo=0.0, hi=5.0)
    v_up: float = ranged(3.0, lo=0.1, hi=10.0)  # m/s, climb limit
    v_down: float = ranged(2.0, lo=0.1, hi=5.0)  # m/s, descent limit
    thrust_min: float = ranged(0.0, rel=(0.0, 0.5), of="thrust_max")  # N
    thrust_max: float = ranged(23.54, rel=(0.1, 1.0))  # N
    k_tilt_min: float = ranged(0.5, lo=0.1, hi=1.0)  # floor on cos φ cos θ

    @staticmethod
    def for_airframe(airframe, wn: float = 4.0, zeta: float = 0.9, **kw) -> "AltitudeGains":
        """``K_p = m ωn²``, ``K_d = 2 ζ ωn m``, thrust limit = the airframe's full thrust."""
        m = airframe.mass
        return AltitudeGains(mass=m, kp=m * wn * wn, kd=2.0 * zeta * wn * m,
                             thrust_max=airframe.max_thrust(), **kw)


class AltitudeController(LawBase):
    """``update(estimate, setpoint, dt) -> T`` (N); see the module doc."""

    def reset(self) -> None:
        self.integral = 0.0  # N
        self.target: float | None = None  # m, climb-rate mode's moving target

    def update(self, estimate: Estimate, setpoint: AltitudeSetpoint, dt: float) -> float:
        g = self.gains
        if estimate.altitude is not None:
            h = estimate.altitude
        elif estimate.p_w is not None:
            h = -estimate.p_w[2]
        else:
            raise ValueError("altitude control needs an estimate with altitude or p_w")
        if estimate.climb_rate is not None:
            hd = estimate.climb_rate
        elif estimate.v_w is not None:
            hd = -estimate.v_w[2]
        else:
            hd = 0.0
        rate_ff = max(-g.v_down, min(g.v_up, setpoint.climb_rate))
        if setpoint.altitude is None:
            if self.target is None:
                self.target = h
            self.target += rate_ff * dt
            h_d = self.target
        else:
            self.target = None
            h_d = setpoint.altitude
        e = h_d - h
        v_c = rate_ff + (g.kp / g.kd) * e if g.kd > 0.0 else rate_ff
        v_c = max(-g.v_down, min(g.v_up, v_c))
        f_pid = g.kd * (v_c - hd) + self.integral if g.kd > 0.0 else g.kp * e + self.integral
        w, x, y, z = estimate.q_wb
        k_tilt = 1.0 - 2.0 * (x * x + y * y)
        if k_tilt < g.k_tilt_min:
            k_tilt = g.k_tilt_min
        t = (g.mass * G + f_pid) / k_tilt
        t_sat = g.thrust_max if t > g.thrust_max else g.thrust_min if t < g.thrust_min else t
        if g.ki != 0.0 and abs(e) < g.i_range and not (t_sat != t and e * (t - t_sat) > 0.0):
            i = self.integral + g.ki * e * dt
            self.integral = g.i_max if i > g.i_max else -g.i_max if i < -g.i_max else i
        return t_sat
