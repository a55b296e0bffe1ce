"""Attitude EKF (quaternion + gyro bias) on filterpy, with chi-square gating.

The disturbance-and-noise study (pid-ekf-disturbance-noise.txt §2.5, eqs. 11–19) filters the
quad-rotor's noisy sensors with an EKF: ``x_{k+1} = f(x_k, u_k) + w_k``, ``y_k = h(x_k) + v_k``,
Jacobians ``A = ∂f/∂x``, ``C = ∂h/∂x``. Here the state is ``x = [q_w, q_x, q_y, q_z, b_x, b_y,
b_z]`` (q = q_wb, body FRD → world NED; b the gyro bias in body axes, rad/s):

- predict, gyro ω (rad/s) over dt: ``q' = q ⊗ exp((ω − b) dt)``, ``b' = b``;
  ``∂q'/∂q = R_exp`` (right-multiplication by exp), ``∂q'/∂b = −dt L(q) J_exp``.
- accelerometer: ``z = f_b / ‖f_b‖`` and ``h(q) = R(q)ᵀ u`` with ``u = (a_w − g)/‖a_w − g‖``
  (``−e_z`` up when unaccelerated), noise inflated by ``|‖f‖ − g|`` (a multirotor's accel
  x/y read drag, not gravity, while it accelerates) and, with GPS, by the horizontal
  acceleration the last two GPS velocities show, ``|Δv_h / Δt| / g`` (a level multirotor
  slowing down on its drag reads ‖f‖ ≈ g, yet its f is atan(a_h/g) off gravity: 11° at
  2 m/s², which fused at 50 Hz turned the tilt by 3–4° after a π/4 recovery and fed a z gyro
  bias of 1.6°/s); with GPS, the tilt from velocity matching (``velmatch``) enters as the
  same direction measurement.
- magnetometer, heading only: ``z = ψ_m`` from the field de-rotated by the estimated roll and
  pitch, ``h(q) = yaw(q) = atan2(2(wz + xy), 1 − 2(y² + z²))`` — a magnetic disturbance moves
  the heading, not the tilt. So its row is not the gradient of yaw(q), which away from level
  has components along the tilt (at 45° a heading innovation turned the tilt by degrees), but
  :func:`H_heading`: the yaw's rate along a turn about world z and zero along the tilt.
Each update is gated: Mahalanobis ``d² = yᵀ S⁻¹ y`` above the χ² quantile (``gate_p``) leaves the
state untouched and counts a rejection; after ``reopen_s`` of continuous accelerometer
rejection with ``‖f‖ ≈ g`` (not a tilted, accelerating multirotor, whose ‖f‖ = g / cos θ) and no
GPS velocity matching to go by, the attitude is re-initialised from TRIAD (so a 90° error
converges); after twice that of magnetometer rejection the heading alone is re-initialised.
A velocity match more than ``realign_deg`` off means the filter has lost its attitude (started
in flight at identity with the vehicle at π/4: the accelerometer reads thrust and agrees with any
estimate): it is re-aligned on the match and the field (``VelocityMatcher.realigned``, TRIAD),
its covariance and gyro bias started afresh; the next match checks it and re-aligns again past
``confirm_deg`` (complementary.py does the same). While GPS aids, the accelerometer's
disagreement (a manoeuvre, or the re-alignment itself) does not keep velocity matching out.

filterpy: the filter's state lives in a filterpy ``ExtendedKalmanFilter`` (``x``, ``P``, and
after an update ``S``, ``SI``, ``K``, ``y``), and the update is filterpy's EKF update, equation
for equation (gain ``K = P Hᵀ S⁻¹``, Joseph-form covariance), but written out in
:func:`_kalman_update` instead of calling ``ExtendedKalmanFilter.update``. That call cost more
than the rest of a frame's filter (the closed-loop benchmark runs this at 50 Hz against a 250 µs
budget for the whole companion): it recomputes ``P Hᵀ`` and S, which the χ² gate has already
formed, inverts S through scipy.linalg.inv's argument checks, and deep-copies z and copies x
and P into ``z``/``x_post``/``P_post``, which nothing here reads. The predict was already
written out (``P ← F P Fᵀ + Q`` with F from :func:`_transition`). With numba, the
prediction's ``F P Fᵀ + Q``, the gated update and the projection of P through the quaternion's
normalisation run as compiled loops instead (kalman_kernels.py: the same equations, held to
these to 1e-12); filterpy's ``S``, ``SI``, ``K`` are then not kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from numpy import dot
from numpy.linalg import inv
from scipy.stats import chi2

from companion.estimate import Estimate, EstimatorHealth
from companion.estimators.base import DEFAULT_MAG_NED, GRAVITY, finite, wrap_pi
from companion.estimators.kalman_jit import kernels
from companion.estimators.quest import accel_mag_quat
from companion.estimators.velmatch import VelocityMatcher
from mavhil.geometry import IDENTITY, quat_exp, quat_mul, quat_rotate_inv, quat_to_euler
from mavhil.measurements import SensorFrame

__all__ = ["AttitudeEkfConfig", "AttitudeEkf", "for_airframe", "f_att", "F_att", "quat_exp_jacobian",
           "h_dir", "H_dir", "h_yaw", "H_yaw", "H_heading", "gated_fuse"]


# ------------------------------------------------------------------ pure model functions
def _exp_jacobian_coeffs(a: float) -> tuple[float, float]:
    """``s = sin(a/2)/a`` and ``(ds/da)/a`` at rotation angle a (series below 1e-6 rad):
    ``∂ quat_exp(θ)/∂θ = [−½ s θᵀ; s I + (ds/da / a) θ θᵀ]``."""
    if a < 1e-6:
        return 0.5 - a * a / 48.0, -1.0 / 24.0
    return (math.sin(0.5 * a) / a,
            (0.5 * math.cos(0.5 * a) * a - math.sin(0.5 * a)) / (a * a * a))


def quat_exp_jacobian(rv) -> np.ndarray:
    """``∂ quat_exp(θ) / ∂θ`` (4 × 3) at rotation vector θ."""
    x, y, z = rv
    s, ds_over_a = _exp_jacobian_coeffs(math.sqrt(x * x + y * y + z * z))
    return np.array([
        [-0.5 * s * x, -0.5 * s * y, -0.5 * s * z],
        [s + ds_over_a * x * x, ds_over_a * x * y, ds_over_a * x * z],
        [ds_over_a * y * x, s + ds_over_a * y * y, ds_over_a * y * z],
        [ds_over_a * z * x, ds_over_a * z * y, s + ds_over_a * z * z]])


_I7 = np.eye(7)
_I4 = np.eye(4)
_I3 = np.eye(3)


def _lmat(q) -> np.ndarray:
    """L(q) with ``q ⊗ p = L(q) p``."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def _rmat(p) -> np.ndarray:
    """R(p) with ``q ⊗ p = R(p) q``."""
    w, x, y, z = p
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


def f_att(x: np.ndarray, gyro, dt: float) -> np.ndarray:
    """State transition: ``q ⊗ exp((ω − b) dt)``, bias constant."""
    q = (x[0], x[1], x[2], x[3])
    rv = ((gyro[0] - x[4]) * dt, (gyro[1] - x[5]) * dt, (gyro[2] - x[6]) * dt)
    qn = quat_mul(q, quat_exp(rv))
    return np.array([qn[0], qn[1], qn[2], qn[3], x[4], x[5], x[6]])


def F_att(x: np.ndarray, gyro, dt: float) -> np.ndarray:
    """``∂f_att/∂x`` (7 × 7)."""
    return np.array(_transition(x, gyro, dt)[1]).reshape(7, 7)


def _transition(x, gyro, dt: float) -> tuple[tuple, list]:
    """``f_att`` (q' as 4 floats) and ``F_att`` (49 floats, row-major), plain floats."""
    qn, r, e = _rotation(x, gyro, dt)
    return qn, _jacobian(x, dt, r, e)


def _rotation(x, gyro, dt: float) -> tuple[tuple, tuple, tuple]:
    """``f_att``'s quaternion ``q' = q ⊗ e``, ``e = exp(r)``, ``r = (ω − b) dt``: (q', r, e).
    The prior needs only this before the setpoint; :func:`_jacobian` takes r and e on."""
    w, qx, qy, qz = float(x[0]), float(x[1]), float(x[2]), float(x[3])
    r0 = (gyro[0] - x[4]) * dt
    r1 = (gyro[1] - x[5]) * dt
    r2 = (gyro[2] - x[6]) * dt
    r0, r1, r2 = float(r0), float(r1), float(r2)
    ew, ex, ey, ez = quat_exp((r0, r1, r2))
    qn = (w * ew - qx * ex - qy * ey - qz * ez,
          w * ex + qx * ew + qy * ez - qz * ey,
          w * ey - qx * ez + qy * ew + qz * ex,
          w * ez + qx * ey - qy * ex + qz * ew)
    return qn, (r0, r1, r2), (ew, ex, ey, ez)


def _jacobian(x, dt: float, r: tuple, e: tuple) -> list:
    """``F_att`` (49 floats, row-major) at ``x`` for ``r`` and ``e = exp(r)`` (_rotation).

    ``∂q'/∂q = R(e)``; ``∂q'/∂b = G = −dt L(q) J_exp``
    with ``J_exp = [−½ s rᵀ; s I + d r rᵀ]`` (``_exp_jacobian_coeffs``), i.e. with ``L_v`` the
    last three columns of L(q): ``G = −dt (s L_v + (d L_v r − ½ s q) rᵀ)``."""
    w, qx, qy, qz = float(x[0]), float(x[1]), float(x[2]), float(x[3])
    r0, r1, r2 = r
    ew, ex, ey, ez = e
    s, d = _exp_jacobian_coeffs(math.sqrt(r0 * r0 + r1 * r1 + r2 * r2))
    # L_v rows: (−x, −y, −z), (w, −z, y), (z, w, −x), (−y, x, w)
    l0 = (-qx * r0 - qy * r1 - qz * r2) * d - 0.5 * s * w
    l1 = (w * r0 - qz * r1 + qy * r2) * d - 0.5 * s * qx
    l2 = (qz * r0 + w * r1 - qx * r2) * d - 0.5 * s * qy
    l3 = (-qy * r0 + qx * r1 + w * r2) * d - 0.5 * s * qz
    m = -dt
    ms = m * s
    F = [ew, -ex, -ey, -ez, -ms * qx + m * l0 * r0, -ms * qy + m * l0 * r1, -ms * qz + m * l0 * r2,
         ex, ew, ez, -ey, ms * w + m * l1 * r0, -ms * qz + m * l1 * r1, ms * qy + m * l1 * r2,
         ey, -ez, ew, ex, ms * qz + m * l2 * r0, ms * w + m * l2 * r1, -ms * qx + m * l2 * r2,
         ez, ey, -ex, ew, -ms * qy + m * l3 * r0, ms * qx + m * l3 * r1, ms * w + m * l3 * r2,
         0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0,
         0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0,
         0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    return F


def h_dir(x: np.ndarray, u) -> np.ndarray:
    """``R(q)ᵀ u``: a world unit vector u seen in body axes (quat_to_matrix's form of R)."""
    w, qx, qy, qz = x[0], x[1], x[2], x[3]
    r0, r1, r2 = u
    return np.array([
        (1 - 2 * (qy * qy + qz * qz)) * r0 + 2 * (qx * qy + w * qz) * r1 + 2 * (qx * qz - w * qy) * r2,
        2 * (qx * qy - w * qz) * r0 + (1 - 2 * (qx * qx + qz * qz)) * r1 + 2 * (qy * qz + w * qx) * r2,
        2 * (qx * qz + w * qy) * r0 + 2 * (qy * qz - w * qx) * r1 + (1 - 2 * (qx * qx + qy * qy)) * r2,
    ])


def H_dir(x: np.ndarray, u) -> np.ndarray:
    """``∂h_dir/∂x`` (3 × 7)."""
    w, qx, qy, qz = x[0], x[1], x[2], x[3]
    r0, r1, r2 = u
    return np.array([
        [2 * qz * r1 - 2 * qy * r2, 2 * qy * r1 + 2 * qz * r2,
         -4 * qy * r0 + 2 * qx * r1 - 2 * w * r2, -4 * qz * r0 + 2 * w * r1 + 2 * qx * r2,
         0.0, 0.0, 0.0],
        [-2 * qz * r0 + 2 * qx * r2, 2 * qy * r0 - 4 * qx * r1 + 2 * w * r2,
         2 * qx * r0 + 2 * qz * r2, -2 * w * r0 - 4 * qz * r1 + 2 * qy * r2, 0.0, 0.0, 0.0],
        [2 * qy * r0 - 2 * qx * r1, 2 * qz * r0 - 2 * w * r1 - 4 * qx * r2,
         2 * w * r0 + 2 * qz * r1 - 4 * qy * r2, 2 * qx * r0 + 2 * qy * r1, 0.0, 0.0, 0.0]])


def h_yaw(x: np.ndarray) -> np.ndarray:
    """ZYX yaw of q, rad."""
    w, qx, qy, qz = x[0], x[1], x[2], x[3]
    return np.array([math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))])


def H_yaw(x: np.ndarray) -> np.ndarray:
    """``∂h_yaw/∂x`` (1 × 7)."""
    w, qx, qy, qz = x[0], x[1], x[2], x[3]
    a = 2 * (w * qz + qx * qy)
    c = 1 - 2 * (qy * qy + qz * qz)
    d = a * a + c * c
    # dψ = (c da − a dc) / (a² + c²)
    return np.array([[c * 2 * qz / d, c * 2 * qy / d, (c * 2 * qx + a * 4 * qy) / d,
                      (c * 2 * w + a * 4 * qz) / d, 0.0, 0.0, 0.0]])


def H_heading(x: np.ndarray) -> np.ndarray:
    """The heading row (1 × 7) that moves the heading only. A turn about world z moves q along
    ``d = ½ [0, e_z] ⊗ q = ½ (−q_z, −q_y, q_x, w)``, and the ZYX yaw one for one; ``4 dᵀ``
    (``dᵀ d = ¼``) is 1 on d and 0 on the tilt directions ``½ [0, e_x|e_y] ⊗ q``, orthogonal
    to it. At level it acts on every rotation as :func:`H_yaw` does."""
    w, qx, qy, qz = x[0], x[1], x[2], x[3]
    return np.array([[-2.0 * qz, -2.0 * qy, 2.0 * qx, 2.0 * w, 0.0, 0.0, 0.0]])


def mag_yaw(m_b, roll: float, pitch: float, mag_w) -> float:
    """The heading the magnetometer gives at this roll and pitch: the field levelled,
    ``m_h = Ry(pitch) Rx(roll) m_b``, then ``ψ = β_ref − β_h`` with β the horizontal bearings
    of the reference field ``mag_w`` (NED) and of ``m_h``; rad, wrapped to ±π."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    mx, my, mz = m_b
    y1 = cr * my - sr * mz
    z1 = sr * my + cr * mz
    x2 = cp * mx + sp * z1
    return wrap_pi(math.atan2(mag_w[1], mag_w[0]) - math.atan2(y1, x2))


def gated_fuse(ekf: ExtendedKalmanFilter, blocks, compiled: dict | None = None
               ) -> tuple[list[bool], float, int]:
    """One EKF update for several measurement blocks ``(z, H, h, R, gate, angle)``.

    ``H`` is the block's Jacobian rows, ``h`` its predicted measurement at the current state,
    ``gate`` the χ² threshold for its dimension, ``angle`` True when its residual is an angle
    (wrapped to ±π). Each block is gated on its own Mahalanobis distance ``yᵀ S⁻¹ y`` (S the
    block's part of the joint innovation covariance ``H P Hᵀ + R``, R block-diagonal, so
    ``S_b = H_b P H_bᵀ + R_b``: the diagonal blocks of the joint S, computed once); a rejected
    block never touches the state: the distances are computed from the prior, the failing
    blocks dropped (their rows and columns of S), and the rest fused in one update
    (:func:`_kalman_update`). Returns the accepted flags, the largest ``d²/gate`` seen, and
    how many blocks were rejected. With ``compiled`` (kalman_jit.kernels()) the arithmetic is
    the compiled ``fuse``'s: the same equations (:func:`_fuse_compiled`).
    """
    if compiled is not None:
        return _fuse_compiled(ekf, blocks, compiled["fuse"])
    H, R, y = _stacked(blocks)
    y = y.tolist()
    PHT = dot(ekf.P, H.T)
    S = dot(H, PHT) + R
    Sl = S.tolist()
    ok = []
    worst = 0.0
    rejected = 0
    i = 0
    for b in blocks:
        m = b[1].shape[0]
        if b[5]:  # an angle: its (first) residual wrapped
            y[i] = wrap_pi(y[i])
        d2 = _mahalanobis(y[i:i + m], [row[i:i + m] for row in Sl[i:i + m]])
        r = d2 / b[4]
        if r > worst:
            worst = r
        good = not r > 1.0
        if not good:
            rejected += 1
        ok.append(good)
        i += m
    if not rejected:
        _kalman_update(ekf, H, PHT, S, R, y)
    elif rejected < len(blocks):
        keep = []
        i = 0
        for b, good in zip(blocks, ok):
            m = b[1].shape[0]
            if good:
                keep += range(i, i + m)
            i += m
        _kalman_update(ekf, H[keep], PHT[:, keep], S[np.ix_(keep, keep)], R[np.ix_(keep, keep)],
                       [y[j] for j in keep])
    return ok, worst, rejected


def _stacked(blocks) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The blocks' rows H stacked, their noise R block-diagonal, their residuals ``z − h``."""
    if len(blocks) == 1:
        b = blocks[0]
        return b[1], b[3], b[0] - b[2]
    H = np.concatenate([b[1] for b in blocks])  # the blocks' rows (each 2-D)
    n = H.shape[0]
    R = np.zeros((n, n))
    i = 0
    for b in blocks:
        m = b[1].shape[0]
        R[i:i + m, i:i + m] = b[3]
        i += m
    return H, R, np.concatenate([b[0] - b[2] for b in blocks])


def _fuse_compiled(ekf: ExtendedKalmanFilter, blocks, fuse) -> tuple[list[bool], float, int]:
    """:func:`gated_fuse` by the compiled kernel (kalman_kernels.fuse): the blocks
    :func:`_stacked`, x and P updated unless every block was rejected."""
    H, R, y = _stacked(blocks)
    k = len(blocks)
    ok = np.zeros(k, dtype=np.bool_)
    x, P = ekf.x[:, 0].copy(), ekf.P.copy()
    worst, rejected = fuse(x, P, np.ascontiguousarray(H, dtype=float),
                           np.ascontiguousarray(R, dtype=float), np.array(y, dtype=float),
                           np.array([b[1].shape[0] for b in blocks], dtype=np.int64),
                           np.array([b[4] for b in blocks], dtype=float),
                           np.array([b[5] for b in blocks], dtype=np.bool_), ok)
    if rejected < k:
        ekf.x, ekf.P = x.reshape(-1, 1), P
    return ok.tolist(), worst, rejected


def _kalman_update(ekf: ExtendedKalmanFilter, H, PHT, S, R, y: list) -> None:
    """filterpy's ``ExtendedKalmanFilter.update`` equations on the filter's x and P, with
    ``PHT = P Hᵀ`` and ``S = H P Hᵀ + R`` already formed (the gate needed them) and the
    residual ``y = z − h(x)`` (angles wrapped) given:

        K = P Hᵀ S⁻¹,   x ← x + K y,   P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ   (Joseph form)

    Done here rather than by ``ekf.update`` because that call, on these 7-state filters, costs
    more than all of this: it recomputes P Hᵀ and S, inverts S through scipy.linalg.inv's
    argument checks, and deep-copies z and copies x and P into x_post/P_post, none of which
    anything reads. The filter keeps the same attributes (``x``, ``P``, ``S``, ``SI``, ``K``,
    ``y``) as after ``ekf.update``."""
    SI = inv(S)
    K = dot(PHT, SI)
    yc = np.array(y).reshape(-1, 1)
    ekf.x = ekf.x + dot(K, yc)
    I_KH = ekf._I - dot(K, H)
    ekf.P = dot(dot(I_KH, ekf.P), I_KH.T) + dot(dot(K, R), K.T)
    ekf.S, ekf.SI, ekf.K, ekf.y = S, SI, K, yc


def _mahalanobis(y: list, S: list) -> float:
    """``yᵀ S⁻¹ y`` for a residual y and its covariance S (nested lists of floats, symmetric
    positive definite): 1 to 3 elements by the adjugate, larger blocks through numpy."""
    m = len(y)
    if m == 1:
        return y[0] * y[0] / S[0][0]
    if m == 2:
        (a, b), (_, d) = S
        y0, y1 = y
        return (d * y0 * y0 - 2.0 * b * y0 * y1 + a * y1 * y1) / (a * d - b * b)
    if m == 3:
        (a, b, c), (_, d, e), (_, _, f) = S
        # adjugate of [[a, b, c], [b, d, e], [c, e, f]]
        A, B, C = d * f - e * e, c * e - b * f, b * e - c * d
        D, E, F = a * f - c * c, b * c - a * e, a * d - b * b
        det = a * A + b * B + c * C
        y0, y1, y2 = y
        return (A * y0 * y0 + D * y1 * y1 + F * y2 * y2
                + 2.0 * (B * y0 * y1 + C * y0 * y2 + E * y1 * y2)) / det
    ya = np.array(y)
    return float(ya @ np.linalg.solve(np.array(S), ya))


# ------------------------------------------------------------------ the filter
#: 1σ of each quaternion component after a re-alignment on a velocity match (≈ 2.3°: one
#: match's error in a hard manoeuvre, GPS 0.05 m/s, 5 Hz)
_REALIGNED_ATT = 0.02
GPS_ACCEL_HOLD_S = 1.0  # s: how long a GPS acceleration counts after its fix


@dataclass(frozen=True)
class AttitudeEkfConfig:
    gyro_noise: float = 0.005  # rad/s, 1σ per sample
    bias_walk: float = 2e-4  # rad/s/√s, gyro bias random walk
    accel_noise: float = 0.15  # m/s², 1σ
    accel_norm_inflation: float = 3.0  # σ_dir += this · |‖f‖ − g| / g
    mag_heading_noise: float = 0.03  # rad, 1σ
    gps_vel_noise: float = 0.05  # m/s, 1σ, for velocity matching
    gps_baseline: float = 1.0  # s
    match_overlap: float = 5.0  # velocity matches a GPS sample is in (5 Hz × the baseline)
    accel_gps_inflation: float = 3.0  # accel σ factor while GPS velocity matching aids
    gate_p: float = 0.9999  # χ² gate probability
    reopen_s: float = 1.0  # s
    realign_deg: float = 10.0  # deg; a velocity match this far off re-aligns the attitude
    confirm_deg: float = 5.0  # deg; the match after a re-alignment re-aligns again past this
    p0_att: float = 0.05  # initial 1σ of each quaternion component
    # rad/s: a calibrated MEMS gyro's turn-on bias is ≈ 0.1°/s (sitl GyroConfig); at 0.05 an
    # in-flight start learned degrees per second from an accelerometer that reads thrust
    p0_bias: float = 0.005
    mag_w: tuple[float, float, float] = DEFAULT_MAG_NED  # tesla, NED
    accel_model: str = "multirotor"  # "multirotor" | "naive"
    q0: tuple[float, float, float, float] = IDENTITY
    gravity: float = GRAVITY
    gyro_max: float = 35.0
    accel_max: float = 160.0
    mag_min: float = 5e-6
    mag_max: float = 2e-4


class AttitudeEkf:
    """Build whole in ``__init__``; ``predict(gyro, dt)``, ``update_accel(f_b)``,
    ``update_tilt(dtheta_w, sigma)``, or all at once ``update(frame, dt)``."""

    def __init__(self, config: AttitudeEkfConfig = AttitudeEkfConfig()):
        self.config = config
        self._gate3 = float(chi2.ppf(config.gate_p, 3))
        self._gate1 = float(chi2.ppf(config.gate_p, 1))
        self._kernels = kernels()  # compiled covariance arithmetic, or None: numpy's
        self.reset()

    def reset(self, q0=None) -> None:
        c = self.config
        ekf = ExtendedKalmanFilter(dim_x=7, dim_z=3)
        q = c.q0 if q0 is None else q0
        ekf.x = np.array([[q[0]], [q[1]], [q[2]], [q[3]], [0.0], [0.0], [0.0]])
        ekf.P = np.diag([c.p0_att ** 2] * 4 + [c.p0_bias ** 2] * 3)
        self._ekf = ekf
        self._xl = [float(v) for v in ekf.x[:, 0]]  # the state as plain floats (hot path)
        self._rotation_key = None  # (x, gyro, dt) of the newest _rotation, and its result
        self._rotation_out = None
        self._p_projected = False  # P has no variance along q (see predict)
        self._var_mag = c.mag_heading_noise ** 2
        self._omega = (0.0, 0.0, 0.0)
        self._t = 0.0
        self._rejected = 0
        self._ratio = 0.0
        self._acc_bad_s = 0.0
        self._mag_bad_s = 0.0
        self._gps_until = -1.0
        self._confirming = False  # the next velocity match checks a re-alignment
        self._realigned = 0
        self._good_s = 0.0
        self._last_mag = None
        self._f_lp = None
        self._vm = VelocityMatcher(c.gps_baseline, c.gravity)
        # the gyro bias a reset starts from, and its 1σ: zero, or what was measured at rest
        self._bias0 = ((0.0, 0.0, 0.0), c.p0_bias)
        self._gps_prev = None  # (t, v_n, v_e) of the last GPS velocity
        self._a_gps = 0.0  # m/s², the horizontal acceleration between the last two

    # ---- pieces
    def predict(self, gyro, dt: float) -> bool:
        c = self.config
        if not (finite(gyro) and math.isfinite(dt) and dt > 0.0) or \
                max(abs(gyro[0]), abs(gyro[1]), abs(gyro[2])) > c.gyro_max:
            self._rejected += 1
            return False
        ekf = self._ekf
        x = self._xl
        qn, r, e = self._rotation_once(x, gyro, dt)
        F = np.array(_jacobian(x, dt, r, e)).reshape(7, 7)
        # process noise: gyro white noise through ∂q'/∂b (same map as −ω), bias random walk:
        # Q = [σ_g² G Gᵀ, 0; 0, σ_b² dt I]
        qb = c.bias_walk ** 2 * dt
        if self._kernels is not None:
            ekf.P = self._kernels["propagate_attitude"](ekf.P, F, c.gyro_noise ** 2, qb)
        else:
            P = dot(dot(F, ekf.P), F.T)
            G = F[:4, 4:]
            P[:4, :4] += (c.gyro_noise ** 2) * dot(G, G.T)
            P[4, 4] += qb
            P[5, 5] += qb
            P[6, 6] += qb
            ekf.P = P
        b0, b1, b2 = x[4], x[5], x[6]
        # q' is normalised, but P needs no projection once it has been projected: with no
        # variance along q before, F P Fᵀ + Q has none along q' either (Fᵀ q' = [q; 0], as
        # R(e)ᵀ q' = q and Gᵀ q' = −dt J_expᵀ e = 0 for unit e; Q's columns are G's), so
        # J P Jᵀ would only move P by rounding (and cost a third of this call); every other
        # change of P (updates, resets) is followed by a projection. Only the initial P
        # (σ² I on q) still has variance along q: the first predict projects it.
        self._store(qn, b0, b1, b2, project=not self._p_projected)
        self._omega = (gyro[0] - b0, gyro[1] - b1, gyro[2] - b2)
        return True

    def _set_x(self, x: np.ndarray) -> None:
        """Store x with q normalised (w ≥ 0: flipping q's sign flips its covariance with the
        bias too), and P projected through the normalisation, ``J = (I − q qᵀ) / |q|``, so no
        variance is left along the unit-norm direction."""
        x = x.tolist()
        self._store(x[:4], x[4], x[5], x[6])

    def _store(self, q, b0: float, b1: float, b2: float, project: bool = True) -> None:
        """:meth:`_set_x` on plain floats: q (4, not yet normalised) and the bias; P is left
        as it is when not ``project``."""
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        w, qx, qy, qz = q[0] / n, q[1] / n, q[2] / n, q[3] / n
        ekf = self._ekf
        if w < 0.0:  # the same attitude as −q: x ← S x, P ← S P S with S = diag(−I₄, I₃)
            w, qx, qy, qz = -w, -qx, -qy, -qz
            P = ekf.P.copy()
            P[:4, 4:] *= -1.0
            P[4:, :4] *= -1.0
            ekf.P = P
        xl = [w, qx, qy, qz, b0, b1, b2]
        self._xl = xl
        ekf.x = np.array(xl).reshape(7, 1)
        if not project:
            return
        self._p_projected = True
        if self._kernels is not None:
            ekf.P = self._kernels["project_unit"](ekf.P, w, qx, qy, qz, n)
            return
        # J = blockdiag((I − q qᵀ) / n, I)
        ww, wx, wy, wz = w * w, w * qx, w * qy, w * qz
        xx, xy, xz, yy, yz, zz = qx * qx, qx * qy, qx * qz, qy * qy, qy * qz, qz * qz
        J = np.array([
            (1.0 - ww) / n, -wx / n, -wy / n, -wz / n, 0.0, 0.0, 0.0,
            -wx / n, (1.0 - xx) / n, -xy / n, -xz / n, 0.0, 0.0, 0.0,
            -wy / n, -xy / n, (1.0 - yy) / n, -yz / n, 0.0, 0.0, 0.0,
            -wz / n, -xz / n, -yz / n, (1.0 - zz) / n, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).reshape(7, 7)
        P = dot(dot(J, ekf.P), J.T)
        ekf.P = 0.5 * (P + P.T)

    def _fuse(self, blocks) -> list[bool]:
        """Fuse this filter's blocks: ``("dir", z, u, σ², gate)`` (a unit vector z measured
        along world direction u) and ``("yaw", ψ, σ², gate)``, in one compiled call when the
        kernels are there (kalman_kernels.attitude_fuse), else as numpy blocks through
        :func:`gated_fuse`."""
        k = self._kernels
        if k is not None and [b[0] for b in blocks] in (["dir"], ["yaw"], ["dir", "yaw"]):
            ok, worst, rejected = self._fuse_kernel(blocks, k["attitude_fuse"])
        else:
            ok, worst, rejected = gated_fuse(self._ekf, [self._block(b) for b in blocks], k)
        self._ratio = worst
        self._rejected += rejected
        if any(ok):
            self._set_x(self._ekf.x[:, 0])
        return ok

    def _fuse_kernel(self, blocks, attitude_fuse) -> tuple[list[bool], float, int]:
        """:func:`gated_fuse` of a direction block, a heading block, or the two in that order,
        built and fused by one compiled call; x and P updated unless every block was
        rejected."""
        d = blocks[0] if blocks[0][0] == "dir" else None
        y = blocks[-1] if blocks[-1][0] == "yaw" else None
        (z0, z1, z2), (u0, u1, u2), var_d, gate_d = d[1:] if d else ((0.0,) * 3, (0.0,) * 3,
                                                                      0.0, 0.0)
        psi, var_y, gate_y = y[1:] if y else (0.0, 0.0, 0.0)
        ekf = self._ekf
        ok = np.zeros(len(blocks), dtype=np.bool_)
        worst, rejected, x, P = attitude_fuse(
            ekf.x[:, 0], ekf.P, d is not None, z0, z1, z2, u0, u1, u2, var_d, gate_d,
            y is not None, psi, var_y, gate_y, ok)
        if rejected < len(blocks):
            ekf.x, ekf.P = x.reshape(-1, 1), P
        return ok.tolist(), worst, rejected

    def _block(self, b) -> tuple:
        """A block of :meth:`_fuse` as :func:`gated_fuse` takes it, at the current state:
        ``(z, H, h, R, gate, angle)``."""
        x = self._xl
        if b[0] == "dir":
            _, z, u, var, gate = b
            return (np.array(z), H_dir(x, u), h_dir(x, u), _I3 * var, gate, False)
        _, psi, var, gate = b
        return (np.array([psi]), H_heading(x), h_yaw(x), np.array([[var]]), gate, True)

    def _accel_block(self, f_b, a_w=(0.0, 0.0, 0.0)):
        c = self.config
        if not finite(f_b):
            self._rejected += 1
            return None, 0.0
        fn = math.sqrt(f_b[0] ** 2 + f_b[1] ** 2 + f_b[2] ** 2)
        if not 0.2 * c.gravity < fn < c.accel_max:
            self._rejected += 1
            return None, 0.0
        g = c.gravity
        u = (a_w[0], a_w[1], a_w[2] - g)
        un = math.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
        u = (u[0] / un, u[1] / un, u[2] / un)
        z = (f_b[0] / fn, f_b[1] / fn, f_b[2] / fn)
        sigma = c.accel_noise / g
        if c.accel_model == "multirotor":
            sigma += c.accel_norm_inflation * (abs(fn - g) + self._gps_accel()) / g
            if self._t <= self._gps_until:
                # a multirotor's accelerometer reads "level" whenever it accelerates: with GPS
                # velocity matching available it only steadies the tilt
                sigma *= c.accel_gps_inflation
        return ("dir", z, u, sigma * sigma, self._gate3), fn

    def _accel_result(self, ok: bool, f_b, fn: float, dt: float) -> None:
        c = self.config
        g = c.gravity
        if ok:
            self._acc_bad_s = 0.0
            self._good_s += dt
        else:
            self._good_s = 0.0
            self._acc_bad_s += dt
            if self._acc_bad_s > c.reopen_s and abs(fn - g) < 0.05 * g and \
                    self._t > self._gps_until:
                self._reinit(self._f_lp or f_b, self._last_mag)
                self._acc_bad_s = 0.0

    def _mag_block(self, m_b):
        c = self.config
        if not finite(m_b):
            self._rejected += 1
            return None
        mn = math.sqrt(m_b[0] ** 2 + m_b[1] ** 2 + m_b[2] ** 2)
        if not c.mag_min < mn < c.mag_max:
            self._rejected += 1
            return None
        roll, pitch, yaw = quat_to_euler(self.q_wb)
        psi = mag_yaw(m_b, roll, pitch, self.config.mag_w)
        self._mag_psi = (roll, pitch, psi)
        return ("yaw", psi, self._var_mag, self._gate1)

    def _mag_result(self, ok: bool, dt: float) -> None:
        if ok:
            self._mag_bad_s = 0.0
            return
        self._mag_bad_s += dt
        if self._mag_bad_s > 2.0 * self.config.reopen_s:
            self._reset_heading(self._mag_psi[2], 0.05)
            self._mag_bad_s = 0.0

    def _reset_heading(self, psi: float, sigma: float) -> None:
        """Turn the estimate about world z to heading psi, tilt untouched: ``q' = q_z(Δψ) ⊗ q``,
        ``P' = L P Lᵀ`` plus σ² along the world-z rotation direction ``½ [0, e_z] ⊗ q'``."""
        x = self._ekf.x[:, 0].copy()
        dpsi = wrap_pi(psi - float(h_yaw(x)[0]))
        qz = (math.cos(0.5 * dpsi), 0.0, 0.0, math.sin(0.5 * dpsi))
        L = _I7.copy()
        L[:4, :4] = _lmat(qz)
        x = L @ x
        d = np.zeros(7)
        d[:4] = 0.5 * _lmat((0.0, 0.0, 0.0, 1.0)) @ x[:4]
        self._ekf.P = L @ self._ekf.P @ L.T + sigma * sigma * np.outer(d, d)
        self._set_x(x)

    def update_accel(self, f_b, a_w=(0.0, 0.0, 0.0), dt: float = 0.02) -> bool:
        """Gravity direction from specific force f_b (m/s², body), world accel a_w if known."""
        block, fn = self._accel_block(f_b, a_w)
        if block is None:
            return False
        ok = self._fuse([block])[0]
        self._accel_result(ok, f_b, fn, dt)
        return ok

    def update_tilt(self, dtheta_w, sigma: float) -> bool:
        """World tilt error δθ (rad) from velocity matching, as a direction measurement."""
        q = self.q_wb
        qc = quat_mul(quat_exp(dtheta_w), q)
        u = (0.0, 0.0, -1.0)
        return self._fuse([("dir", quat_rotate_inv(qc, u), u, sigma * sigma, self._gate3)])[0]

    def _reinit(self, f_b, m_b, keep_bias: bool = False) -> None:
        """Attitude from TRIAD on the low-passed accelerometer and the magnetometer."""
        c = self.config
        m = m_b if m_b is not None and finite(m_b) and any(m_b) else \
            quat_rotate_inv(self.q_wb, c.mag_w)
        q = accel_mag_quat(f_b, m, c.mag_w, method="triad", gravity=c.gravity)
        x = self._ekf.x[:, 0].copy()
        x[:4] = q
        self._reset_att_cov(0.01)
        if not keep_bias:  # a bias learned while the attitude was this far off is meaningless
            self._start_bias(x)
        self._set_x(x)
        # the velocity-matching window integrated the old, wrong attitude
        self._vm = VelocityMatcher(c.gps_baseline, c.gravity)
        self._gps_until = -1.0

    def _realign(self, q) -> None:
        """Take the attitude ``q`` a velocity match gives; GPS stays the tilt's reference
        through the fresh window."""
        c = self.config
        x = self._ekf.x[:, 0].copy()
        x[:4] = q
        self._reset_att_cov(_REALIGNED_ATT)
        self._start_bias(x)  # a bias learned while the attitude was this far off is meaningless
        self._set_x(x)
        self._vm = VelocityMatcher(c.gps_baseline, c.gravity)
        self._gps_until = self._t + 1.5 * c.gps_baseline
        self._acc_bad_s = self._mag_bad_s = 0.0
        self._realigned += 1

    @property
    def realignments(self) -> int:
        return self._realigned

    def calibrate_gyro(self, bias, sigma: float) -> None:
        """The gyro bias (rad/s, body) measured at rest (gyro_rest.py), 1σ ``sigma``: the
        bias state takes it, uncorrelated with the attitude, and so does every later reset."""
        self._bias0 = (tuple(float(b) for b in bias), float(sigma))
        x = self._ekf.x[:, 0].copy()
        self._start_bias(x)
        self._set_x(x)

    def _start_bias(self, x: np.ndarray) -> None:
        """x's bias and its covariance start from ``_bias0``."""
        bias, sigma = self._bias0
        x[4:] = bias
        self._restart_cov(slice(4, 7), sigma)

    def _reset_att_cov(self, sigma: float) -> None:
        self._restart_cov(slice(0, 4), sigma)

    def _restart_cov(self, states: slice, sigma: float) -> None:
        """The covariance of ``states`` starts afresh: σ² each, uncorrelated with the rest."""
        P = self._ekf.P.copy()
        P[states, :] = 0.0
        P[:, states] = 0.0
        n = states.stop - states.start
        P[states, states] = np.eye(n) * sigma ** 2
        self._ekf.P = P

    # ---- the Estimator interface
    def prior(self, frame: SensorFrame, dt: float) -> Estimate:
        """The estimate before this frame's corrections: the state propagated through the
        frame's gyro, ``f_att`` (what :meth:`update` predicts first), nothing changed. A
        frame :meth:`update` would refuse (older, or a gyro it rejects) gives the estimate
        as it stands."""
        gyro = frame.imu.gyro_b
        if frame.t < self._t or not (finite(gyro) and math.isfinite(dt) and dt > 0.0) or \
                max(abs(gyro[0]), abs(gyro[1]), abs(gyro[2])) > self.config.gyro_max:
            return self.estimate()
        x = self._xl
        qn = self._rotation_once(x, gyro, dt)[0]
        n = math.sqrt(qn[0] * qn[0] + qn[1] * qn[1] + qn[2] * qn[2] + qn[3] * qn[3])
        q = (qn[0] / n, qn[1] / n, qn[2] / n, qn[3] / n)  # normalised as predict stores it
        if q[0] < 0.0:
            q = (-q[0], -q[1], -q[2], -q[3])
        # positional, as Estimate's fields: before the setpoint, every frame
        return Estimate(frame.t, q, (gyro[0] - x[4], gyro[1] - x[5], gyro[2] - x[6]),
                        (x[4], x[5], x[6]), None, None, None, None, self._health())

    def _rotation_once(self, x: list, gyro, dt: float) -> tuple[tuple, tuple, tuple]:
        """``_rotation(x, gyro, dt)``, once per frame: the prior and the update's predict of
        the same state (the same list: every change of the state stores a new one), gyro and dt
        share it; the predict alone takes the Jacobian on from it, after the setpoint."""
        key = self._rotation_key
        if key is not None and key[0] is x and key[1] == gyro and key[2] == dt:
            return self._rotation_out
        out = _rotation(x, gyro, dt)
        self._rotation_key, self._rotation_out = (x, gyro, dt), out
        return out

    def update(self, frame: SensorFrame, dt: float) -> Estimate:
        imu = frame.imu
        if frame.t < self._t:
            self._rejected += 1
            return self.estimate()
        self._last_mag = imu.mag_b
        f = imu.accel_b
        if finite(f) and max(abs(f[0]), abs(f[1]), abs(f[2])) < self.config.accel_max:
            # low-passed (τ ≈ 0.5 s) specific force: what a re-initialisation levels on
            lp = self._f_lp
            a = min(1.0, dt / 0.5) if lp is not None else 1.0
            lp = lp or f
            self._f_lp = (lp[0] + a * (f[0] - lp[0]), lp[1] + a * (f[1] - lp[1]),
                          lp[2] + a * (f[2] - lp[2]))
        if self.predict(imu.gyro_b, dt):
            self._t = frame.t
            # until a match confirms a re-alignment, the accelerometer (reading thrust, it
            # agrees with the attitude that was lost) stays out
            ab, fn = (None, 0.0) if self._confirming else self._accel_block(imu.accel_b)
            # the heading needs the tilt: no magnetometer while the accelerometer disagrees
            mb = self._mag_block(imu.mag_b) if imu.mag_b is not None and \
                self._acc_bad_s < 0.2 else None
            blocks = [b for b in (ab, mb) if b is not None]
            if blocks:
                res = iter(self._fuse(blocks))
                if ab is not None:
                    self._accel_result(next(res), imu.accel_b, fn, dt)
                if mb is not None:
                    self._mag_result(next(res), dt)
            if finite(imu.accel_b):
                self._vm.record(imu.t, self.q_wb, imu.accel_b, dt)
            if frame.gps is not None and self.config.accel_model == "multirotor":
                self._gps_acceleration(frame.gps)
                self._velocity_match(frame.gps, imu.mag_b)
        return self.estimate()

    def _gps_accel(self) -> float:
        """``_a_gps`` while the fix it came from is at most ``GPS_ACCEL_HOLD_S`` old: after a
        GPS loss the last value says nothing of the acceleration now."""
        prev = self._gps_prev
        return self._a_gps if prev is not None and self._t - prev[0] <= GPS_ACCEL_HOLD_S \
            else 0.0

    def _gps_acceleration(self, gps) -> None:
        """``_a_gps``: |Δv_h| / Δt between this GPS velocity and the last (0 without a fix,
        or when they are more than a second apart)."""
        v = gps.v_w
        if not (gps.fix and math.isfinite(gps.t) and finite(v[:2])):
            self._gps_prev, self._a_gps = None, 0.0
            return
        prev = self._gps_prev
        if prev is not None and prev[0] < gps.t <= prev[0] + 1.0:
            dt = gps.t - prev[0]
            self._a_gps = math.hypot(v[0] - prev[1], v[1] - prev[2]) / dt
        elif prev is None or gps.t > prev[0] + 1.0:
            self._a_gps = 0.0
        if prev is None or gps.t > prev[0]:
            self._gps_prev = (gps.t, v[0], v[1])

    def _velocity_match(self, gps, m_b) -> None:
        c = self.config
        d = self._vm.gps(gps)
        if d is None:
            return
        limit = c.confirm_deg if self._confirming else c.realign_deg
        self._confirming = self._vm.mismatch_deg() > limit
        if self._confirming:
            self._realign(self._vm.realigned(self.q_wb, m_b, c.mag_w))
            return
        # velocity matching only aids a filter whose magnetometer agrees with it, and whose
        # accelerometer does unless GPS already aids: its window integrates the attitude
        if (self._acc_bad_s == 0.0 or self._t <= self._gps_until) and self._mag_bad_s == 0.0:
            self._gps_until = self._t + 0.5
            # successive matches share most of their window (a baseline holds
            # match_overlap GPS samples), so their errors are correlated: each is fused with
            # √overlap its own σ, not as an independent measurement (at 2σ the matches after
            # an in-flight re-alignment steered the tilt 3° off on the IMU's vibration and
            # the GPS noise they had in common)
            self.update_tilt(d, self._vm.noise(c.gps_vel_noise) * 2.0
                             * math.sqrt(c.match_overlap))

    @property
    def q_wb(self):
        x = self._xl
        return (x[0], x[1], x[2], x[3])

    def estimate(self) -> Estimate:
        x = self._xl
        return Estimate(
            t=self._t, q_wb=(x[0], x[1], x[2], x[3]), omega_b=self._omega,
            gyro_bias_b=(x[4], x[5], x[6]), health=self._health())

    def _health(self) -> EstimatorHealth:
        return EstimatorHealth(self._good_s > 1.0, self._rejected, self._ratio)


def for_airframe(airframe, mag_w=None) -> AttitudeEkf:
    """The bundled ``ekf`` estimator, with the Earth field ``mag_w`` (T, NED)."""
    return AttitudeEkf(AttitudeEkfConfig() if mag_w is None
                       else AttitudeEkfConfig(mag_w=tuple(mag_w)))
