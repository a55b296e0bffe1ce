"""GPS rate, delay, noise and wander; AHRS delay, noise and bias."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mavhil.geometry import euler_to_quat, quat_angle
from sitl.sensors.config import AhrsConfig, GpsConfig, SensorConfig
from sitl.sensors.gps import Gps
from sitl.sensors.suite import SensorSuite

from sensor_helpers import make_truth, run_frames


def _moving(truth, t):
    """Flies north at 1 m/s: the position gives away the time of a measurement."""
    return dataclasses.replace(truth, t=t, p_w=(t, 0.0, -2.0), v_w=(1.0, 0.0, 0.0))


def _gps_frames(quad, gps: GpsConfig, seconds: float = 10.0):
    cfg = dataclasses.replace(SensorConfig.ideal(), gps=gps)
    suite = SensorSuite(quad, cfg, np.random.default_rng(1))
    frames = run_frames(suite, make_truth(), int(seconds / 0.02), update=_moving)
    return [(f.t, f.gps) for f in frames if f.gps is not None]


def test_gps_rate_and_delay(quad):
    reports = _gps_frames(quad, dataclasses.replace(GpsConfig(), noise_h=0.0, noise_v=0.0,
                                                    noise_vel=0.0, walk_h=0.0, walk_v=0.0))
    assert len(reports) == pytest.approx(50, abs=1)  # 5 Hz over 10 s
    times = np.array([g.t for _, g in reports])
    np.testing.assert_allclose(np.diff(times), 0.2, atol=1e-9)
    for t_frame, g in reports:
        assert g.fix
        assert 0.15 <= t_frame - g.t < 0.15 + 0.02 + 1e-9  # released at the first frame due
        assert g.p_w == pytest.approx((g.t, 0.0, -2.0))  # truth at the measurement time
        assert g.v_w == pytest.approx((1.0, 0.0, 0.0))


def test_gps_delay_jitter_stays_in_bounds_and_in_order(quad):
    reports = _gps_frames(quad, dataclasses.replace(GpsConfig(), delay=0.15, delay_jitter=0.05),
                          seconds=20.0)
    ages = np.array([t - g.t for t, g in reports])
    assert ages.min() >= 0.10 - 1e-9 and ages.max() < 0.20 + 0.02 + 1e-9
    assert ages.std() > 0.01
    assert all(b.t > a.t for (_, a), (_, b) in zip(reports, reports[1:]))


def test_gps_without_fix(quad):
    reports = _gps_frames(quad, dataclasses.replace(GpsConfig(), enabled=False), seconds=2.0)
    assert reports and not any(g.fix for _, g in reports)
    late = _gps_frames(quad, dataclasses.replace(GpsConfig(), time_to_fix=1.0), seconds=3.0)
    assert all(g.fix == (g.t >= 1.0 - 1e-9) for _, g in late)
    assert any(g.fix for _, g in late) and not all(g.fix for _, g in late)


def test_gps_white_noise(quad):
    cfg = dataclasses.replace(GpsConfig(), walk_h=0.0, walk_v=0.0, noise_h=0.4, noise_v=0.8,
                              noise_vel=0.1)
    reports = _gps_frames(quad, cfg, seconds=240.0)
    err = np.array([np.subtract(g.p_w, (g.t, 0.0, -2.0)) for _, g in reports])
    np.testing.assert_allclose(err.std(axis=0), (0.4, 0.4, 0.8), rtol=0.10)
    vel = np.array([np.subtract(g.v_w, (1.0, 0.0, 0.0)) for _, g in reports])
    np.testing.assert_allclose(vel.std(axis=0), 0.1, rtol=0.10)
    assert reports[0][1].h_acc == pytest.approx(0.4)


def test_gps_random_walk_error_grows_as_sqrt_time():
    walk, members = 0.1, 1000
    rng = np.random.default_rng(2)
    cfg = GpsConfig(noise_h=0.0, noise_v=0.0, walk_h=walk, walk_v=walk, walk_tau=math.inf)
    receivers = [Gps(cfg, rng) for _ in range(members)]
    err = {}
    for k in range(101):  # measurements every 0.2 s
        t = 0.2 * k
        for g in receivers:
            g.measure(t, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), rng.standard_normal(10).tolist())
        if k in (25, 100):
            err[k] = np.array([g.error for g in receivers]).std(axis=0)
    np.testing.assert_allclose(err[25], walk * math.sqrt(5.0), rtol=0.10)
    np.testing.assert_allclose(err[100], walk * math.sqrt(20.0), rtol=0.10)


def test_gps_gauss_markov_error_is_stationary():
    rng = np.random.default_rng(3)
    cfg = GpsConfig(noise_h=0.0, noise_v=0.0, walk_h=0.1, walk_v=0.2, walk_tau=10.0)
    receivers = [Gps(cfg, rng) for _ in range(1000)]
    for k in range(60):
        for g in receivers:
            g.measure(0.2 * k, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), rng.standard_normal(10).tolist())
        if k in (0, 59):
            spread = np.array([g.error for g in receivers]).std(axis=0)
            np.testing.assert_allclose(spread, np.array([0.1, 0.1, 0.2]) * math.sqrt(5.0),
                                       rtol=0.10)


def test_ahrs_delay(quad):
    cfg = dataclasses.replace(SensorConfig.ideal(), ahrs=AhrsConfig(
        delay_frames=3, noise=0.0, bias_sigma=0.0, omega_noise=0.0))
    suite = SensorSuite(quad, cfg, np.random.default_rng(4))

    def turning(truth, t):
        return dataclasses.replace(truth, t=t, q_wb=euler_to_quat(0.0, 0.0, t),
                                   omega_b=(0.0, 0.0, t))

    frames = run_frames(suite, make_truth(), 50, update=turning)
    assert [f.attitude for f in frames[:3]] == [None] * 3
    for f in frames[3:]:
        assert f.attitude.t == f.t  # stamped when output: the lag is hidden, as in a real AHRS
        assert f.attitude.q_wb == pytest.approx(euler_to_quat(0.0, 0.0, f.t - 0.06), abs=1e-12)
        assert f.attitude.omega_b[2] == pytest.approx(f.t - 0.06)


def test_ahrs_noise_and_bias(quad):
    noise, bias = 0.002, 0.01
    cfg = dataclasses.replace(SensorConfig.ideal(), ahrs=AhrsConfig(
        delay_frames=0, noise=noise, bias_sigma=bias, bias_tau=0.1, omega_noise=0.003))
    suite = SensorSuite(quad, cfg, np.random.default_rng(5))
    q = euler_to_quat(0.2, -0.1, 2.0)
    frames = run_frames(suite, make_truth(q_wb=q), 5000)  # 100 s = 1000 τ_b
    angles = np.array([quat_angle(f.attitude.q_wb, q) for f in frames])
    # error per axis ~ N(0, noise² + bias²): the angle is Maxwell distributed
    assert np.sqrt((angles ** 2).mean() / 3.0) == pytest.approx(math.hypot(noise, bias),
                                                                 rel=0.10)
    w = np.array([f.attitude.omega_b for f in frames])
    np.testing.assert_allclose(w.std(axis=0), 0.003, rtol=0.10)
