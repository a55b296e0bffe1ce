"""The EKFs' covariance arithmetic as loops numba compiles: the same equations, ~20× cheaper.

Imported only by companion/estimators/kalman_jit.py when an EKF is built (it imports numba).
On 7 states (the attitude EKF) each small numpy call costs a microsecond or two of dispatch
for a few hundred flops, and a frame's filter made about forty of them: its update was the
largest stage of a closed-loop frame (bench/frame.py, issue 17). These kernels do the same
arithmetic in explicit loops, compiled in ``nopython`` mode without fastmath (IEEE double
arithmetic in the loops' order); the numpy code they stand in for (ekf_attitude.py) stays as
the path taken without numba, and tests/estimators/test_kalman_jit.py holds the two to 1e-12.
They differ only by rounding: numpy's products go through BLAS, which sums in its own order.

- :func:`fuse`, the χ²-gated update of ekf_attitude.gated_fuse (filterpy's EKF update
  equations): ``PHᵀ = P Hᵀ``, ``S = H P Hᵀ + R``; each block b gated on
  ``d² = y_bᵀ S_b⁻¹ y_b`` against its threshold (its first residual wrapped to [−π, π) if it
  is an angle); the accepted rows k fused at once: ``K = PHᵀ_k S_k⁻¹``, ``x ← x + K y_k``,
  ``P ← (I − K H_k) P (I − K H_k)ᵀ + K R_k Kᵀ`` (Joseph form).
- :func:`attitude_fuse`, the attitude EKF's own blocks built and fused in one call: the
  gravity direction (``h_dir``/``H_dir`` of ekf_attitude.py: ``R(q)ᵀ u``, its 3 × 7 Jacobian,
  ``R = σ² I``) and the heading (``h_yaw``/``H_heading``, an angle), written with the same
  expressions in the same order, then :func:`fuse`. Building those small numpy blocks and
  stacking them cost three times the fusion itself; the numbers are the same to the bit
  (tests/estimators/test_kalman_jit.py).
- :func:`propagate_attitude`, the attitude EKF's covariance prediction
  ``P ← F P Fᵀ + Q``, ``Q = [σ_g² G Gᵀ, 0; 0, σ_b² dt I]`` with ``G = F[:4, 4:]``.
- :func:`project_unit`, the attitude EKF's projection through the quaternion's
  normalisation: ``P ← J P Jᵀ``, ``J = blockdiag((I − q qᵀ)/n, I)``, then symmetrised.

``cache=True``: numba keeps the machine code in this package's ``__pycache__``, or in its
user-wide cache when that is not writable; only the first EKF built on a machine compiles.
"""

from __future__ import annotations

import math

import numpy as np

from numba import njit

__all__ = ["fuse", "attitude_fuse", "propagate_attitude", "project_unit"]

TWO_PI = 2.0 * math.pi


@njit(cache=True)
def _inverse(A: np.ndarray) -> np.ndarray:
    """A⁻¹ by Gauss–Jordan elimination with partial pivoting (A square, invertible)."""
    m = A.shape[0]
    M = A.copy()
    inv = np.eye(m)
    for c in range(m):
        p = c
        for r in range(c + 1, m):
            if abs(M[r, c]) > abs(M[p, c]):
                p = r
        if p != c:
            for j in range(m):
                M[c, j], M[p, j] = M[p, j], M[c, j]
                inv[c, j], inv[p, j] = inv[p, j], inv[c, j]
        d = M[c, c]
        for j in range(m):
            M[c, j] /= d
            inv[c, j] /= d
        for r in range(m):
            if r != c:
                f = M[r, c]
                if f != 0.0:
                    for j in range(m):
                        M[r, j] -= f * M[c, j]
                        inv[r, j] -= f * inv[c, j]
    return inv


@njit(cache=True)
def _product(A: np.ndarray, B: np.ndarray, transpose_b: bool) -> np.ndarray:
    """``A B`` (``A Bᵀ`` with ``transpose_b``), each element summed over j in ascending
    order."""
    cols = B.shape[0] if transpose_b else B.shape[1]
    out = np.empty((A.shape[0], cols))
    for r in range(A.shape[0]):
        for c in range(cols):
            s = 0.0
            for j in range(A.shape[1]):
                s += A[r, j] * (B[c, j] if transpose_b else B[j, c])
            out[r, c] = s
    return out


@njit(cache=True)
def _mahalanobis(y: np.ndarray, S: np.ndarray, i: int, m: int) -> float:
    """``y[i:i+m]ᵀ S[i:i+m, i:i+m]⁻¹ y[i:i+m]``: 1 to 3 rows by the adjugate (as
    ekf_attitude._mahalanobis), more by the inverse."""
    if m == 1:
        return y[i] * y[i] / S[i, i]
    if m == 2:
        a, b, d = S[i, i], S[i, i + 1], S[i + 1, i + 1]
        y0, y1 = y[i], y[i + 1]
        return (d * y0 * y0 - 2.0 * b * y0 * y1 + a * y1 * y1) / (a * d - b * b)
    if m == 3:
        a, b, c = S[i, i], S[i, i + 1], S[i, i + 2]
        d, e, f = S[i + 1, i + 1], S[i + 1, i + 2], S[i + 2, i + 2]
        A, B, C = d * f - e * e, c * e - b * f, b * e - c * d
        D, E, F = a * f - c * c, b * c - a * e, a * d - b * b
        det = a * A + b * B + c * C
        y0, y1, y2 = y[i], y[i + 1], y[i + 2]
        return (A * y0 * y0 + D * y1 * y1 + F * y2 * y2
                + 2.0 * (B * y0 * y1 + C * y0 * y2 + E * y1 * y2)) / det
    Si = _inverse(S[i:i + m, i:i + m].copy())
    s = 0.0
    for r in range(m):
        for c in range(m):
            s += y[i + r] * Si[r, c] * y[i + c]
    return s


@njit(cache=True)
def fuse(x: np.ndarray, P: np.ndarray, H: np.ndarray, R: np.ndarray, y: np.ndarray,
         sizes: np.ndarray, gates: np.ndarray, angles: np.ndarray, ok: np.ndarray):
    """The gated update (module docstring) of state x (n) and covariance P (n × n), in place,
    for the blocks' stacked rows H (m × n), noise R (m × m, block-diagonal) and residuals
    y = z − h(x) (m, wrapped here where ``angles``); ``sizes``, ``gates``, ``angles``, one
    entry a block; ``ok`` (a block each) is set to the verdicts. Returns ``(worst d²/gate,
    blocks rejected)``."""
    PHT = _product(P, H, True)
    S = _product(H, PHT, False) + R
    worst = 0.0
    rejected = 0
    kept = 0
    i = 0
    for b in range(sizes.shape[0]):
        k = sizes[b]
        if angles[b]:
            y[i] = (y[i] + math.pi) % TWO_PI - math.pi
        ratio = _mahalanobis(y, S, i, k) / gates[b]
        if ratio > worst:
            worst = ratio
        ok[b] = not ratio > 1.0
        if ok[b]:
            kept += k
        else:
            rejected += 1
        i += k
    if kept == 0:
        return worst, rejected
    rows = np.empty(kept, dtype=np.int64)
    i = 0
    j = 0
    for b in range(sizes.shape[0]):
        for r in range(sizes[b]):
            if ok[b]:
                rows[j] = i + r
                j += 1
        i += sizes[b]
    _kalman_update(x, P, H, R, y, PHT, S, rows)
    return worst, rejected


@njit(cache=True)
def attitude_fuse(x0, P0, has_dir, z0, z1, z2, u0, u1, u2, var_dir, gate_dir, has_yaw, psi,
                  var_yaw, gate_yaw, ok):
    """The gated update of the attitude EKF's state ``x0`` (7) and covariance ``P0`` by a
    direction block (``has_dir``: z = the measured unit vector, u = its world direction,
    ``var_dir`` its variance per axis) and a heading block (``has_yaw``: ``psi`` rad, an
    angle), in that order; ``ok`` (a block each present) gets the verdicts. Returns
    ``(worst d²/gate, blocks rejected, x, P)``, x and P new arrays."""
    m = (3 if has_dir else 0) + (1 if has_yaw else 0)
    nb = (1 if has_dir else 0) + (1 if has_yaw else 0)
    H = np.zeros((m, 7))
    R = np.zeros((m, m))
    y = np.empty(m)
    sizes = np.empty(nb, dtype=np.int64)
    gates = np.empty(nb)
    angles = np.zeros(nb, dtype=np.bool_)
    w, qx, qy, qz = x0[0], x0[1], x0[2], x0[3]
    i = 0
    b = 0
    if has_dir:  # h_dir, H_dir (ekf_attitude.py), term for term
        r0, r1, r2 = u0, u1, u2
        y[0] = z0 - ((1 - 2 * (qy * qy + qz * qz)) * r0 + 2 * (qx * qy + w * qz) * r1
                     + 2 * (qx * qz - w * qy) * r2)
        y[1] = z1 - (2 * (qx * qy - w * qz) * r0 + (1 - 2 * (qx * qx + qz * qz)) * r1
                     + 2 * (qy * qz + w * qx) * r2)
        y[2] = z2 - (2 * (qx * qz + w * qy) * r0 + 2 * (qy * qz - w * qx) * r1
                     + (1 - 2 * (qx * qx + qy * qy)) * r2)
        H[0, 0] = 2 * qz * r1 - 2 * qy * r2
        H[0, 1] = 2 * qy * r1 + 2 * qz * r2
        H[0, 2] = -4 * qy * r0 + 2 * qx * r1 - 2 * w * r2
        H[0, 3] = -4 * qz * r0 + 2 * w * r1 + 2 * qx * r2
        H[1, 0] = -2 * qz * r0 + 2 * qx * r2
        H[1, 1] = 2 * qy * r0 - 4 * qx * r1 + 2 * w * r2
        H[1, 2] = 2 * qx * r0 + 2 * qz * r2
        H[1, 3] = -2 * w * r0 - 4 * qz * r1 + 2 * qy * r2
        H[2, 0] = 2 * qy * r0 - 2 * qx * r1
        H[2, 1] = 2 * qz * r0 - 2 * w * r1 - 4 * qx * r2
        H[2, 2] = 2 * w * r0 + 2 * qz * r1 - 4 * qy * r2
        H[2, 3] = 2 * qx * r0 + 2 * qy * r1
        for k in range(3):
            R[k, k] = var_dir
        sizes[0] = 3
        gates[0] = gate_dir
        i, b = 3, 1
    if has_yaw:  # h_yaw, H_heading
        y[i] = psi - math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        H[i, 0] = -2.0 * qz
        H[i, 1] = -2.0 * qy
        H[i, 2] = 2.0 * qx
        H[i, 3] = 2.0 * w
        R[i, i] = var_yaw
        sizes[b] = 1
        gates[b] = gate_yaw
        angles[b] = True
    x = x0.copy()
    P = P0.copy()
    worst, rejected = fuse(x, P, H, R, y, sizes, gates, angles, ok)
    return worst, rejected, x, P


@njit(cache=True)
def _kalman_update(x, P, H, R, y, PHT, S, rows) -> None:
    """``K = PHᵀ_k S_k⁻¹``, ``x += K y_k``, ``P ← (I − K H_k) P (I − K H_k)ᵀ + K R_k Kᵀ`` on
    the accepted rows k, in place."""
    n = P.shape[0]
    k = rows.shape[0]
    Sk = np.empty((k, k))
    for r in range(k):
        for c in range(k):
            Sk[r, c] = S[rows[r], rows[c]]
    SI = _inverse(Sk)
    K = np.zeros((n, k))
    for r in range(n):
        for c in range(k):
            s = 0.0
            for j in range(k):
                s += PHT[r, rows[j]] * SI[j, c]
            K[r, c] = s
    for r in range(n):
        s = 0.0
        for j in range(k):
            s += K[r, j] * y[rows[j]]
        x[r] += s
    A = np.eye(n)  # I − K H_k
    for r in range(n):
        for c in range(n):
            s = 0.0
            for j in range(k):
                s += K[r, j] * H[rows[j], c]
            A[r, c] -= s
    AP = _product(A, P, False)
    KR = np.empty((n, k))
    for r in range(n):
        for c in range(k):
            s = 0.0
            for j in range(k):
                s += K[r, j] * R[rows[j], rows[c]]
            KR[r, c] = s
    for r in range(n):
        for c in range(n):
            s = 0.0
            for j in range(n):
                s += AP[r, j] * A[c, j]
            t = 0.0
            for j in range(k):
                t += KR[r, j] * K[c, j]
            P[r, c] = s + t


@njit(cache=True)
def propagate_attitude(P: np.ndarray, F: np.ndarray, gyro_var: float, bias_var: float):
    """``F P Fᵀ + Q`` (module docstring) for the attitude EKF's 7 states: a new matrix."""
    out = _product(_product(F, P, False), F, True)
    for r in range(4):
        for c in range(4):
            s = 0.0
            for j in range(4, 7):
                s += F[r, j] * F[c, j]
            out[r, c] += gyro_var * s
    for d in range(4, 7):
        out[d, d] += bias_var
    return out


@njit(cache=True)
def project_unit(P: np.ndarray, w: float, qx: float, qy: float, qz: float, n: float):
    """``J P Jᵀ`` symmetrised (module docstring), q = (w, qx, qy, qz) already divided by its
    norm n: a new matrix."""
    q = (w, qx, qy, qz)
    J = np.eye(7)
    for r in range(4):
        for c in range(4):
            J[r, c] = ((1.0 if r == c else 0.0) - q[r] * q[c]) / n
    out = _product(_product(J, P, False), J, True)
    for r in range(7):
        for c in range(r + 1, 7):
            a = 0.5 * (out[r, c] + out[c, r])
            out[r, c] = a
            out[c, r] = a
    return out
