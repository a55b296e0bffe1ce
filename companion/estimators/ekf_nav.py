"""Navigation EKF: position, velocity, attitude, gyro and accelerometer bias, barometer offset,
GPS height error, wind.

State (20): ``x = [p_w (3, m NED), v_w (3, m/s NED), q_wb (4), b_g (3, rad/s body),
b_a (3, m/s² body), b_baro (1, m), b_gz (1, m NED down), w (2, m/s, wind north and east)]``.
filterpy's ExtendedKalmanFilter holds x and P; the model (the disturbance study's EKF,
pid-ekf-disturbance-noise.txt eqs. 11–19, on a strapdown model):

- predict with the IMU as input, ``u = f_b − b_a``, ``a_w = R(q) u + g``:
  ``p' = p + v dt + ½ a_w dt²``, ``v' = v + a_w dt``, ``q' = q ⊗ exp((ω − b_g) dt)``.
  ``∂(R(q)u)/∂q = H_dir(q*, u) · diag(1, −1, −1, −1)`` since ``R(q) = R(q*)ᵀ``.
- GPS position and velocity at their measurement time ``GpsSample.t`` (they arrive one GPS
  delay later): the innovation is taken against the state buffered at that time,
  ``y = z − [p, v](t_meas)``, and applied to the current state (the usual delayed-fusion
  approximation: P and H of now).
- height is led by the barometer, as PX4's EKF2 does by default (``EKF2_HGT_REF`` baro, the
  other height sources each converging to it through a bias estimate of their own,
  ``EKF2_HGT_BIAS_NSD``). The barometer ``h_b = −p_z + b_baro``: its reference is the first
  pressure, taken to be at the initial altitude ``−p0_z``; its offset ``b_baro`` (that first
  sample's noise, then a slow drift ``baro_walk``) is observed by the range finder alone, which
  over flat ground measures the height itself, ``d R₂₂ = −p_z``, inside its valid range. The
  GPS height error wanders (≈ 1 m over minutes): fused as white noise on p_z it took the height
  with it (ALT_HOLD settled 2.5 m off its target), so the GPS down position is
  ``p_z + b_gz + w``, ``w`` the receiver's white noise (``gps_hgt_noise``) and ``b_gz`` a random
  walk (``gps_hgt_walk``) that GPS minus barometer observes; the GPS down speed, white, is
  fused as it is.
- multirotor drag model on the accelerometer x/y: thrust is along body z, so
  ``f_xy = −(k_d/m) (R(q)ᵀ (v − w))_xy + b_a,xy``, the drag of the airspeed ``v − w`` (w the
  horizontal wind, a random walk ``wind_walk``, as PX4's EKF2 estimates it for its drag fusion);
  it makes velocity and tilt observable between GPS fixes (and through a GPS dropout) instead of
  assuming ``f ≈ −g``. Without the wind (the ground speed's drag) the model was off by
  ``k_d/m · |w|`` (0.75 m/s² in 3 m/s) and tilted the estimate 4° in the envelope's gusts.
- magnetometer, heading only (``h_yaw``), as in the attitude EKF.
Every block is χ²-gated (``gated_fuse``); rejected samples are counted. When the motion
measurements (drag, GPS) stay rejected, or the accelerometer points more than 20° from the
estimated "up" with ``‖f‖ ≈ g``, for ``realign_s``, the attitude is far off (e.g. 90°): it is
re-levelled from accelerometer + magnetometer (TRIAD) with velocity from GPS, as PX4's EKF2
resets on sustained innovation failures. That cannot find a tilt lost in flight: a multirotor's accelerometer reads thrust, along body z, so it agrees with
any attitude (released at π/4 the filter stayed 4.5° off). So, as the attitude EKF does
(ekf_attitude.py, velmatch.py), each GPS velocity is also matched against ``∫ R̂ f dt`` over a
1 s baseline: two matches in a row more than ``realign_deg`` off re-align the attitude on the
second and the field (``VelocityMatcher.realigned``, TRIAD), the velocity taken from GPS (a
single far match is the window of a filter still turning, e.g. after a re-levelling, and is not
trusted). A re-alignment made while the vehicle still swings back from the upset is itself a few
degrees off (12° released at π/4), and GPS fusion took 5 s to take that out, so each of the
next ``confirms`` matches re-aligns again while it is more than ``confirm_deg`` off, as the
complementary filter and the attitude EKF confirm theirs (envelope pi4-recovery on this
filter, 20 flights: 5 → 18 within 2° in 5 s).
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque
from dataclasses import dataclass, replace

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from scipy.stats import chi2

from companion.estimate import Estimate, EstimatorHealth
from companion.estimators.altitude import BaroAltitude
from companion.estimators.quest import accel_mag_quat
from companion.estimators.velmatch import VelocityMatcher
from companion.estimators.base import DEFAULT_MAG_NED, GRAVITY, finite
from companion.estimators.kalman_jit import kernels
from companion.estimators.ekf_attitude import H_dir, H_yaw, gated_fuse, h_dir, h_yaw, \
    mag_yaw, quat_exp_jacobian, _lmat, _rmat
from mavhil.geometry import (IDENTITY, quat_canonical, quat_exp, quat_mul, quat_normalize,
                             quat_to_euler)
from mavhil.measurements import SensorFrame

__all__ = ["NavEkfConfig", "NavEkf", "for_airframe", "f_nav", "F_nav", "h_drag", "H_drag"]

N = 20
P_, V_, Q_, BG, BA, BB, BGZ, W_ = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), \
    slice(13, 16), 16, 17, slice(18, 20)
_CONJ = np.diag([1.0, -1.0, -1.0, -1.0])


def f_nav(x: np.ndarray, gyro, accel, dt: float, g: float = GRAVITY) -> np.ndarray:
    """Strapdown transition (see module docstring)."""
    q = x[Q_]
    u = (accel[0] - x[13], accel[1] - x[14], accel[2] - x[15])
    aw = h_dir(_CONJ @ q, u)  # R(q) u
    aw[2] += g
    xn = x.copy()
    xn[P_] = x[P_] + x[V_] * dt + 0.5 * aw * dt * dt
    xn[V_] = x[V_] + aw * dt
    rv = ((gyro[0] - x[10]) * dt, (gyro[1] - x[11]) * dt, (gyro[2] - x[12]) * dt)
    xn[Q_] = quat_mul(q, quat_exp(rv))
    return xn


def F_nav(x: np.ndarray, gyro, accel, dt: float) -> np.ndarray:
    """``∂f_nav/∂x`` (N × N; the biases and the wind are constants of the transition)."""
    q = x[Q_]
    u = (accel[0] - x[13], accel[1] - x[14], accel[2] - x[15])
    qc = _CONJ @ q
    dA_dq = H_dir(np.r_[qc, 0, 0, 0], u)[:, :4] @ _CONJ  # ∂(R(q)u)/∂q, 3 × 4
    R = _rot(q)
    F = np.eye(N)
    F[P_, V_] = np.eye(3) * dt
    F[P_, Q_] = 0.5 * dt * dt * dA_dq
    F[P_, BA] = -0.5 * dt * dt * R
    F[V_, Q_] = dt * dA_dq
    F[V_, BA] = -dt * R
    rv = ((gyro[0] - x[10]) * dt, (gyro[1] - x[11]) * dt, (gyro[2] - x[12]) * dt)
    F[Q_, Q_] = _rmat(quat_exp(rv))
    F[Q_, BG] = -dt * _lmat(q) @ quat_exp_jacobian(rv)
    return F


def _rot(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _airspeed(x: np.ndarray) -> np.ndarray:
    """``v − w`` (m/s NED): the wind is horizontal."""
    return np.array([x[3] - x[18], x[4] - x[19], x[5]])


def h_drag(x: np.ndarray, c: float, c2: float = 0.0) -> np.ndarray:
    """Accelerometer x/y on a multirotor: ``−(c + c2 |u_k|) u_k + b_a,k`` for k = x, y with
    ``u = R(q)ᵀ (v − w)`` the body airspeed; c (1/s) the linear and momentum drag over the
    mass, c2 (1/m) the body's quadratic drag ½ ρ C_d A / m (sitl/aero.py's model)."""
    vb = h_dir(x[Q_], _airspeed(x))
    return np.array([-(c + c2 * abs(vb[0])) * vb[0] + x[13],
                     -(c + c2 * abs(vb[1])) * vb[1] + x[14]])


def H_drag(x: np.ndarray, c: float, c2: float = 0.0) -> np.ndarray:
    """``∂h_drag/∂x`` (2 × N): ``∂h_k/∂u_k = −(c + 2 c2 |u_k|)``."""
    vb = h_dir(x[Q_], _airspeed(x))
    k = np.array([[c + 2.0 * c2 * abs(vb[0])], [c + 2.0 * c2 * abs(vb[1])]])
    H = np.zeros((2, N))
    H[:, Q_] = -k * H_dir(x[Q_], _airspeed(x))[:2, :4]
    rt = _rot(x[Q_]).T[:2]
    H[:, V_] = -k * rt
    H[:, W_] = k * rt[:, :2]
    H[0, 13] = 1.0
    H[1, 14] = 1.0
    return H


@dataclass(frozen=True)
class NavEkfConfig:
    gyro_noise: float = 0.005  # rad/s per sample
    accel_noise: float = 0.15  # m/s² per sample
    gyro_bias_walk: float = 2e-4  # rad/s/√s
    accel_bias_walk: float = 2e-3  # m/s²/√s
    baro_walk: float = 0.005  # m/√s, barometer offset drift (weather: ≈ 1 hPa an hour)
    gps_hgt_walk: float = 0.15  # m/√s, drive of the GPS height error's random walk
    wind_walk: float = 0.05  # m/s/√s, the horizontal wind's random walk (gusts)
    p0_wind: float = 3.0  # m/s, the wind's spread at the start
    drag_c: float = 0.25  # k_d / m, 1/s (0 disables the drag measurement)
    drag_c2: float = 0.0  # ½ ρ C_d A / m, 1/m: the body's quadratic drag
    drag_noise: float = 0.3  # m/s², model error of the drag measurement
    mag_heading_noise: float = 0.03  # rad
    baro_noise: float = 0.15  # m
    range_noise: float = 0.03  # m
    gps_pos_floor: float = 0.3  # m, lower bound on the GPS 1σ
    gps_hgt_noise: float = 0.5  # m, white part of the GPS height error (1σ)
    gps_vel_noise: float = 0.1  # m/s
    gate_p: float = 0.9999
    mag_w: tuple[float, float, float] = DEFAULT_MAG_NED
    q0: tuple[float, float, float, float] = IDENTITY
    p0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    p0_pos: float = 5.0  # m
    p0_vel: float = 1.0  # m/s
    p0_att: float = 0.02  # per quaternion component (≈ 2.3°): start from a levelled attitude
    p0_gyro_bias: float = 0.02
    p0_accel_bias: float = 0.1
    p0_baro: float = 0.15  # m, the barometer offset's spread at the start: one sample's noise
    p0_gps_hgt: float = 1.0  # m, the GPS height error's spread at the start
    realign_s: float = 1.0  # s of continuous rejection (unaccelerated) before re-levelling
    height_reset_s: float = 2.0  # s of the barometer rejected before the height is reset to it
    realign_deg: float = 10.0  # deg; two velocity matches this far off re-align the attitude
    confirm_deg: float = 2.0  # deg; a match after a re-alignment this far off re-aligns again
    confirms: int = 5  # re-alignments on confirming matches, at most, after the first
    gps_baseline: float = 1.0  # s, the velocity-matching window
    gravity: float = GRAVITY
    history_s: float = 1.0  # s of state history for delayed GPS


class NavEkf:
    """``update(frame, dt) -> Estimate`` with p_w, v_w, altitude and climb rate."""

    provides_position = True

    def __init__(self, config: NavEkfConfig = NavEkfConfig()):
        self.config = config
        self._gates = {k: float(chi2.ppf(config.gate_p, k)) for k in (1, 2, 3, 5, 6)}
        self._kernels = kernels()  # the compiled gated update, or None: numpy's
        self.reset()

    def reset(self) -> None:
        c = self.config
        ekf = ExtendedKalmanFilter(dim_x=N, dim_z=6)
        x = np.zeros(N)
        x[P_] = c.p0
        x[Q_] = c.q0
        ekf.x = x.reshape(N, 1)
        ekf.P = np.diag([c.p0_pos ** 2] * 3 + [c.p0_vel ** 2] * 3 + [c.p0_att ** 2] * 4
                        + [c.p0_gyro_bias ** 2] * 3 + [c.p0_accel_bias ** 2] * 3
                        + [c.p0_baro ** 2, c.p0_gps_hgt ** 2] + [c.p0_wind ** 2] * 2)
        self._ekf = ekf
        self._t = 0.0
        self._omega = (0.0, 0.0, 0.0)
        self._rejected = 0
        self._ratio = 0.0
        self._baro = BaroAltitude()
        self._hist: deque = deque(maxlen=max(8, int(c.history_s * 60)))  # (t, p, v)
        self._hist_t: deque = deque(maxlen=self._hist.maxlen)
        self._last_gps_t = -math.inf
        self._gps_ok_t = -math.inf
        self._good_s = 0.0
        self._bad_s = 0.0
        self._baro_bad_s = 0.0
        self._height_resets = 0
        self._realigned = 0
        self._vm = VelocityMatcher(c.gps_baseline, c.gravity)
        self._far_match = False  # the last velocity match was realign_deg off
        self._confirms_left = 0  # matches still to check a re-alignment against confirm_deg
        self._accel_off = False  # level flight, the accelerometer 20° off the estimated up
        # the gyro bias a reset starts from, and its 1σ: zero, or what was measured at rest
        self._bias0 = ((0.0, 0.0, 0.0), c.p0_gyro_bias)

    @property
    def x(self) -> np.ndarray:
        return self._ekf.x[:, 0]

    def _set_x(self, x: np.ndarray) -> None:
        q = x[Q_]
        n = math.sqrt(float(q @ q))
        x = x.copy()
        x[Q_] = q / n if q[0] >= 0.0 else -q / n
        self._ekf.x = x.reshape(N, 1)
        qn = x[Q_]
        J4 = (np.eye(4) - np.outer(qn, qn)) / n
        P = self._ekf.P
        if q[0] < 0.0:  # the same attitude as −q: its covariance with the rest flips with it
            P = P.copy()
            P[Q_, :] *= -1.0
            P[:, Q_] *= -1.0
        P[Q_, :] = J4 @ P[Q_, :]
        P[:, Q_] = P[:, Q_] @ J4.T
        self._ekf.P = 0.5 * (P + P.T)

    @staticmethod
    def _valid_imu(gyro, accel, dt: float) -> bool:
        return (finite(gyro) and finite(accel) and dt > 0.0 and math.isfinite(dt)
                and max(abs(v) for v in gyro) <= 35.0 and max(abs(v) for v in accel) <= 160.0)

    def predict(self, gyro, accel, dt: float) -> bool:
        c = self.config
        if not self._valid_imu(gyro, accel, dt):
            self._rejected += 1
            return False
        ekf = self._ekf
        x = self.x
        F = F_nav(x, gyro, accel, dt)
        xn = f_nav(x, gyro, accel, dt, c.gravity)
        Q = np.zeros((N, N))
        G = F[Q_, BG]
        Q[Q_, Q_] = c.gyro_noise ** 2 * (G @ G.T)
        Gv = F[V_, BA]
        Q[V_, V_] = c.accel_noise ** 2 * (Gv @ Gv.T)
        Q[BG, BG] = np.eye(3) * c.gyro_bias_walk ** 2 * dt
        Q[BA, BA] = np.eye(3) * c.accel_bias_walk ** 2 * dt
        Q[BB, BB] = c.baro_walk ** 2 * dt
        Q[BGZ, BGZ] = c.gps_hgt_walk ** 2 * dt
        Q[W_, W_] = np.eye(2) * c.wind_walk ** 2 * dt
        ekf.P = F @ ekf.P @ F.T + Q
        self._set_x(xn)
        self._omega = (gyro[0] - xn[10], gyro[1] - xn[11], gyro[2] - xn[12])
        return True

    def _fuse(self, blocks) -> list[bool]:
        if not blocks:
            return []
        ok, worst, rejected = gated_fuse(self._ekf, blocks, self._kernels)
        self._ratio = worst
        self._rejected += rejected
        if any(ok):
            self._set_x(self.x)
        return ok

    def _past(self, t: float):
        """Buffered (p, v) at time t, linearly interpolated, or None outside the buffer."""
        ts = self._hist_t
        if not ts or t < ts[0] - 1e-9 or t > ts[-1] + 0.05:
            return None
        i = bisect_left(ts, t)
        if i >= len(ts):
            return self._hist[-1][1:]
        if i == 0 or ts[i] == t:
            return self._hist[i][1:]
        t0, p0, v0 = self._hist[i - 1]
        t1, p1, v1 = self._hist[i]
        a = (t - t0) / (t1 - t0)
        return p0 + a * (p1 - p0), v0 + a * (v1 - v0)

    def prior(self, frame: SensorFrame, dt: float) -> Estimate:
        """The estimate before this frame's corrections: the state through the strapdown
        model, ``f_nav`` with the frame's IMU (what :meth:`update` predicts first), nothing
        changed; a frame :meth:`update` would refuse gives the estimate as it stands."""
        imu = frame.imu
        gyro, accel = imu.gyro_b, imu.accel_b
        if frame.t < self._t or not self._valid_imu(gyro, accel, dt):
            return self.estimate()
        x = f_nav(self.x, gyro, accel, dt, self.config.gravity)
        q = quat_canonical(quat_normalize(x[Q_]))
        p = (float(x[0]), float(x[1]), float(x[2]))
        v = (float(x[3]), float(x[4]), float(x[5]))
        omega = (gyro[0] - float(x[10]), gyro[1] - float(x[11]), gyro[2] - float(x[12]))
        return replace(self.estimate(), t=frame.t, q_wb=q, omega_b=omega, p_w=p, v_w=v,
                       altitude=-p[2], climb_rate=-v[2])

    def update(self, frame: SensorFrame, dt: float) -> Estimate:
        c = self.config
        imu = frame.imu
        if frame.t < self._t or not self.predict(imu.gyro_b, imu.accel_b, dt):
            if frame.t >= self._t:
                self._t = frame.t
            return self.estimate()
        self._t = frame.t
        x = self.x
        self._hist.append((frame.t, x[P_].copy(), x[V_].copy()))
        self._hist_t.append(frame.t)
        blocks = []
        # drag model on accel x/y
        if c.drag_c > 0.0:
            blocks.append((np.array(imu.accel_b[:2]), H_drag(x, c.drag_c, c.drag_c2),
                           h_drag(x, c.drag_c, c.drag_c2),
                           np.eye(2) * c.drag_noise ** 2, self._gates[2], False))
        # magnetometer heading
        m = imu.mag_b
        if m is not None:
            if finite(m) and 5e-6 < math.sqrt(sum(v * v for v in m)) < 2e-4:
                roll, pitch, _ = quat_to_euler(x[Q_])
                psi = mag_yaw(m, roll, pitch, c.mag_w)
                Hy = np.zeros((1, N))
                Hy[0, Q_] = H_yaw(x[Q_])[0, :4]
                blocks.append((np.array([psi]), Hy, h_yaw(x[Q_]),
                               np.array([[c.mag_heading_noise ** 2]]), self._gates[1], True))
            else:
                self._rejected += 1
        # barometer, the height reference
        b = frame.baro
        baro_block = None
        if b is not None:
            hb = self._baro.height(b.pressure)
            if hb is not None:
                H = np.zeros((1, N))
                H[0, 2] = -1.0
                H[0, BB] = 1.0
                hb -= c.p0[2]
                baro_block = len(blocks), hb
                blocks.append((np.array([hb]), H,
                               np.array([-x[2] + x[BB]]), np.array([[c.baro_noise ** 2]]),
                               self._gates[1], False))
            else:
                self._rejected += 1
        # range finder
        rs = frame.range
        if rs is not None and rs.valid:
            q = x[Q_]
            r22 = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])
            if math.isfinite(rs.distance) and rs.min_range <= rs.distance <= rs.max_range \
                    and r22 > 0.75:
                H = np.zeros((1, N))
                H[0, 2] = -1.0
                blocks.append((np.array([rs.distance * r22]), H, np.array([-x[2]]),
                               np.array([[c.range_noise ** 2]]), self._gates[1], False))
            else:
                self._rejected += 1
        # GPS, delayed
        gps = frame.gps
        gps_block = None
        if gps is not None:
            if gps.fix and finite(gps.p_w) and finite(gps.v_w[:2]) and math.isfinite(gps.t) and \
                    gps.t > self._last_gps_t:
                past = self._past(gps.t)
                if past is not None:
                    self._last_gps_t = gps.t
                    sp = max(c.gps_pos_floor, gps.h_acc)
                    sv = c.gps_hgt_noise  # its wander is the state b_gz
                    # a NaN down speed (GPS_RAW_INT carries none) leaves that row out
                    rows = 6 if math.isfinite(gps.v_w[2]) else 5
                    H = np.zeros((rows, N))
                    H[:, :rows] = np.eye(6)[:rows, :rows]
                    H[2, BGZ] = 1.0
                    z = np.array([*gps.p_w, *gps.v_w][:rows])
                    hx = np.concatenate(past)[:rows]
                    hx[2] += x[BGZ]
                    R = np.diag(([sp * sp, sp * sp, sv * sv] + [c.gps_vel_noise ** 2] * 3)[:rows])
                    gps_block = len(blocks)
                    blocks.append((z, H, hx, R, self._gates[rows], False))
            elif not gps.fix or not (finite(gps.p_w) and finite(gps.v_w[:2])):
                self._rejected += 1
        ok = self._fuse(blocks)
        if gps_block is not None and ok[gps_block]:
            self._gps_ok_t = frame.t
        if baro_block is not None:
            self._height_watch(ok[baro_block[0]], baro_block[1], dt)
        self._good_s = self._good_s + dt if all(ok) else 0.0
        # Sustained rejection of the motion measurements (drag, GPS), or an accelerometer that
        # points 20° away from the estimated "up" while ‖f‖ ≈ g (no multirotor manoeuvre can do
        # that for a second), means the attitude is far off: re-level from accel + magnetometer.
        motion_bad = any(not k for k, blk in zip(ok, blocks) if blk[0].shape[0] in (2, 5, 6))
        f = imu.accel_b
        fn = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
        level_flight = abs(fn - c.gravity) < 0.05 * c.gravity
        self._accel_off = False
        if level_flight:
            d = h_dir(self.x[Q_], (0.0, 0.0, 1.0))
            if -(d[0] * f[0] + d[1] * f[1] + d[2] * f[2]) / fn < math.cos(math.radians(20.0)):
                motion_bad = self._accel_off = True
        self._bad_s = self._bad_s + dt if motion_bad else 0.0
        if self._bad_s > c.realign_s and level_flight and m is not None and finite(m):
            self._realign(f, m, gps if gps is not None and gps.fix else None)
            self._bad_s = 0.0
        if finite(f):
            self._vm.record(imu.t, tuple(self.x[Q_]), f, dt)
        if gps is not None:
            self._velocity_match(gps, m)
        return self.estimate()

    def _height_watch(self, fused: bool, hb: float, dt: float) -> None:
        """The barometer rejected for ``height_reset_s`` on end: the height and the climb are
        off by more than the gate lets the barometer say (a crash's impact, between two IMU
        samples, left 3 m/s of climb in the state, and with P small every later reading was
        gated out while the height ran away at 3 m/s). Reset them to the barometer's height
        and no climb, with their spread, as PX4's EKF2 resets its height to the reference
        after a fusion timeout."""
        self._baro_bad_s = 0.0 if fused else self._baro_bad_s + dt
        if self._baro_bad_s < self.config.height_reset_s:
            return
        c = self.config
        x = self.x.copy()
        x[2] = x[BB] - hb
        x[5] = 0.0
        self._restart(x, ((2, c.baro_noise), (5, c.p0_vel)))
        self._baro_bad_s = 0.0
        self._height_resets += 1

    @property
    def height_resets(self) -> int:
        return self._height_resets

    def _velocity_match(self, gps, m_b) -> None:
        """Re-align on two GPS velocity matches in a row far off the estimate, and again on
        the matches after it while they are ``confirm_deg`` off (module docstring)."""
        c = self.config
        if self._vm.gps(gps) is None:
            return
        mismatch = self._vm.mismatch_deg()
        if self._confirms_left > 0:
            if mismatch > c.confirm_deg and not self._accel_off:
                self._match_realign(gps, m_b, confirms=self._confirms_left - 1)
            else:
                self._confirms_left = 0
            return
        # an accelerometer 20° off "up" in level flight: the re-levelling's case, not this
        far = mismatch > c.realign_deg and not self._accel_off
        if not (far and self._far_match):
            self._far_match = far
            return
        self._match_realign(gps, m_b, confirms=c.confirms)

    def _match_realign(self, gps, m_b, confirms: int) -> None:
        c = self.config
        q = self._vm.realigned(tuple(self.x[Q_]), m_b if m_b is not None and finite(m_b)
                               else None, c.mag_w)
        self._reset_attitude(np.asarray(q), gps if gps.fix else None, sigma=0.02)
        self._confirms_left = confirms

    def _realign(self, f_b, m_b, gps) -> None:
        c = self.config
        self._reset_attitude(accel_mag_quat(f_b, m_b, c.mag_w, method="triad",
                                            gravity=c.gravity), gps)

    def _restart(self, x, spreads) -> None:
        """Take the state ``x``; the states of ``spreads`` (pairs of an index or a slice and its
        1σ) start afresh: uncorrelated with any other, each with that spread."""
        P = self._ekf.P
        for which, _ in spreads:
            P[which, :] = 0.0
            P[:, which] = 0.0
        for which, sigma in spreads:
            for i in np.arange(N)[which].reshape(-1):
                P[i, i] = sigma ** 2
        self._ekf.P = P
        self._set_x(x)

    def _reset_attitude(self, q, gps, sigma: float = 0.03) -> None:
        """Take the attitude ``q``; velocity, both biases and the wind start afresh (the
        velocity from ``gps`` when it has one)."""
        c = self.config
        x = self.x.copy()
        x[Q_] = q
        # a bias learned while the attitude was this far off is meaningless: the gyro's starts
        # from what was measured at rest (or zero), the accelerometer's from zero
        x[BG], bg_sigma = self._bias0
        x[BA] = 0.0
        x[W_] = 0.0  # what the drag model explained with the wrong attitude
        if gps is not None and finite(gps.v_w[:2]):
            x[3], x[4] = gps.v_w[0], gps.v_w[1]
            if math.isfinite(gps.v_w[2]):
                x[5] = gps.v_w[2]
        self._restart(x, ((Q_, sigma), (V_, c.p0_vel), (BG, bg_sigma),
                          (BA, c.p0_accel_bias), (W_, c.p0_wind)))
        self._realigned += 1
        self._vm = VelocityMatcher(c.gps_baseline, c.gravity)  # it integrated the old attitude
        self._far_match = False

    @property
    def realignments(self) -> int:
        return self._realigned

    def calibrate_gyro(self, bias, sigma: float) -> None:
        """The gyro bias (rad/s, body) measured at rest (gyro_rest.py), 1σ ``sigma``: the
        bias states take it, uncorrelated with the rest, and so does every later reset."""
        self._bias0 = (tuple(float(b) for b in bias), float(sigma))
        x = self.x.copy()
        x[BG] = self._bias0[0]
        self._restart(x, ((BG, sigma),))

    def estimate(self) -> Estimate:
        x = self.x
        p = (float(x[0]), float(x[1]), float(x[2]))
        v = (float(x[3]), float(x[4]), float(x[5]))
        return Estimate(
            t=self._t, q_wb=(float(x[6]), float(x[7]), float(x[8]), float(x[9])),
            omega_b=self._omega, gyro_bias_b=(float(x[10]), float(x[11]), float(x[12])),
            p_w=p, v_w=v, altitude=-p[2], climb_rate=-v[2],
            health=EstimatorHealth(converged=self._good_s > 1.0, rejected=self._rejected,
                                   innovation_ratio=self._ratio))

    @property
    def position_sigma(self) -> float:
        """RMS 1σ of the horizontal position, m."""
        P = self._ekf.P
        return math.sqrt(0.5 * (P[0, 0] + P[1, 1]))


def airframe_drag(airframe) -> tuple[float, float]:
    """``(c, c2)`` of the drag measurement from the airframe's drag (sitl/aero.py): c the
    linear drag and the rotors' H-force at hover speed over the mass, ``(D + k_d Ω_Σ,hover)/m``,
    c2 the quadratic body drag ``½ ρ C_d A / m``; x and y averaged. What PX4's EKF2 takes as
    EKF2_MCOEF and EKF2_BCOEF_X/Y, which its users identify from flight logs."""
    d, m = airframe.drag, airframe.mass
    omega_hover = math.sqrt(m * GRAVITY / (airframe.n_rotors * airframe.k_T))
    linear = 0.5 * (d.linear[0] + d.linear[1])
    quad = 0.5 * (d.cd_area[0] + d.cd_area[1])
    return ((linear + d.rotor_drag * airframe.n_rotors * omega_hover) / m,
            0.5 * d.rho * quad / m)


def for_airframe(airframe, mag_w=None) -> NavEkf:
    """The bundled ``nav`` estimator, with the Earth field ``mag_w`` (T, NED) and the drag
    measurement of the airframe's own drag (:func:`airframe_drag`; the fixed 0.25 1/s it had
    was 0.03–0.10 short on the bundled quads, 0.6 m/s² at 6 m/s, 3.5° of tilt). A tilting
    airframe's gets no drag measurement: its rotors' thrust has x/y components, so the
    multirotor model f_xy = −k_d v_b/m does not hold there."""
    kw = {} if mag_w is None else {"mag_w": tuple(mag_w)}
    if airframe.tilting:
        kw["drag_c"] = 0.0
    else:
        kw["drag_c"], kw["drag_c2"] = airframe_drag(airframe)
    return NavEkf(NavEkfConfig(**kw))
