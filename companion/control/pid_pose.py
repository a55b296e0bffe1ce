"""Per-axis PID pose control for the fully actuated tilting tri-rotor: the comparison law of the
tri-rotor study (backstepping-tilting-trirotor.txt, §4.3).

The study's PID, one loop per controlled variable ``x_i`` (x, y, z, φ, θ, ψ), each driving one
virtual control ``U_i`` (X_F, Y_F, Z_F, L, M, N):

    U_i = s_i1 (x_id − x_i) + s_i2 ∫ (x_id − x_i) dt + s_i3 (ẋ_id − ẋ_i),   i = 1 … 6

Here, in NED: the position loops give a world force ``F_w = (U_1, U_2, U_3) − m g e_z`` (the
weight is fed forward: the study leaves it to the integrator, which would take seconds to
carry 15 N), and the body force is ``F_b = R(q)ᵀ F_w`` (the study's small-angle model has
``F_b ≈ F_w``; the rotation costs nothing and is exact). The attitude loops act on the ZYX
Euler angles (the ψ error wrapped to ±π) with the Euler rates from the body rates by eq. (6),
and give the body moments ``(L, M, N)`` directly. The derivative term uses the reference's
rate ``ẋ_id`` (the setpoint's velocity and Euler-rate feed-forward) but no acceleration
feed-forward: that is the study's PID. Anti-windup: each integral term ``s_i2 ∫e`` is clamped to
``i_max`` (N or N·m).

Returns the same six-vector as the backstepping pose law (companion/control/backstepping.py):
``Wrench(thrust = −F_bz, mx, my, mz, fx = F_bx, fy = F_by)``.

Gains (units: N/m, N/(m·s), N·s/m for position; N·m/rad, N·m/(rad·s), N·m·s/rad for attitude):

- :meth:`PidPoseGains.paper` — the study's ``s_ij`` verbatim: x, y 7500 / 0 / 1000; z
  20 / 3 / 20; φ, θ 5.7 / 1 / 0.1; ψ 7 / 1.01 / 0.15. They were tuned in a continuous-time
  simulation with moments applied directly; in a 50 Hz loop they cannot fly: the x/y
  derivative gain alone makes ``s_13 Δt / m = 1000 · 0.02 / 1.5 ≈ 13`` (a sampled velocity
  loop diverges above 2), and the attitude loops have damping ζ = s_i3 / (2 √(s_i1 I)) ≈ 0.06,
  which the 40 ms radio delay and the 60 ms motor lag turn unstable
  (tests/flights/test_trirotor_scenarios.py checks that it diverges).
- :meth:`PidPoseGains.matching` (the defaults, used by the scenarios): the proportional and
  derivative gains of the PD that the backstepping law reduces to near hover. Eq. (11) is
  ``U_4 / I_x = −(1 + c_1 c_2) z_1 − (c_1 + c_2) ż_1 + ẍ_1d − a_1 x_4 x_6`` and eq. (12)
  ``f = −(1 + c c') z_p − (c + c') ż_p + ẍ_d``, so ``s_i1 = I (1 + c c')``,
  ``s_i3 = I (c + c')`` (``m`` for position), plus the study's attitude integral gains (1, 1,
  1.01) and 1.5 N/(m·s) on position. For the tri-rotor and the stack's c = 6, 6, 6, 6, 5, 5 /
  2: φ, θ 4.26 / 1 / 1.38, ψ 5.98 / 1.01 / 2.3, x, y, z 7.5 / 1.5 / 6. The same bandwidth, so
  the comparison is of the laws' structure (the acceleration feed-forward, the gyroscopic
  terms), not of their tuning. The study's own proportional attitude gain 5.7 with any
  derivative gain is marginal in this loop (measured: a growing roll oscillation at
  s_43 = 1.5, divergence at 1.0 and 0.9; 4.4° roll error in the attitude hover at 1.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavhil.airframe import G
from mavhil.geometry import quat_rotate_inv, quat_to_euler

from companion.control.backstepping import BacksteppingGains
from companion.control.base import BOUND, GAIN, LawBase, PoseSetpoint, Wrench, ranged
from companion.estimate import Estimate

__all__ = ["PidPoseGains", "PidPoseController", "for_airframe"]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class PidPoseGains:
    # defaults: matching() of the tri-rotor (1.5 kg; 0.115, 0.115, 0.230 kg·m²)
    # ranges (companion/params.py): P and D a 20th to 20 times the airframe's default; I and
    # the integral bounds 0 to 20 times theirs
    mass: float = 1.5  # kg (the weight feed-forward)
    kp_pos: Vec3 = ranged((7.5, 7.5, 7.5), GAIN)  # s_11, s_21, s_31: N/m
    ki_pos: Vec3 = ranged((1.5, 1.5, 1.5), BOUND)  # s_12, s_22, s_32: N/(m·s)
    kd_pos: Vec3 = ranged((6.0, 6.0, 6.0), GAIN)  # s_13, s_23, s_33: N·s/m
    kp_att: Vec3 = ranged((4.255, 4.255, 5.98), GAIN)  # s_41, s_51, s_61: N·m/rad
    ki_att: Vec3 = ranged((1.0, 1.0, 1.01), BOUND)  # s_42, s_52, s_62: N·m/(rad·s)
    kd_att: Vec3 = ranged((1.38, 1.38, 2.3), GAIN)  # s_43, s_53, s_63: N·m·s/rad
    i_max_pos: Vec3 = ranged((3.0, 3.0, 5.0), BOUND)  # N, bound on |s_i2 ∫e|
    i_max_att: Vec3 = ranged((0.5, 0.5, 0.5), BOUND)  # N·m

    @staticmethod
    def matching(mass: float, inertia: Vec3,
                 c_att: tuple[float, ...] = (6.0, 6.0, 6.0, 6.0, 5.0, 5.0),
                 c_pos: tuple[float, ...] = (2.0,) * 6) -> "PidPoseGains":
        """The PD the backstepping law (c1..c12, companion/control/backstepping.py) reduces to
        near hover, with integral terms (see the module docstring)."""
        ca, cp = c_att, c_pos
        return PidPoseGains(
            mass,
            tuple(mass * (1.0 + cp[2 * k] * cp[2 * k + 1]) for k in range(3)), (1.5, 1.5, 1.5),
            tuple(mass * (cp[2 * k] + cp[2 * k + 1]) for k in range(3)),
            tuple(inertia[k] * (1.0 + ca[2 * k] * ca[2 * k + 1]) for k in range(3)),
            (1.0, 1.0, 1.01),
            tuple(inertia[k] * (ca[2 * k] + ca[2 * k + 1]) for k in range(3)))

    @staticmethod
    def paper(mass: float = 1.5) -> "PidPoseGains":
        """The study's comparison gains s_ij (§4.3), verbatim (see the module docstring)."""
        return PidPoseGains(mass, (7500.0, 7500.0, 20.0), (0.0, 0.0, 3.0),
                            (1000.0, 1000.0, 20.0), (5.7, 5.7, 7.0), (1.0, 1.0, 1.01),
                            (0.1, 0.1, 0.15), (math.inf,) * 3, (math.inf,) * 3)


class PidPoseController(LawBase):
    """``update(estimate, pose_setpoint, dt) -> Wrench`` (six-vector), ``reset()``."""

    kind = "pose"
    param_prefix = "PPID"

    def __init__(self, gains: PidPoseGains = PidPoseGains()):
        super().__init__(gains)

    def reset(self) -> None:
        self._i_pos = [0.0, 0.0, 0.0]  # N, the integral terms s_i2 ∫e
        self._i_att = [0.0, 0.0, 0.0]  # N·m

    @staticmethod
    def _integrate(acc: list, k: int, ki: float, e: float, dt: float, lim: float) -> float:
        v = acc[k] + ki * e * dt
        v = lim if v > lim else -lim if v < -lim else v
        acc[k] = v
        return v

    def update(self, estimate: Estimate, setpoint: PoseSetpoint, dt: float) -> Wrench:
        if estimate.p_w is None or estimate.v_w is None:
            raise ValueError("the PID pose law needs an estimate with p_w and v_w")
        g = self.gains
        p, v = estimate.p_w, estimate.v_w
        fw = [0.0, 0.0, 0.0]
        for k in range(3):
            e = setpoint.p_w[k] - p[k]
            i = self._integrate(self._i_pos, k, g.ki_pos[k], e, dt, g.i_max_pos[k])
            fw[k] = g.kp_pos[k] * e + i + g.kd_pos[k] * (setpoint.v_w[k] - v[k])
        fw[2] -= g.mass * G
        # Euler angles and their rates (eq. 6) from the attitude and body rates
        phi, theta, psi = quat_to_euler(estimate.q_wb)
        phi_d, theta_d, psi_d = quat_to_euler(setpoint.q_d)
        pr, qr, rr = estimate.omega_b
        sf, cf = math.sin(phi), math.cos(phi)
        ct = math.cos(theta)
        if abs(ct) < 1e-3:
            ct = 1e-3 if ct >= 0.0 else -1e-3
        tt = math.sin(theta) / ct
        rates = (pr + sf * tt * qr + cf * tt * rr, cf * qr - sf * rr, (sf * qr + cf * rr) / ct)
        errs = (phi_d - phi, theta_d - theta,
                (psi_d - psi + math.pi) % (2.0 * math.pi) - math.pi)
        m = [0.0, 0.0, 0.0]
        for k in range(3):
            e = errs[k]
            i = self._integrate(self._i_att, k, g.ki_att[k], e, dt, g.i_max_att[k])
            m[k] = g.kp_att[k] * e + i + g.kd_att[k] * (setpoint.euler_rate_d[k] - rates[k])
        fbx, fby, fbz = quat_rotate_inv(estimate.q_wb, fw)  # F_b = R(q)ᵀ F_w
        return Wrench(-fbz, m[0], m[1], m[2], fbx, fby)


def for_airframe(airframe) -> PidPoseController:
    """The tri-rotor's bundled ``pid`` pose law: the study's comparison PID with gains matched
    to the backstepping law's near hover (:meth:`PidPoseGains.matching`)."""
    bs = BacksteppingGains(inertia=airframe.inertia, mass=airframe.mass)
    return PidPoseController(PidPoseGains.matching(airframe.mass, airframe.inertia, bs.c_att,
                                                   bs.c_pos))
