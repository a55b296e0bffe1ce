"""Synthetic flights for the estimator tests and bench/estimation.py: a kinematic multirotor.

The attitude follows a smooth profile (roll, pitch, yaw functions of time); the translation
obeys the multirotor model — thrust along body −z holding altitude, rotor drag
``−(k_d/m) v_b`` on body x/y — so the accelerometer reads what a real one reads:
``f_b = Rᵀ(a_w − g) = (−c v_b,x, −c v_b,y, −T/m − c_z v_b,z)``, not ``−Rᵀ g``. Integrated with
semi-implicit Euler at 1 kHz, sampled at 50 Hz; sensors = truth + seeded noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from mavhil.geometry import euler_to_quat, quat_log, quat_mul, quat_conj, quat_rotate, \
    quat_rotate_inv
from companion.estimators.base import DEFAULT_MAG_NED as MAG_NED  # the filters' default field
from mavhil.measurements import BaroSample, GpsSample, ImuSample, RangeSample, SensorFrame

G = 9.80665


@dataclass(frozen=True)
class TruthPoint:
    t: float
    q_wb: tuple
    omega_b: tuple
    p_w: tuple
    v_w: tuple
    a_w: tuple
    f_b: tuple


@dataclass
class Noise:
    gyro: float = 0.005  # rad/s per sample (white, with vibration)
    accel: float = 0.15  # m/s² per sample
    mag: float = 0.5e-6  # tesla
    gyro_bias: tuple = (0.0, 0.0, 0.0)  # rad/s
    gps_rate: float = 10.0  # Hz
    gps_delay: float = 0.1  # s (report arrives this long after GpsSample.t)
    gps_pos: float = 0.5  # m
    gps_vel: float = 0.05  # m/s
    baro: float = 1.2  # Pa (≈ 0.1 m)
    range_sigma: float = 0.01  # m
    range_max: float = 4.0
    mag_disturbance: Callable[[float], tuple] | None = None  # t -> added field, NED tesla
    gps_dropout: tuple = ()  # (t0, t1) pairs without fix


def bench_profile(t: float) -> tuple[float, float, float]:
    """Hover 0–15 s, then 30–45° tilts back and forth with a slow yaw (roll, pitch, yaw)."""
    ramp = 0.0 if t < 15.0 else min(1.0, (t - 15.0) / 3.0)
    ramp = ramp * ramp * (3.0 - 2.0 * ramp)
    roll = ramp * 0.52 * math.sin(2.0 * math.pi * (t - 15.0) / 9.0)
    pitch = ramp * 0.62 * math.sin(2.0 * math.pi * (t - 15.0) / 7.0 + 0.7)
    yaw = 0.3 + (0.0 if t < 15.0 else 0.08 * (t - 15.0))
    return roll, pitch, yaw


def hover_profile(t: float) -> tuple[float, float, float]:
    return 0.02 * math.sin(0.7 * t), 0.015 * math.sin(0.5 * t + 1.0), 0.3


def fly(duration: float = 60.0, profile: Callable = bench_profile, noise: Noise = Noise(),
        seed: int = 0, rate: float = 50.0, drag_c: float = 0.25, alt0: float = 10.0):
    """Return ``(frames, truth)``: lists of SensorFrame and TruthPoint at ``rate`` Hz."""
    rng = np.random.default_rng(seed)
    h = 0.001
    sub = int(round(1.0 / (rate * h)))
    n_frames = int(round(duration * rate))
    p = [0.0, 0.0, -alt0]
    v = [0.0, 0.0, 0.0]
    frames, truth = [], []
    gps_queue = []  # (arrival time, GpsSample)
    next_gps = 0.0
    q_prev = euler_to_quat(*profile(0.0))
    t = 0.0
    a_w = (0.0, 0.0, 0.0)
    f_b = (0.0, 0.0, -G)
    for k in range(n_frames):
        for _ in range(sub):
            q = euler_to_quat(*profile(t + 0.5 * h))
            vb = quat_rotate_inv(q, v)
            drag_b = (-drag_c * vb[0], -drag_c * vb[1], -0.1 * drag_c * vb[2])
            dw = quat_rotate(q, drag_b)
            # altitude hold: choose thrust so that a_z = −2 v_z − (p_z + alt0)
            az_des = -2.0 * v[2] - 1.0 * (p[2] + alt0)
            r22 = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])
            thrust = (G + dw[2] - az_des) / max(r22, 0.3)  # T/m, along body −z
            f_b = (drag_b[0], drag_b[1], drag_b[2] - thrust)
            fw = quat_rotate(q, f_b)
            a_w = (fw[0], fw[1], fw[2] + G)
            v = [v[i] + a_w[i] * h for i in range(3)]
            p = [p[i] + v[i] * h for i in range(3)]
            t += h
        t = round(t, 9)
        q = euler_to_quat(*profile(t))
        qa = euler_to_quat(*profile(t - 1e-4))
        qb = euler_to_quat(*profile(t + 1e-4))
        w = quat_log(quat_mul(quat_conj(qa), qb))
        omega = (w[0] / 2e-4, w[1] / 2e-4, w[2] / 2e-4)
        vb = quat_rotate_inv(q, v)
        f_b = (-drag_c * vb[0], -drag_c * vb[1], f_b[2])
        truth.append(TruthPoint(t, q, omega, tuple(p), tuple(v), a_w, f_b))
        ng = rng.normal(0.0, noise.gyro, 3)
        na = rng.normal(0.0, noise.accel, 3)
        nm = rng.normal(0.0, noise.mag, 3)
        gyro = tuple(omega[i] + noise.gyro_bias[i] + ng[i] for i in range(3))
        accel = tuple(f_b[i] + na[i] for i in range(3))
        mag_w = MAG_NED
        if noise.mag_disturbance is not None:
            d = noise.mag_disturbance(t)
            mag_w = (mag_w[0] + d[0], mag_w[1] + d[1], mag_w[2] + d[2])
        mb = quat_rotate_inv(q, mag_w)
        mag = tuple(mb[i] + nm[i] for i in range(3))
        imu = ImuSample(t, gyro, accel, mag)
        if t + 1e-9 >= next_gps:
            next_gps += 1.0 / noise.gps_rate
            fix = not any(a <= t < b for a, b in noise.gps_dropout)
            gp = tuple(p[i] + rng.normal(0.0, noise.gps_pos * (1.5 if i == 2 else 1.0))
                       for i in range(3))
            gv = tuple(v[i] + rng.normal(0.0, noise.gps_vel) for i in range(3))
            gps_queue.append((t + noise.gps_delay, GpsSample(t, gp, gv, fix,
                                                             noise.gps_pos, 1.5 * noise.gps_pos)))
        gps = None
        if gps_queue and gps_queue[0][0] <= t + 1e-9:
            gps = gps_queue.pop(0)[1]
        alt = -p[2]
        pressure = 101325.0 * (1.0 - 0.0065 * alt / 288.15) ** 5.2561 + rng.normal(0, noise.baro)
        baro = BaroSample(t, pressure, 15.0)
        r22 = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])
        dist = alt / r22 if r22 > 0.1 else float("inf")
        valid = 0.2 <= dist <= noise.range_max
        rs = RangeSample(t, dist + rng.normal(0.0, noise.range_sigma) if valid else 0.0, valid,
                         0.2, noise.range_max)
        frames.append(SensorFrame(t, imu, baro=baro, range=rs, gps=gps))
    return frames, truth


def tilt_heading_error(q_est, q_true) -> tuple[float, float]:
    """(tilt error, heading error) in rad: the angle between body z axes, and the yaw of the
    remaining error about world z."""
    ze = quat_rotate(q_est, (0.0, 0.0, 1.0))
    zt = quat_rotate(q_true, (0.0, 0.0, 1.0))
    c = max(-1.0, min(1.0, ze[0] * zt[0] + ze[1] * zt[1] + ze[2] * zt[2]))
    tilt = math.acos(c)
    # heading: compare the projections of body x on the horizontal plane
    xe = quat_rotate(q_est, (1.0, 0.0, 0.0))
    xt = quat_rotate(q_true, (1.0, 0.0, 0.0))
    he = math.atan2(xe[1], xe[0]) - math.atan2(xt[1], xt[0])
    he = (he + math.pi) % (2.0 * math.pi) - math.pi
    return tilt, he
