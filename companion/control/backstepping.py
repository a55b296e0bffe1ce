"""Backstepping attitude and position control (the tri-rotor study,
backstepping-tilting-trirotor.txt, §3.1, eq. 10–12).

State (eq. 10): ``x1..x6 = φ, φ̇, θ, θ̇, ψ, ψ̇`` (ZYX Euler angles and their rates) and
``x7..x12`` the position and velocity per world axis. With ``a1 = (I_y − I_z)/I_x``,
``a2 = (I_z − I_x)/I_y``, ``a3 = (I_x − I_y)/I_z``, ``b_i = 1/I_i`` and the errors

    z_{2i−1} = x_{2i−1} − x_{(2i−1)d},   z_{2i} = x_{2i} − ẋ_{(2i−1)d} + c_{2i−1} z_{2i−1}

the attitude law (eq. 11), for which ``V = Σ z²/2`` has ``V̇ = −Σ c_j z_j² < 0``:

    U4 = b1⁻¹ [ẍ1d + (c1² − 1) z1 − a1 x4 x6 − (c1 + c2) z2]      (L,  roll moment)
    U5 = b2⁻¹ [ẍ3d + (c3² − 1) z3 − a2 x2 x6 − (c3 + c4) z4]      (M,  pitch moment)
    U6 = b3⁻¹ [ẍ5d + (c5² − 1) z5 − a3 x2 x4 − (c5 + c6) z6]      (N,  yaw moment)

(an error z5 in yaw is wrapped to ±π), and the position law (eq. 12), per world axis:

    f_j = ẍ_d + (c² − 1) z_p − (c + c') z_v       (desired world acceleration, m/s²)

The paper leaves the solution of ``f(U1, U2, U3)`` for the body forces implicit ("very
complicated"); with the rotation known it is exact and simple here: in NED
``m a = R(q) F_b + m g e_z``, so ``F_b = R(q)ᵀ m (a_d − g e_z)``. That is what lets the fully
actuated tri-rotor track a trajectory with level attitude. The small-angle model behind eq. 9
uses the Euler rates; here they come from the body rates by eq. 6, and the moments are applied
about the body axes as in the paper. Outputs a :class:`Wrench`: with an
:class:`AttitudeSetpoint` (a quadrotor) the moments and the setpoint's thrust; with a
:class:`PoseSetpoint` (the tri-rotor) the full six-vector ``(fx, fy, −thrust, Mx, My, Mz)``.
Units: c_i 1/s; mass kg; inertia kg·m². The paper's gains are c1..c6 = 10, c7..c12 = 4
(:meth:`BacksteppingGains.paper`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavhil.airframe import G

from companion.control.base import (GAIN, TILT, AttitudeSetpoint, LawBase, PoseSetpoint, Wrench,
                                    by_rotor_lag, ranged)
from companion.estimate import Estimate
from mavhil.geometry import quat_rotate_inv, quat_to_euler

__all__ = ["BacksteppingGains", "BacksteppingController", "attitude_for_airframe",
           "pose_for_airframe"]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class BacksteppingGains:
    inertia: Vec3 = (0.0232, 0.0232, 0.0468)  # kg·m²
    mass: float = 1.25  # kg
    # ranges (companion/params.py): each c_i > 0 for the Lyapunov argument, a 20th to 20 times
    # its default (1/s); tilt_max 3° to 69°
    c_att: tuple[float, float, float, float, float, float] = ranged(
        (6.0, 6.0, 6.0, 6.0, 5.0, 5.0), GAIN)  # c1..c6
    c_pos: tuple[float, float, float, float, float, float] = ranged(
        (2.0, 2.0, 2.0, 2.0, 2.0, 2.0), GAIN)  # c7..c12
    # rad, bound on φ_d, θ_d errors used (keeps the small-angle model valid)
    tilt_max: float = ranged(0.6, TILT)

    @staticmethod
    def paper(inertia: Vec3 = (0.115, 0.115, 0.230), mass: float = 1.5) -> "BacksteppingGains":
        """The study's gains (c1..c6 = 10, c7..c12 = 4) and its tri-rotor (0.115/0.115/0.230, 1.5 kg)."""
        return BacksteppingGains(inertia, mass, (10.0,) * 6, (4.0,) * 6)


class BacksteppingController(LawBase):
    """Eq. (11) attitude, eq. (12) position; ``update(estimate, setpoint, dt) -> Wrench``."""

    kind = ("attitude", "pose")  # an attitude target, or a whole pose (the tri-rotor)
    param_prefix = "BS"

    def configure(self, gains: BacksteppingGains) -> None:
        ix, iy, iz = gains.inertia
        self._a = ((iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz)

    def _moments(self, q, omega_b, q_d, rate_d, acc_d) -> Vec3:
        g = self.gains
        phi, theta, psi = quat_to_euler(q)
        phi_d, theta_d, psi_d = quat_to_euler(q_d)
        # Euler rates from body rates (eq. 6)
        p, qq, r = omega_b
        sf, cf = math.sin(phi), math.cos(phi)
        ct = math.cos(theta)
        if abs(ct) < 1e-3:
            ct = 1e-3 if ct >= 0.0 else -1e-3
        tt = math.sin(theta) / ct
        x2 = p + sf * tt * qq + cf * tt * r
        x4 = cf * qq - sf * r
        x6 = (sf * qq + cf * r) / ct
        c = g.c_att
        a1, a2, a3 = self._a
        ix, iy, iz = g.inertia
        z1 = phi - phi_d
        z3 = theta - theta_d
        z5 = (psi - psi_d + math.pi) % (2.0 * math.pi) - math.pi
        tm = g.tilt_max
        z1 = tm if z1 > tm else -tm if z1 < -tm else z1
        z3 = tm if z3 > tm else -tm if z3 < -tm else z3
        z2 = x2 - rate_d[0] + c[0] * z1
        z4 = x4 - rate_d[1] + c[2] * z3
        z6 = x6 - rate_d[2] + c[4] * z5
        u4 = ix * (acc_d[0] + (c[0] * c[0] - 1.0) * z1 - a1 * x4 * x6 - (c[0] + c[1]) * z2)
        u5 = iy * (acc_d[1] + (c[2] * c[2] - 1.0) * z3 - a2 * x2 * x6 - (c[2] + c[3]) * z4)
        u6 = iz * (acc_d[2] + (c[4] * c[4] - 1.0) * z5 - a3 * x2 * x4 - (c[4] + c[5]) * z6)
        return (u4, u5, u6)

    def update(self, estimate: Estimate, setpoint: AttitudeSetpoint | PoseSetpoint,
               dt: float) -> Wrench:
        zero = (0.0, 0.0, 0.0)
        if isinstance(setpoint, AttitudeSetpoint):
            mx, my, mz = self._moments(estimate.q_wb, estimate.omega_b, setpoint.q_d, zero, zero)
            return Wrench(setpoint.thrust, mx, my, mz)
        mx, my, mz = self._moments(estimate.q_wb, estimate.omega_b, setpoint.q_d,
                                   setpoint.euler_rate_d, setpoint.euler_acc_d)
        if estimate.p_w is None or estimate.v_w is None:
            raise ValueError("backstepping position law needs an estimate with p_w and v_w")
        g = self.gains
        c = g.c_pos
        p, v = estimate.p_w, estimate.v_w
        pd, vd, ad = setpoint.p_w, setpoint.v_w, setpoint.a_w
        a = [0.0, 0.0, 0.0]
        for k in range(3):
            ca, cb = c[2 * k], c[2 * k + 1]
            zp = p[k] - pd[k]
            zv = v[k] - vd[k] + ca * zp
            a[k] = ad[k] + (ca * ca - 1.0) * zp - (ca + cb) * zv  # eq. (12)
        # F_b = R(q)ᵀ m (a_d − g e_z)
        m = g.mass
        fw = (m * a[0], m * a[1], m * (a[2] - G))
        fbx, fby, fbz = quat_rotate_inv(estimate.q_wb, fw)
        return Wrench(-fbz, mx, my, mz, fbx, fby)


#: 1/s, the bundled c2 = c4 on fast rotors (lag ≤ TAU_FAST) and on slow ones (≥ TAU_SLOW)
C2_FAST, C2_SLOW = 12.0, 10.0


def attitude_for_airframe(airframe) -> BacksteppingController:
    """The bundled ``backstepping`` attitude law of a multirotor: c1 = c3 = 6, c2 = c4 = 12
    (tuned as companion/registry.py says; grid c1 = c3 4–10 × c2 = c4 4–14 1/s, 0.92 s); not
    the study's c = 10, which limit-cycles with the 40 ms loop delay (±20° after a π/4 tilt).

    On a quadrotor the law is ``M = −I [(1 + c1 c2) z1 + (c1 + c2) ω]``: c2 = 12 is ωn 8.5
    rad/s, stiffer than the other laws' 5, and on rotors of 0.08 s (quad-offboard; quad-650
    led to FLT_MOTOR_LAG) it rang ±2–5° at 2.5 Hz after the envelope's tilt steps. So c2 goes
    with the rotors' lag (``by_rotor_lag``) to 10 there. The envelope's backstepping flights
    passed per c2 (103 per airframe):

    c2 = c4 (1/s)                       8    10    12
    quad-1250, quad-x-px4 (0.05 s)    141     ·   203   of 206 (at 8 the tilt steps rise late)
    quad-offboard, quad-650           199   200   189   of 206
    """
    c2 = by_rotor_lag(airframe.motor.tau, C2_FAST, C2_SLOW)
    return BacksteppingController(BacksteppingGains(inertia=airframe.inertia, mass=airframe.mass,
                                                    c_att=(6.0, c2, 6.0, c2, 5.0, 5.0)))


def pose_for_airframe(airframe) -> BacksteppingController:
    """The tri-rotor's bundled ``backstepping`` pose law, eq. (11–12), sized for the airframe."""
    return BacksteppingController(BacksteppingGains(inertia=airframe.inertia, mass=airframe.mass))
