"""Quaternion yaw/tilt PD (the off-board testbed, quaternion-offboard-controller.txt, §VI.B–C).

The error quaternion ``q̃ = q_d ⊗ q*`` (eq. 28) has its axis in world axes; resolved to body
axes (eq. 30–31) it is ``q̃_b = q* ⊗ q_d`` (= ``geometry.quat_error(q_d, q)``, taken with
``q̃_0 ≥ 0`` so the sign of either quaternion does not matter). It is split into a tilt about
an axis in the body x–y plane followed by a yaw about body z (eq. 32–33):

    q̃_b = q_H ⊗ q_V,  q_H = [cos(α_H/2), sin(α_H/2) r_x, sin(α_H/2) r_y, 0],
                       q_V = [cos(ψ/2), 0, 0, sin(ψ/2)]
    α_H = arccos(1 − 2(q1² + q2²))                      (34), computed as 2 atan2(√(q1²+q2²), √(q0²+q3²))
    ψ   = 2 atan2(q3, q0)                               (35)
    r_x = (cos(ψ/2) q1 − sin(ψ/2) q2) / sin(α_H/2)      (36)
    r_y = (sin(ψ/2) q1 + cos(ψ/2) q2) / sin(α_H/2)      (37)
    β_H = atan2(r_y, r_x)                               (38)

and the moments (eq. 40–42), derivative action straight from the gyros:

    Mx = K_PH α_H cos β_H − K_DH ωx
    My = K_PH α_H sin β_H − K_DH ωy
    Mz = K_Pz ψ − K_Dz ωz

``α_H cos β_H = (α_H / sin(α_H/2)) r_x sin(α_H/2)``: the ratio ``α_H / sin(α_H/2)`` → 2 as the
tilt vanishes, so no division by zero at level. The paper's conclusion suggests an integral
term: ``K_IH ∫ α_H (cos β_H, sin β_H) dt`` and ``K_Iz ∫ ψ dt``, each component bounded by
``i_max`` (N·m) and run only while its error is under ``i_range`` (integral separation). The
gains' class leaves it off (the paper's PD); the bundled law (:func:`for_airframe`) runs it with
the integral time ``T_I``, the bound and the separation of :meth:`TiltPdGains.for_inertia`.
Units: K_PH, K_Pz in N·m/rad; K_DH, K_Dz in N·m·s/rad. The paper gives no gain values; the
defaults are sized for the 1.25 kg quad on a 50 Hz, 20 ms loop.
Outputs ``Mx, My, Mz`` (N·m, body FRD); thrust is passed through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from companion.control.base import BOUND, GAIN, AttitudeSetpoint, LawBase, Wrench, ranged
from companion.estimate import Estimate
from mavhil.geometry import quat_error

__all__ = ["TiltPdGains", "TiltPdController", "tilt_yaw_split", "for_airframe", "T_I"]

#: s, the bundled law's integral time. A PD holds a steady moment M off by ``M / K_PH``: on the
#: 0.65 kg quad (K_PH = 0.053 N·m/rad) the 0.3 % a weak motor's learned gain is off leaves
#: 0.006 N·m, 6° of tilt (issue 16's envelope, weak-motor family)
T_I = 1.5


@dataclass(frozen=True)
class TiltPdGains:
    # defaults sized for the 1.25 kg quad: K_PH = I ωn², K_DH = 2 ζ ωn I with ωn = 5 rad/s,
    # ζ = 0.8 (tilt) and ωn = 3, ζ = 0.9 on Izz (yaw)
    # ranges (companion/params.py): the PD gains a 20th to 20 times the airframe's default
    # (ωn from ≈ 1/4.5 to 4.5 times); an integral gain 0 (off) to 10 times its loop's K_P
    # (integral time ≥ 0.1 s); i_max 0 to 20 times its default
    k_ph: float = ranged(0.58, GAIN)  # N·m/rad, tilt
    k_dh: float = ranged(0.1856, GAIN)  # N·m·s/rad
    k_pz: float = ranged(0.4212, GAIN)  # N·m/rad, yaw
    k_dz: float = ranged(0.25272, GAIN)  # N·m·s/rad
    k_ih: float = ranged(0.0, rel=(0.0, 10.0), of="k_ph")  # N·m/(rad·s), optional tilt integral
    k_iz: float = ranged(0.0, rel=(0.0, 10.0), of="k_pz")  # N·m/(rad·s), optional yaw integral
    i_max: float = ranged(0.1, BOUND)  # N·m, bound on each integral component
    # rad, integrate only while the error is under this (integral separation, as the PID's)
    i_range: float = ranged(math.inf, lo=0.0, hi=math.pi)

    @staticmethod
    def for_inertia(inertia, wn: float = 5.0, zeta: float = 0.8, wn_yaw: float = 3.0,
                    zeta_yaw: float = 0.9, t_i: float | None = None, i_angle: float = 0.2,
                    i_range: float = 0.1) -> "TiltPdGains":
        """``K_PH = I_t ωn²``, ``K_DH = 2 ζ ωn I_t`` with I_t the mean of Ixx and Iyy; the yaw
        pair the same on Izz with ``wn_yaw``, ``zeta_yaw`` (inertia kg·m², ωn rad/s).

        With an integral time ``t_i`` (s) also ``K_IH = K_PH / t_i``, ``K_Iz = K_Pz / t_i``,
        each integral bounded by the tilt's P moment at ``i_angle`` (rad), ``i_max =
        K_PH i_angle``, and run only while the error is under ``i_range`` (rad): the bound and
        the gains scale with the inertia as the PD's do."""
        ixx, iyy, izz = inertia
        i_t = 0.5 * (ixx + iyy)
        k_ph, k_pz = i_t * wn**2, izz * wn_yaw**2
        pd = TiltPdGains(k_ph=k_ph, k_dh=2 * zeta * wn * i_t, k_pz=k_pz,
                         k_dz=2 * zeta_yaw * wn_yaw * izz)
        if t_i is None:
            return pd
        return replace(pd, k_ih=k_ph / t_i, k_iz=k_pz / t_i, i_max=k_ph * i_angle,
                       i_range=i_range)


def tilt_yaw_split(q_err_b) -> tuple[float, float, float, float]:
    """``(α_H, β_H, ψ, k)`` of a body error quaternion (eq. 34–38), ``k = α_H/sin(α_H/2)``.

    β_H is 0 when there is no tilt.
    """
    q0, q1, q2, q3 = q_err_b
    if q0 < 0.0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    s_h = math.sqrt(q1 * q1 + q2 * q2)
    c_h = math.sqrt(q0 * q0 + q3 * q3)
    alpha = 2.0 * math.atan2(s_h, c_h)
    psi = 2.0 * math.atan2(q3, q0)
    k = alpha / s_h if s_h > 1e-9 else 2.0
    if c_h > 1e-12:
        cv, sv = q0 / c_h, q3 / c_h  # cos(ψ/2), sin(ψ/2)
    else:
        cv, sv = 1.0, 0.0
    beta = math.atan2(sv * q1 + cv * q2, cv * q1 - sv * q2) if s_h > 1e-12 else 0.0
    return alpha, beta, psi, k


class TiltPdController(LawBase):
    """Quaternion yaw/tilt PD (+ optional I); ``update(estimate, setpoint, dt) -> Wrench``."""

    param_prefix = "TPD"

    def reset(self) -> None:
        self.integral = [0.0, 0.0, 0.0]  # N·m: tilt x, tilt y, yaw

    def update(self, estimate: Estimate, setpoint: AttitudeSetpoint, dt: float) -> Wrench:
        g = self.gains
        alpha, beta, psi, _ = tilt_yaw_split(quat_error(setpoint.q_d, estimate.q_wb))
        ex = alpha * math.cos(beta)  # α_H cos β_H
        ey = alpha * math.sin(beta)  # α_H sin β_H
        om = estimate.omega_b
        mx = g.k_ph * ex - g.k_dh * om[0]
        my = g.k_ph * ey - g.k_dh * om[1]
        mz = g.k_pz * psi - g.k_dz * om[2]
        if g.k_ih != 0.0 or g.k_iz != 0.0:
            i, im = self.integral, g.i_max
            if alpha < g.i_range:
                i[0] = max(-im, min(im, i[0] + g.k_ih * ex * dt))
                i[1] = max(-im, min(im, i[1] + g.k_ih * ey * dt))
            if abs(psi) < g.i_range:
                i[2] = max(-im, min(im, i[2] + g.k_iz * psi * dt))
            mx += i[0]
            my += i[1]
            mz += i[2]
        return Wrench(setpoint.thrust, mx, my, mz)


def for_airframe(airframe) -> TiltPdController:
    """The bundled ``quaternion`` law: ωn = 5 rad/s, ζ = 0.8 (tuned as companion/registry.py
    says; grid ωn 3.5–7 × ζ 0.5–1.1, worst recovery 0.74 s), with the integral time ``T_I``
    (tuned on the PD alone; the envelope's weak-motor flights need the integral)."""
    return TiltPdController(TiltPdGains.for_inertia(airframe.inertia, wn=5.0, zeta=0.8,
                                                    t_i=T_I))
