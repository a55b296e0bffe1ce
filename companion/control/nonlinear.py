"""Nonlinear cascade attitude control (the lecture, rotorcraft-control-lecture.txt, "Nonlinear
attitude control"), with a tilt-prioritised variant and a saturation-aware rate loop.

Outer loop — attitude error as an axis-angle ``(η, μ)``: the rotation, in body axes, from the
current attitude to the target, ``q_e = q* ⊗ q_d = [cos(μ/2), sin(μ/2) η]`` taken with
``cos(μ/2) ≥ 0`` (so either sign of q or q_d gives the same command). The desired body rate is
parallel to the error axis:

    ω_d = k_p ⊙ sin(μ/2) η  (+ ω_ff from the setpoint),   clamped to ±rate_max per axis

Inner loop — body rates, the gyroscopic term cancelled (the lecture's
``U2 = −qr(J_yy − J_zz) + k_p1(p_d − p)``, i.e. in vector form):

    M = ω × Jω + K ⊙ (ω_d − ω) + K_i ⊙ ∫(ω_d − ω) dt + K_ff ⊙ ω_d

Tilt priority (``yaw_weight`` w < 1): the target is first reduced to the attitude that only
re-points body z (shortest rotation ``q_red`` taking the current body z onto the target's, in
world axes), then the remaining yaw rotation ``q_mix = (q_red ⊗ q)* ⊗ q_d`` about body z is scaled by w
(angle ``w·acos(q_mix,0)``), so a large yaw error never delays levelling; w = 1 is the plain
quaternion error. (The construction of Brescianini, Hehn and D'Andrea 2013, as in PX4's
``AttitudeControl``.)

Anti-windup respecting saturation: each rate integrator is bounded by ``i_max`` (N·m) and held
while that axis's moment is clipped at ``moment_max`` — or, through :meth:`track`, cut by the
mixer — in the direction the error pushes.

Units: k_p 1/s (rad/s of rate per unit of sin(μ/2)); K, K_ff N·m·s/rad; K_i N·m/rad; inertia
kg·m². Outputs ``Mx, My, Mz`` (N·m, body FRD); thrust is passed through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.control.base import (BOUND, GAIN, AttitudeSetpoint, LawBase, Wrench, by_rotor_lag,
                                    ranged)
from companion.estimate import Estimate

__all__ = ["NonlinearGains", "NonlinearController", "tilt_prioritised_target", "for_airframe",
           "outer_gain"]

Vec3 = tuple[float, float, float]
INF = math.inf


@dataclass(frozen=True)
class NonlinearGains:
    # ranges (companion/params.py): the loop gains a 20th to 20 times the airframe's default;
    # K_i and i_max 0 to 20 times theirs; K_ff 0 to 2 K (ω_d fed forward at most twice as
    # strongly as the rate error); rate limits 0.1 to 35 rad/s (2000°/s)
    inertia: Vec3 = (0.0232, 0.0232, 0.0468)  # kg·m², Ixx Iyy Izz
    k_p: Vec3 = ranged((8.0, 8.0, 6.0), GAIN)  # 1/s
    k_rate: Vec3 = ranged((0.2784, 0.2784, 0.351), GAIN)  # K, N·m·s/rad (12 I, 7.5 I on yaw)
    k_i_rate: Vec3 = ranged((0.05, 0.05, 0.05), BOUND)  # N·m/rad
    k_ff: Vec3 = ranged((0.0, 0.0, 0.0), rel=(0.0, 2.0), of="k_rate")  # N·m·s/rad
    yaw_weight: float = ranged(1.0, lo=0.0, hi=1.0)  # 1 = full error; < 1 = tilt-prioritised
    rate_max: Vec3 = ranged((6.0, 6.0, 3.0), lo=0.1, hi=35.0)  # rad/s
    moment_max: Vec3 = ranged((INF, INF, INF), GAIN)  # N·m
    i_max: float = ranged(0.1, BOUND)  # N·m
    gyroscopic: bool = True  # cancel ω × Jω

    @staticmethod
    def for_inertia(inertia: Vec3, rate_bw: float = 12.0, yaw_rate_bw: float = 7.5,
                    **kw) -> "NonlinearGains":
        """Scaled to an airframe: K = rate_bw · I (rate-loop bandwidth, rad/s), yaw
        yaw_rate_bw · I_zz; the rate integrator K_i and its bound i_max in proportion to the
        inertia, from the defaults' on the defaults' inertia (the 1.25 kg quad), so that they
        are the same angular accelerations on every airframe; other fields from ``kw``.

        (K_i and i_max were the 1.25 kg quad's N·m on every airframe: on quad-650, whose
        inertia is 11× smaller, the integral was 11× stronger and rang after a 45° upset for
        3.2–3.7 s, against the envelope's 2.5 s.)"""
        k = tuple(rate_bw * i for i in inertia)
        ref = NonlinearGains()
        scale = tuple(i / r for i, r in zip(inertia, ref.inertia))
        kw.setdefault("k_i_rate", tuple(ki * s for ki, s in zip(ref.k_i_rate, scale)))
        kw.setdefault("i_max", ref.i_max * max(scale[0], scale[1]))
        return NonlinearGains(inertia=tuple(inertia),
                              k_rate=(k[0], k[1], yaw_rate_bw * inertia[2]), **kw)


def tilt_prioritised_target(q, q_d, w: float):
    """The target with its yaw part (about body z, after re-pointing z) scaled by ``w``."""
    qw, qx, qy, qz = q
    # body z in world axes for q and q_d (third column of R)
    ez = (2.0 * (qx * qz + qw * qy), 2.0 * (qy * qz - qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy))
    dw, dx, dy, dz = q_d
    ezd = (2.0 * (dx * dz + dw * dy), 2.0 * (dy * dz - dw * dx), 1.0 - 2.0 * (dx * dx + dy * dy))
    c = ez[0] * ezd[0] + ez[1] * ezd[1] + ez[2] * ezd[2]
    if c < -0.9999:
        return tuple(q_d)  # z flipped: no unique reduced attitude
    ax = ez[1] * ezd[2] - ez[2] * ezd[1]
    ay = ez[2] * ezd[0] - ez[0] * ezd[2]
    az = ez[0] * ezd[1] - ez[1] * ezd[0]
    rw = 1.0 + c
    n = math.sqrt(rw * rw + ax * ax + ay * ay + az * az)
    rw, ax, ay, az = rw / n, ax / n, ay / n, az / n
    # q_red_full = q_red ⊗ q
    r0 = rw * qw - ax * qx - ay * qy - az * qz
    r1 = rw * qx + ax * qw + ay * qz - az * qy
    r2 = rw * qy - ax * qz + ay * qw + az * qx
    r3 = rw * qz + ax * qy - ay * qx + az * qw
    # q_mix = q_red_full* ⊗ q_d  (a rotation about body z, up to rounding)
    m0 = r0 * dw + r1 * dx + r2 * dy + r3 * dz
    m3 = r0 * dz - r1 * dy + r2 * dx - r3 * dw
    if m0 < 0.0:
        m0, m3 = -m0, -m3
    m0 = min(1.0, m0)
    m3 = max(-1.0, min(1.0, m3))
    half = w * math.acos(m0)
    if m3 < 0.0:
        half = -half
    c0, c3 = math.cos(half), math.sin(half)
    # q_red_full ⊗ [c0, 0, 0, c3]
    return (r0 * c0 - r3 * c3, r1 * c0 + r2 * c3, r2 * c0 - r1 * c3, r3 * c0 + r0 * c3)


class NonlinearController(LawBase):
    """Lecture's cascade ω_d = k_p sin(μ/2) η → M = ω × Jω + K(ω_d − ω); see the module doc."""

    param_prefix = "NL"

    def reset(self) -> None:
        self.integral = [0.0, 0.0, 0.0]  # N·m
        self.omega_d = (0.0, 0.0, 0.0)  # rad/s, the last desired body rate
        self._last_cmd = (0.0, 0.0, 0.0)
        self._frozen = [False, False, False]

    def update(self, estimate: Estimate, setpoint: AttitudeSetpoint, dt: float) -> Wrench:
        g = self.gains
        q = estimate.q_wb
        qd = setpoint.q_d
        if g.yaw_weight < 1.0:
            qd = tilt_prioritised_target(q, qd, g.yaw_weight)
        w, x, y, z = q
        dw, dx, dy, dz = qd
        # q_e = q* ⊗ q_d, vector part = sin(μ/2) η, sign chosen so cos(μ/2) ≥ 0
        e0 = w * dw + x * dx + y * dy + z * dz
        e1 = w * dx - x * dw - y * dz + z * dy
        e2 = w * dy + x * dz - y * dw - z * dx
        e3 = w * dz - x * dy + y * dx - z * dw
        if e0 < 0.0:
            e1, e2, e3 = -e1, -e2, -e3
        kp, rm, ff = g.k_p, g.rate_max, setpoint.omega_ff_b
        wd = [kp[0] * e1 + ff[0], kp[1] * e2 + ff[1], kp[2] * e3 + ff[2]]
        for k in range(3):
            if wd[k] > rm[k]:
                wd[k] = rm[k]
            elif wd[k] < -rm[k]:
                wd[k] = -rm[k]
        self.omega_d = (wd[0], wd[1], wd[2])

        p, qr, r = estimate.omega_b
        ix, iy, iz = g.inertia
        if g.gyroscopic:
            # ω × Jω
            gx = qr * iz * r - r * iy * qr
            gy = r * ix * p - p * iz * r
            gz = p * iy * qr - qr * ix * p
        else:
            gx = gy = gz = 0.0
        om = (p, qr, r)
        gyro = (gx, gy, gz)
        kr, ki, kff, mm = g.k_rate, g.k_i_rate, g.k_ff, g.moment_max
        integral, im = self.integral, g.i_max
        out = [0.0, 0.0, 0.0]
        for k in range(3):
            e = wd[k] - om[k]
            u = gyro[k] + kr[k] * e + integral[k] + kff[k] * wd[k]
            u_sat = mm[k] if u > mm[k] else -mm[k] if u < -mm[k] else u
            out[k] = u_sat
            if ki[k] != 0.0 and not ((u_sat != u or self._frozen[k]) and e * u > 0.0):
                i_new = integral[k] + ki[k] * e * dt
                integral[k] = im if i_new > im else -im if i_new < -im else i_new
        self._frozen = [False, False, False]
        self._last_cmd = (out[0], out[1], out[2])
        return Wrench(setpoint.thrust, out[0], out[1], out[2])

    def track(self, achieved: Wrench) -> None:
        """The mixer's achieved wrench: an axis it cut is not integrated further that way."""
        got = (achieved.mx, achieved.my, achieved.mz)
        for k in range(3):
            if abs(got[k] - self._last_cmd[k]) > 1e-9:
                self._frozen[k] = True


#: the bundled outer-loop gain (1/s) on fast rotors (lag ≤ TAU_FAST) and on slow ones
#: (lag ≥ TAU_SLOW, companion/control/base.py)
KP_FAST, KP_SLOW = 9.0, 7.0


def outer_gain(motor_tau: float) -> float:
    """The bundled tilt gain k_p for rotors of lag ``motor_tau``: 9 1/s up to 0.05 s, 7 1/s
    from 0.08 s, linear between.

    With the 20 rad/s rate loop the small-angle cascade is s² + b s + (k_p/2) b, b = 20 rad/s:
    k_p = 7 puts its slow pole at 4.5 rad/s, a 10–90 % rise of 0.49 s, at the pilot tilt
    steps' 0.5 s limit, and 40–80 ms of link latency failed it on the 1.25 kg quads; k_p = 9
    puts the pole at 6.8 rad/s. Slower rotors cannot carry that, their lag being inside the
    rate loop. The envelope campaign's flights of this law (issue 16; 103 per airframe),
    passed per k_p:

    k_p (1/s)                          5     6     7     8     9    10
    quad-1250, quad-x-px4 (0.05 s)     ·     ·   177     ·   203   203   of 206
    quad-offboard (0.08 s)             ·     ·   100    96    83     ·   of 103
    quad-650 (0.178 s)                 ·     ·    83     ·    52     ·   of 103 (9: 5 crashes)
    quad-offboard and quad-650       103   114   183     ·     ·     ·   of 206
    """
    return by_rotor_lag(motor_tau, KP_FAST, KP_SLOW)


def for_airframe(airframe) -> NonlinearController:
    """The bundled ``nonlinear`` law: k_p from the rotors' lag (:func:`outer_gain`; 6 1/s on
    yaw), a 20 rad/s rate loop (tuned as companion/registry.py says; grid k_p 4–10 × rate-loop
    bandwidth 10–26 rad/s, 0.90 s, on quad-1250 gave k_p 7, which the envelope raised)."""
    kp = outer_gain(airframe.motor.tau)
    return NonlinearController(NonlinearGains.for_inertia(airframe.inertia, rate_bw=20.0,
                                                          k_p=(kp, kp, 6.0)))
