"""Quaternions, rotations and ZYX Euler angles, as pure functions on plain floats.

Conventions (../shared/DESIGN.md):
- Quaternions are Hamilton, scalar first ``q = (w, x, y, z)``, and ``q_wb`` rotates body (FRD)
  vectors into the world (NED): ``v_w = q_wb ⊗ v_b ⊗ q_wb*``. This is MAVLink's
  ATTITUDE_QUATERNION convention.
- Euler angles are ZYX: ``R = Rz(yaw) · Ry(pitch) · Rx(roll)`` as in MAVLink ATTITUDE.
- Rotation matrices are row-major 3×3 tuples of tuples, ``R(q) v_b = v_w``.

Everything takes and returns tuples of floats so the same code serves the 1 kHz physics loop
(where numpy's per-call overhead on 3-vectors costs more than the arithmetic) and analysis.
Functions also accept any length-matching sequence (lists, numpy arrays).

Formulas: standard quaternion algebra (e.g. Solà, "Quaternion kinematics for the error-state
Kalman filter", 2017, eqs. 12, 101, 115, 290).
"""

from __future__ import annotations

import math
from typing import Sequence

__all__ = [
    "IDENTITY",
    "tilt_between",
    "quat_mul",
    "quat_conj",
    "quat_normalize",
    "quat_rotate",
    "quat_rotate_inv",
    "quat_to_matrix",
    "matrix_to_quat",
    "quat_to_euler",
    "euler_to_quat",
    "quat_exp",
    "quat_log",
    "quat_error",
    "quat_angle",
    "quat_canonical",
    "cross",
    "dot",
    "norm",
]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)


def quat_mul(p: Sequence[float], q: Sequence[float]) -> Quat:
    """Hamilton product ``p ⊗ q``."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def quat_conj(q: Sequence[float]) -> Quat:
    """Conjugate ``q*`` (the inverse of a unit quaternion)."""
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q: Sequence[float]) -> Quat:
    """``q / |q|``; raises ValueError for a zero or non-finite quaternion."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not (n > 0.0 and math.isfinite(n)):
        raise ValueError(f"cannot normalise quaternion {tuple(q)!r}")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_canonical(q: Sequence[float]) -> Quat:
    """The same rotation with ``w ≥ 0`` (q and −q are one rotation); a half turn (``w = 0``,
    either sign of zero) with its first non-zero axis component positive, so that q and −q
    give one answer there too."""
    w, x, y, z = q
    if w < 0.0 or (w == 0.0 and (x < 0.0 or (x == 0.0 and (y < 0.0 or (y == 0.0 and z < 0.0))))):
        return (-w, -x, -y, -z)
    return (w, x, y, z)


def quat_rotate(q: Sequence[float], v: Sequence[float]) -> Vec3:
    """``q ⊗ [0, v] ⊗ q*`` for unit q: a body vector expressed in the world frame."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 (q_vec × v); v' = v + w t + q_vec × t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


def quat_rotate_inv(q: Sequence[float], v: Sequence[float]) -> Vec3:
    """``q* ⊗ [0, v] ⊗ q`` for unit q: a world vector expressed in the body frame."""
    return quat_rotate((q[0], -q[1], -q[2], -q[3]), v)


def quat_to_matrix(q: Sequence[float]) -> tuple[Vec3, Vec3, Vec3]:
    """Rotation matrix R with ``R v_b = v_w`` for unit q."""
    w, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (
        (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)),
        (2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)),
        (2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)),
    )


def matrix_to_quat(m: Sequence[Sequence[float]]) -> Quat:
    """Unit quaternion (w ≥ 0) of a rotation matrix, by Shepperd's method (stable everywhere)."""
    m00, m01, m02 = m[0][0], m[0][1], m[0][2]
    m10, m11, m12 = m[1][0], m[1][1], m[1][2]
    m20, m21, m22 = m[2][0], m[2][1], m[2][2]
    trace = m00 + m11 + m22
    if trace > max(m00, m11, m22):
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    return quat_canonical(quat_normalize(q))


def quat_to_euler(q: Sequence[float]) -> Vec3:
    """ZYX Euler angles ``(roll, pitch, yaw)`` in radians; roll, yaw in [−π, π], |pitch| ≤ π/2.

    Half-angle form (Bernardes & Viollet, "Quaternion to Euler angles conversion", PLoS ONE
    2022, as scipy uses): with ``a = w − y, b = x + z, c = w + y, d = z − x``,
    ``pitch = 2 atan2(|(c, d)|, |(a, b)|) − π/2``, ``σ = atan2(b, a)``, ``δ = atan2(d, c)``,
    ``roll = σ − δ``, ``yaw = σ + δ``. It is accurate to rounding everywhere, also next to
    gimbal lock; at pitch = ±π/2 exactly only roll ∓ yaw is defined and the split returned is
    one that reproduces the rotation.
    """
    w, x, y, z = q
    a, b, c, d = w - y, x + z, w + y, z - x
    pitch = 2.0 * math.atan2(math.hypot(c, d), math.hypot(a, b)) - 0.5 * math.pi
    half_sum, half_diff = math.atan2(b, a), math.atan2(d, c)
    tau = 2.0 * math.pi
    return (math.remainder(half_sum - half_diff, tau), pitch,
            math.remainder(half_sum + half_diff, tau))


def euler_to_quat(roll: float, pitch: float, yaw: float) -> Quat:
    """Quaternion of ZYX Euler angles: ``q = q_z(yaw) ⊗ q_y(pitch) ⊗ q_x(roll)``."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_exp(rv: Sequence[float]) -> Quat:
    """Exponential map: rotation vector (axis · angle, rad) → unit quaternion.

    ``exp(θ u) = [cos(θ/2), sin(θ/2) u]``; the series near zero keeps it exact to rounding.
    """
    x, y, z = rv
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-8:
        # sin(θ/2)/θ ≈ 1/2 − θ²/48
        k = 0.5 - angle * angle / 48.0
        return quat_normalize((1.0 - angle * angle / 8.0, k * x, k * y, k * z))
    k = math.sin(0.5 * angle) / angle
    return (math.cos(0.5 * angle), k * x, k * y, k * z)


def quat_log(q: Sequence[float]) -> Vec3:
    """Inverse of :func:`quat_exp` on the shortest path: unit q → rotation vector, |θ| ≤ π."""
    w, x, y, z = quat_canonical(q)
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return (2.0 * x, 2.0 * y, 2.0 * z)
    k = 2.0 * math.atan2(s, w) / s
    return (k * x, k * y, k * z)


def quat_error(q_target: Sequence[float], q: Sequence[float]) -> Quat:
    """Shortest-path error in body axes: ``q_e = q* ⊗ q_target`` with ``w ≥ 0``.

    ``q ⊗ q_e = q_target``: q_e is the rotation, in the current body frame, that takes the
    current attitude to the target; ``quat_log(q_e)`` is the body-axis error vector.
    """
    return quat_canonical(quat_mul(quat_conj(q), q_target))


def quat_angle(p: Sequence[float], q: Sequence[float]) -> float:
    """Angle (rad, 0..π) of the rotation between two unit quaternions."""
    d = abs(p[0] * q[0] + p[1] * q[1] + p[2] * q[2] + p[3] * q[3])
    return 2.0 * math.acos(min(1.0, d))


def tilt_between(p: Sequence[float], q: Sequence[float]) -> float:
    """Angle (rad, 0..π) between the body z axes (the thrust axes) of two attitudes: the
    third columns of R(p) and R(q); a turn about the vertical (heading) does not count."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    a = (2.0 * (px * pz + pw * py), 2.0 * (py * pz - pw * px), 1.0 - 2.0 * (px * px + py * py))
    b = (2.0 * (qx * qz + qw * qy), 2.0 * (qy * qz - qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy))
    c = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    return math.acos(max(-1.0, min(1.0, c)))


def cross(a: Sequence[float], b: Sequence[float]) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a: Sequence[float], b: Sequence[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def norm(a: Sequence[float]) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
