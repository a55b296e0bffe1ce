"""Position and velocity control for an under-actuated multirotor: PD per world axis →
desired acceleration → thrust vector → thrust and attitude target.

The lecture's position mode (rotorcraft-control-lecture.txt, "Position control mode"):
``ẍ = T_vec/m + g e_z`` (NED), three PD loops, then ``T_d = |T_vec|`` and the attitude that
points the thrust along ``T_vec``. Per axis j (NED):

    v_c,j = clamp(v_d,j + (K_p/K_d) (p_d,j − p_j), ±v_max)       (position mode)
    v_c,j = clamp(v_d,j, ±v_max)                                 (velocity mode, p_d = None)
    a_d,j = a_ff,j + K_d (v_c,j − v_j)

which is ``a_d = a_ff + K_p e_p + K_d e_v`` inside the limits. Then

    T_vec = m (a_d − g e_z),   T_d = |T_vec|
    z_b,d = −T_vec / |T_vec|              (thrust acts along body −z)
    x_b,d = y_c × z_b,d / |·|,  y_c = (−sin ψ_d, cos ψ_d, 0),   y_b,d = z_b,d × x_b,d
    q_d   = quat(R = [x_b,d  y_b,d  z_b,d])

— equivalent to the lecture's ``(1/T_d) Rᵀ(z, ψ) T_vec = (−sθ_d cφ_d, sφ_d, cθ_d cφ_d)`` up to its
sign convention for T: x_b,d stays in the vertical plane of the heading, so the ZYX yaw of q_d
is exactly ψ_d. Limits: the vertical acceleration is kept within ``[−a_up_max, g − a_down_margin]``
(never asks for downward thrust), and the horizontal acceleration within
``(g − a_z) tan(tilt_max)`` so the commanded tilt stays below ``tilt_max``; T_d ≤ thrust_max.
Units: K_p 1/s², K_d 1/s, m kg. ``update`` returns an :class:`AttitudeSetpoint` (q_d, thrust)
for an attitude law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavhil.airframe import G
from mavhil.geometry import matrix_to_quat

from companion.control.base import (GAIN, TILT, AttitudeSetpoint, LawBase, PositionSetpoint,
                                    ranged)
from companion.estimate import Estimate

__all__ = ["PositionGains", "PositionController", "thrust_to_attitude"]


@dataclass(frozen=True)
class PositionGains:
    # ranges (companion/params.py): the gains a 20th to 20 times their defaults; thrust_max a
    # 10th of the airframe's full thrust to all of it
    mass: float = 1.25  # kg
    kp_xy: float = ranged(1.5, GAIN)  # 1/s²
    kd_xy: float = ranged(2.2, GAIN)  # 1/s
    kp_z: float = ranged(12.0, GAIN)  # 1/s²
    kd_z: float = ranged(7.0, GAIN)  # 1/s
    v_max_xy: float = ranged(5.0, lo=0.1, hi=20.0)  # m/s
    v_max_z: float = ranged(2.0, lo=0.1, hi=10.0)  # m/s
    a_up_max: float = ranged(8.0, lo=0.5, hi=30.0)  # m/s², upward acceleration limit
    a_down_margin: float = ranged(2.0, lo=0.0, hi=9.0)  # m/s², descend at most at g − margin
    tilt_max: float = ranged(0.6, TILT)  # rad
    thrust_max: float = ranged(23.7, rel=(0.1, 1.0))  # N


def thrust_to_attitude(t_w, yaw: float):
    """``(T_d, q_d)`` for a world thrust vector ``t_w`` (N, NED) and yaw ψ_d (rad)."""
    tn = math.sqrt(t_w[0] ** 2 + t_w[1] ** 2 + t_w[2] ** 2)
    if tn < 1e-9:
        zb = (0.0, 0.0, 1.0)
    else:
        zb = (-t_w[0] / tn, -t_w[1] / tn, -t_w[2] / tn)
    yc = (-math.sin(yaw), math.cos(yaw), 0.0)
    xb = (yc[1] * zb[2] - yc[2] * zb[1], yc[2] * zb[0] - yc[0] * zb[2], yc[0] * zb[1] - yc[1] * zb[0])
    n = math.sqrt(xb[0] ** 2 + xb[1] ** 2 + xb[2] ** 2)
    if n < 1e-9:  # thrust horizontal across the heading: keep x forward along the heading
        xb = (math.cos(yaw), math.sin(yaw), 0.0)
    else:
        xb = (xb[0] / n, xb[1] / n, xb[2] / n)
    yb = (zb[1] * xb[2] - zb[2] * xb[1], zb[2] * xb[0] - zb[0] * xb[2], zb[0] * xb[1] - zb[1] * xb[0])
    r = ((xb[0], yb[0], zb[0]), (xb[1], yb[1], zb[1]), (xb[2], yb[2], zb[2]))
    return tn, matrix_to_quat(r)


class PositionController(LawBase):
    """``update(estimate, setpoint, dt) -> AttitudeSetpoint``; see the module doc."""

    def reset(self) -> None:
        self.a_d = (0.0, 0.0, 0.0)  # m/s², last desired acceleration (NED)

    def update(self, estimate: Estimate, setpoint: PositionSetpoint, dt: float) -> AttitudeSetpoint:
        g = self.gains
        v = estimate.v_w
        if v is None:
            raise ValueError("position/velocity control needs an estimate with v_w")
        p = estimate.p_w
        if setpoint.p_w is not None and p is None:
            raise ValueError("position control needs an estimate with p_w")
        a = [0.0, 0.0, 0.0]
        for k in range(3):
            kp, kd, vm = (g.kp_xy, g.kd_xy, g.v_max_xy) if k < 2 else (g.kp_z, g.kd_z, g.v_max_z)
            vc = setpoint.v_w[k]
            if setpoint.p_w is not None:
                vc += (kp / kd) * (setpoint.p_w[k] - p[k])
            vc = vm if vc > vm else -vm if vc < -vm else vc
            a[k] = setpoint.a_w[k] + kd * (vc - v[k])
        az = a[2]
        az = max(-g.a_up_max, min(G - g.a_down_margin, az))
        h_max = (G - az) * math.tan(g.tilt_max)
        h = math.hypot(a[0], a[1])
        if h > h_max:
            a[0] *= h_max / h
            a[1] *= h_max / h
        a[2] = az
        self.a_d = (a[0], a[1], a[2])
        m = g.mass
        tn, q_d = thrust_to_attitude((m * a[0], m * a[1], m * (a[2] - G)), setpoint.yaw)
        return AttitudeSetpoint(q_d, min(tn, g.thrust_max))
