"""Gyro, accelerometer, vibration and magnetometer against their stated error models."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mavhil.airframe import G
from mavhil.geometry import euler_to_quat, quat_rotate_inv
from sitl.sensors.config import AccelConfig, GyroConfig, MagConfig, SensorConfig, ThermalConfig
from sitl.sensors.imu import Gyro
from sitl.sensors.suite import SensorSuite

from sensor_helpers import make_truth, run_frames


def _gyro_only(**gyro) -> SensorConfig:
    ideal = SensorConfig.ideal()
    return dataclasses.replace(ideal, gyro=dataclasses.replace(ideal.gyro, **gyro))


@pytest.mark.parametrize("q", [(1.0, 0.0, 0.0, 0.0), euler_to_quat(0.3, -0.2, 1.0)])
def test_accelerometer_reads_minus_g_at_rest(quad, q):
    suite = SensorSuite(quad, SensorConfig.ideal(), np.random.default_rng(1))
    frames = run_frames(suite, make_truth(q_wb=q), 5)
    expected = quat_rotate_inv(q, (0.0, 0.0, -G))
    np.testing.assert_allclose(frames[-1].imu.accel_b, expected, atol=1e-12)
    if q[0] == 1.0:
        np.testing.assert_allclose(frames[-1].imu.accel_b, (0.0, 0.0, -G), atol=1e-12)


def test_accelerometer_with_default_noise_averages_to_minus_g(quad):
    cfg = dataclasses.replace(SensorConfig(), accel=dataclasses.replace(
        AccelConfig(), bias_sigma=0.0, bias_walk=0.0))
    suite = SensorSuite(quad, cfg, np.random.default_rng(2))
    acc = np.array([f.imu.accel_b for f in run_frames(suite, make_truth(), 500)])
    np.testing.assert_allclose(acc.mean(axis=0), (0.0, 0.0, -G), atol=0.02)


def test_gyro_noise_and_bias_match_configuration(quad):
    density, bias = 0.005, (0.05, -0.03, 0.02)  # the mean of 4000 frames is good to ±0.6 mrad/s
    suite = SensorSuite(quad, _gyro_only(noise_density=density, bias=bias),
                        np.random.default_rng(3))
    gyro = np.array([f.imu.gyro_b for f in run_frames(suite, make_truth(), 4000)])
    sigma = density / math.sqrt(0.020)  # averaged over a 20 ms frame
    np.testing.assert_allclose(gyro.std(axis=0), sigma, rtol=0.10)
    np.testing.assert_allclose(gyro.mean(axis=0), bias, rtol=0.10)


def test_latest_mode_noise_is_the_physics_rate_sample(quad):
    density = 0.005
    std = {}
    for mode in ("average", "latest"):
        cfg = dataclasses.replace(_gyro_only(noise_density=density), imu_mode=mode)
        suite = SensorSuite(quad, cfg, np.random.default_rng(4))
        std[mode] = np.array([f.imu.gyro_b for f in run_frames(suite, make_truth(), 3000)]).std(0)
    np.testing.assert_allclose(std["average"], density / math.sqrt(0.020), rtol=0.10)
    np.testing.assert_allclose(std["latest"], density * math.sqrt(1000.0), rtol=0.10)


def test_gyro_reads_mean_rate_over_the_frame(quad):
    suite = SensorSuite(quad, SensorConfig.ideal(), np.random.default_rng(5))
    for k in range(20):  # a rate ramp 0 … 0.19 rad/s
        suite.accumulate((0.01 * k, 0.0, -0.01 * k), (0.0, 0.0, -G), (600.0,) * 4)
    frame = suite.sample(make_truth(t=0.02))
    np.testing.assert_allclose(frame.imu.gyro_b, (0.095, 0.0, -0.095), atol=1e-12)


def test_bias_random_walk_grows_as_sqrt_time():
    walk, dt, members = 0.01, 0.02, 1500
    rng = np.random.default_rng(6)
    gyros = [Gyro(GyroConfig(bias_sigma=0.0, bias_walk=walk), rng) for _ in range(members)]
    spread = {}
    for k in range(1, 101):
        for g in gyros:
            g.advance(dt, rng.standard_normal(3).tolist())
        if k in (25, 100):
            spread[k] = np.array([g.bias for g in gyros]).std(axis=0)
    np.testing.assert_allclose(spread[25], walk * math.sqrt(25 * dt), rtol=0.10)
    np.testing.assert_allclose(spread[100], walk * math.sqrt(100 * dt), rtol=0.10)
    np.testing.assert_allclose(spread[100] / spread[25], 2.0, rtol=0.10)


def test_suite_reports_the_wandering_bias(quad):
    suite = SensorSuite(quad, _gyro_only(bias_walk=0.01), np.random.default_rng(7))
    for k in range(50):
        frame = run_frames(suite, make_truth(), 1, t0=0.02 * k)[0]
        np.testing.assert_allclose(frame.imu.gyro_b, suite.gyro.bias, atol=1e-15)
    assert np.linalg.norm(suite.gyro.bias) > 0.0


def test_gyro_turn_on_bias_is_drawn_once(quad):
    cfg = _gyro_only(bias_sigma=0.01)
    a = SensorSuite(quad, cfg, np.random.default_rng(8))
    gyro = [f.imu.gyro_b for f in run_frames(a, make_truth(), 10)]
    assert all(g == gyro[0] for g in gyro)  # constant over time, no walk
    assert 0.0 < np.linalg.norm(gyro[0]) < 0.1


def test_gyro_temperature_drift(quad):
    coeff = (1e-3, -2e-3, 0.0)
    ideal = SensorConfig.ideal()
    cfg = dataclasses.replace(ideal, gyro=dataclasses.replace(ideal.gyro, temp_coeff=coeff),
                              thermal=ThermalConfig(start=15.0, final=45.0, tau=2.0,
                                                    reference=25.0))
    suite = SensorSuite(quad, cfg, np.random.default_rng(9))
    frames = run_frames(suite, make_truth(), 200)
    for f in (frames[0], frames[99], frames[-1]):
        temp = 45.0 - 30.0 * math.exp(-f.t / 2.0)
        assert f.imu.temperature == pytest.approx(temp)
        np.testing.assert_allclose(f.imu.gyro_b, [c * (temp - 25.0) for c in coeff], atol=1e-12)


def test_saturation(quad):
    suite = SensorSuite(quad, SensorConfig.ideal(), np.random.default_rng(10))
    lim_g, lim_a = suite.config.gyro.saturation, suite.config.accel.saturation
    tr = make_truth(omega_b=(50.0, -50.0, 1.0), a_w=(0.0, 0.0, 300.0))
    frame = run_frames(suite, tr, 1)[0]
    assert frame.imu.gyro_b == pytest.approx((lim_g, -lim_g, 1.0))
    assert frame.imu.accel_b[2] == pytest.approx(lim_a)


def _vibration_config(mode: str) -> SensorConfig:
    ideal = SensorConfig.ideal()
    return dataclasses.replace(ideal, imu_mode=mode, accel=dataclasses.replace(
        ideal.accel, vibration_xy=2.0, vibration_z=1.0))


def test_vibration_appears_at_the_rotor_frequency(quad):
    omega = quad.hover_omega()
    suite = SensorSuite(quad, _vibration_config("latest"), np.random.default_rng(11))
    tr = make_truth(rotor_speeds=(omega,) * 4)
    n = 4096
    x = np.array([f.imu.accel_b[0] for f in run_frames(suite, tr, n, steps=1)])
    spectrum = np.abs(np.fft.rfft(x - x.mean()))
    freqs = np.fft.rfftfreq(n, d=0.001)
    assert freqs[np.argmax(spectrum)] == pytest.approx(omega / (2 * math.pi), abs=2 * freqs[1])
    # four rotors of amplitude 2 m/s², random phases: RMS between 0 and 2·4/√2
    assert 0.1 < x.std() < 2.0 * 4 / math.sqrt(2)


def test_vibration_grows_with_rotor_speed_squared(quad):
    omega = quad.hover_omega()
    rms = []
    for w in (omega, 2 * omega):
        suite = SensorSuite(quad, _vibration_config("latest"), np.random.default_rng(12))
        frames = run_frames(suite, make_truth(rotor_speeds=(w,) * 4), 2000, steps=1)
        rms.append(np.array([f.imu.accel_b[2] + G for f in frames]).std())
    assert rms[1] / rms[0] == pytest.approx(4.0, rel=0.05)


def test_vibration_averages_down_over_the_frame(quad):
    omega = quad.hover_omega()
    tr = make_truth(rotor_speeds=(omega, 1.01 * omega, 0.99 * omega, 1.02 * omega))
    rms = {}
    for mode in ("average", "latest"):
        suite = SensorSuite(quad, _vibration_config(mode), np.random.default_rng(13))
        acc = np.array([f.imu.accel_b for f in run_frames(suite, tr, 1000)])
        rms[mode] = np.sqrt(((acc - (0.0, 0.0, -G)) ** 2).sum(axis=1).mean())
    # the mean of a sinusoid over T is attenuated by |sin(ΩT/2) / (ΩT/2)| ≤ 2/(ΩT) ≈ 0.12
    assert rms["latest"] > 1.0
    assert rms["average"] < 0.15 * rms["latest"]


def test_magnetometer_rotates_the_earth_field(quad):
    field = (2.0e-5, 0.0, 4.0e-5)
    hard = (1e-6, -2e-6, 3e-7)
    ideal = SensorConfig.ideal()
    cfg = dataclasses.replace(ideal, mag=MagConfig(field_ned=field, hard_iron=hard, noise=0.0))
    suite = SensorSuite(quad, cfg, np.random.default_rng(14))
    level = run_frames(suite, make_truth(), 1)[0].imu.mag_b
    np.testing.assert_allclose(level, np.add(field, hard), atol=1e-15)
    east = run_frames(suite, make_truth(q_wb=euler_to_quat(0.0, 0.0, math.pi / 2)), 1,
                      t0=1.0)[0].imu.mag_b  # nose east: north is on the left (−y)
    np.testing.assert_allclose(east, np.add((0.0, -2.0e-5, 4.0e-5), hard), atol=1e-15)


def test_earth_field_from_declination_inclination_intensity():
    b = MagConfig(declination_deg=10.0, inclination_deg=60.0, intensity=50e-6).earth_field()
    assert np.linalg.norm(b) == pytest.approx(50e-6)
    assert math.degrees(math.atan2(b[1], b[0])) == pytest.approx(10.0)
    assert math.degrees(math.atan2(b[2], math.hypot(b[0], b[1]))) == pytest.approx(60.0)


def test_magnetometer_noise(quad):
    ideal = SensorConfig.ideal()
    cfg = dataclasses.replace(ideal, mag=dataclasses.replace(ideal.mag, noise=3e-7))
    suite = SensorSuite(quad, cfg, np.random.default_rng(15))
    mag = np.array([f.imu.mag_b for f in run_frames(suite, make_truth(), 2000, steps=1)])
    np.testing.assert_allclose(mag.std(axis=0), 3e-7, rtol=0.10)
