"""Attitude from two (or more) vector observations: QUEST and TRIAD.

The off-board testbed (quaternion-offboard-controller.txt, §V) feeds accelerometer and
magnetometer readings to QUEST [Shuster & Oh 1981] to get an absolute, drift-free but noisy
``q_QUEST`` that slowly corrects the integrated gyro.

Frames: body observations ``b_i`` (FRD) and their world references ``r_i`` (NED) satisfy
``r_i = R(q_wb) b_i``. Shuster's attitude matrix maps reference → body, ``A = R(q_wb)ᵀ``, and his
quaternion ``(q_vec, q4)`` with ``A = (q4² − |q_vec|²) I + 2 q_vec q_vecᵀ − 2 q4 [q_vec ×]`` is
exactly the Hamilton ``q_wb = (q4, q_vec)``, so QUEST's output needs no conversion.

QUEST (Shuster 1981; Markley & Crassidis 2014 §5.3): with ``B = Σ a_i b_i r_iᵀ``, ``S = B + Bᵀ``,
``z = Σ a_i b_i × r_i``, ``σ = tr B``, ``κ = tr adj S``, ``Δ = det S``, the largest eigenvalue
of Davenport's K solves ``λ⁴ − (a + b) λ² − c λ + (a b + c σ − d) = 0`` with ``a = σ² − κ``,
``b = σ² + zᵀz``, ``c = Δ + zᵀ S z``, ``d = zᵀ S² z`` (Newton from ``λ₀ = Σ a_i``); then
``α = λ² − σ² + κ``, ``β = λ − σ``, ``γ = (λ + σ) α − Δ``, ``X = (α I + β S + S²) z`` and
``q = (γ, X) / |(γ, X)|``. At 180° rotations γ → 0; the method of sequential rotations solves
for a reference frame turned by 180° about x, y or z instead and turns the answer back.

Gravity and field: the accelerometer's specific force ``f_b = Rᵀ(a_w − g_w)`` pairs with the world
vector ``a_w − g_w`` (``−g_w`` = straight up when the vehicle does not accelerate);
the magnetometer ``m_b = Rᵀ m_w``. :func:`accel_mag_quat` optionally keeps only the horizontal part of
the magnetic pair (``heading_only``) so the field, disturbed or not, moves the heading and never
the tilt; then the two pairs are orthonormal and QUEST equals TRIAD.
"""

from __future__ import annotations

import math
from typing import Sequence

from mavhil.geometry import matrix_to_quat, quat_canonical, quat_mul

__all__ = ["quest", "triad", "accel_mag_quat"]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def _quest_once(bs, rs, ws) -> tuple[Quat, float]:
    b00 = b01 = b02 = b10 = b11 = b12 = b20 = b21 = b22 = 0.0
    zx = zy = zz = 0.0
    lam = 0.0
    for (bx, by, bz), (rx, ry, rz), a in zip(bs, rs, ws):
        b00 += a * bx * rx; b01 += a * bx * ry; b02 += a * bx * rz
        b10 += a * by * rx; b11 += a * by * ry; b12 += a * by * rz
        b20 += a * bz * rx; b21 += a * bz * ry; b22 += a * bz * rz
        zx += a * (by * rz - bz * ry)
        zy += a * (bz * rx - bx * rz)
        zz += a * (bx * ry - by * rx)
        lam += a
    s00, s11, s22 = 2.0 * b00, 2.0 * b11, 2.0 * b22
    s01, s02, s12 = b01 + b10, b02 + b20, b12 + b21
    sigma = b00 + b11 + b22
    kappa = (s11 * s22 - s12 * s12) + (s00 * s22 - s02 * s02) + (s00 * s11 - s01 * s01)
    delta = (s00 * (s11 * s22 - s12 * s12) - s01 * (s01 * s22 - s12 * s02)
             + s02 * (s01 * s12 - s11 * s02))
    # S z and S² z
    szx = s00 * zx + s01 * zy + s02 * zz
    szy = s01 * zx + s11 * zy + s12 * zz
    szz = s02 * zx + s12 * zy + s22 * zz
    s2zx = s00 * szx + s01 * szy + s02 * szz
    s2zy = s01 * szx + s11 * szy + s12 * szz
    s2zz = s02 * szx + s12 * szy + s22 * szz
    ztz = zx * zx + zy * zy + zz * zz
    a_ = sigma * sigma - kappa
    b_ = sigma * sigma + ztz
    c_ = delta + zx * szx + zy * szy + zz * szz
    d_ = zx * s2zx + zy * s2zy + zz * s2zz
    k0 = a_ * b_ + c_ * sigma - d_
    ab = a_ + b_
    for _ in range(20):
        l2 = lam * lam
        p = l2 * l2 - ab * l2 - c_ * lam + k0
        dp = 4.0 * l2 * lam - 2.0 * ab * lam - c_
        if dp == 0.0:
            break
        step = p / dp
        lam -= step
        if abs(step) < 1e-15 * max(1.0, abs(lam)):
            break
    alpha = lam * lam - sigma * sigma + kappa
    beta = lam - sigma
    gamma = (lam + sigma) * alpha - delta
    x0 = alpha * zx + beta * szx + s2zx
    x1 = alpha * zy + beta * szy + s2zy
    x2 = alpha * zz + beta * szz + s2zz
    n = math.sqrt(gamma * gamma + x0 * x0 + x1 * x1 + x2 * x2)
    if not n > 0.0:
        return (1.0, 0.0, 0.0, 0.0), 0.0, 0.0
    return (gamma / n, x0 / n, x1 / n, x2 / n), abs(gamma) / n, n / (lam * lam * lam)


# 180° turns of the reference frame: r' = P r (P about x, y, z) and their quaternions.
_FLIPS = (
    (lambda r: (r[0], -r[1], -r[2]), (0.0, 1.0, 0.0, 0.0)),
    (lambda r: (-r[0], r[1], -r[2]), (0.0, 0.0, 1.0, 0.0)),
    (lambda r: (-r[0], -r[1], r[2]), (0.0, 0.0, 0.0, 1.0)),
)


def quest(bodies: Sequence[Sequence[float]], refs: Sequence[Sequence[float]],
          weights: Sequence[float]) -> Quat:
    """Optimal ``q_wb`` (Wahba's problem) from unit body vectors and unit world references.

    ``weights`` a_i > 0 (inverse variances, normalised or not). Returns a unit quaternion with
    w ≥ 0. Needs at least two non-parallel pairs.
    """
    q, cos_half, size = _quest_once(bodies, refs, weights)
    if cos_half >= 0.5 and size > 1e-6:
        return quat_canonical(q)
    # Far from the identity γ loses precision (and vanishes at 180°). Solve again in the
    # reference frame turned by 180° about the axis of q's largest component, where the
    # answer's scalar part is that component (|q4'| ≥ 1/2), and turn back.
    # When even the vector part is lost in rounding (size ≈ 0: a rotation of 180° exactly), q
    # says nothing: try all three turns; their unnormalised sizes n = Π(λ_max − λ_i)·|q4'|
    # share the eigenvalue gaps, so the largest is the best conditioned.
    if size > 1e-6:
        k = max(range(1, 4), key=lambda i: abs(q[i]))
        candidates = (_FLIPS[k - 1],)
    else:
        candidates = _FLIPS
    best, best_size = q, -1.0
    for flip, p in candidates:
        q2, _, size2 = _quest_once(bodies, [flip(r) for r in refs], weights)
        if size2 > best_size:
            # R' = P R  ⇒  q_wb = p* ⊗ q'
            best, best_size = quat_mul((p[0], -p[1], -p[2], -p[3]), q2), size2
    return quat_canonical(best)


def _triad_frame(v1, v2):
    n1 = math.sqrt(v1[0] ** 2 + v1[1] ** 2 + v1[2] ** 2)
    t1 = (v1[0] / n1, v1[1] / n1, v1[2] / n1)
    c = (t1[1] * v2[2] - t1[2] * v2[1], t1[2] * v2[0] - t1[0] * v2[2],
         t1[0] * v2[1] - t1[1] * v2[0])
    nc = math.sqrt(c[0] ** 2 + c[1] ** 2 + c[2] ** 2)
    if not nc > 1e-12:
        raise ValueError("TRIAD needs two non-parallel vectors")
    t2 = (c[0] / nc, c[1] / nc, c[2] / nc)
    t3 = (t1[1] * t2[2] - t1[2] * t2[1], t1[2] * t2[0] - t1[0] * t2[2],
          t1[0] * t2[1] - t1[1] * t2[0])
    return t1, t2, t3


def triad(b1: Sequence[float], b2: Sequence[float], r1: Sequence[float],
          r2: Sequence[float]) -> Quat:
    """TRIAD ``q_wb``: the primary pair (b1 → r1) exactly, the secondary only about it.

    Orthonormal triads ``t = (v1, v1×v2/|·|, t1×t2)`` in both frames; ``R = T_r T_bᵀ``.
    """
    bt = _triad_frame(b1, b2)
    rt = _triad_frame(r1, r2)
    m = tuple(tuple(sum(rt[k][i] * bt[k][j] for k in range(3)) for j in range(3))
              for i in range(3))
    return matrix_to_quat(m)


def accel_mag_quat(f_b: Sequence[float], m_b: Sequence[float], m_w: Sequence[float],
                   a_w: Sequence[float] = (0.0, 0.0, 0.0), *, method: str = "quest",
                   heading_only: bool = True, w_accel: float = 1.0,
                   w_mag: float = 0.1, gravity: float = 9.80665) -> Quat:
    """``q_wb`` from specific force ``f_b`` (m/s²) and field ``m_b`` (any unit, same as m_w).

    Pairs: ``−f_b`` ↔ ``g_w − a_w`` (down when not accelerating; ``a_w`` the world
    acceleration, m/s², when known, e.g. from GPS velocity) and ``m_b`` ↔ ``m_w`` (NED).
    ``heading_only`` replaces the magnetic pair by its parts orthogonal to the gravity pair.
    """
    b1 = (-f_b[0], -f_b[1], -f_b[2])
    r1 = (-a_w[0], -a_w[1], gravity - a_w[2])
    n = math.sqrt(b1[0] ** 2 + b1[1] ** 2 + b1[2] ** 2)
    nr = math.sqrt(r1[0] ** 2 + r1[1] ** 2 + r1[2] ** 2)
    b1 = (b1[0] / n, b1[1] / n, b1[2] / n)
    r1 = (r1[0] / nr, r1[1] / nr, r1[2] / nr)
    if heading_only:
        b2 = _perp(m_b, b1)
        r2 = _perp(m_w, r1)
    else:
        b2 = _unit(m_b)
        r2 = _unit(m_w)
    if method == "triad":
        return triad(b1, b2, r1, r2)
    return quest((b1, b2), (r1, r2), (w_accel, w_mag))


def _unit(v) -> Vec3:
    n = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    return (v[0] / n, v[1] / n, v[2] / n)


def _perp(v, u) -> Vec3:
    d = v[0] * u[0] + v[1] * u[1] + v[2] * u[2]
    return _unit((v[0] - d * u[0], v[1] - d * u[1], v[2] - d * u[2]))
