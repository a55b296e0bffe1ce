"""The suite as the plant drives it: reproducibility, no draws per step, rates, battery, ESC."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from mavhil.measurements import SensorFrame
from sitl.sensors.config import EscConfig, SensorConfig
from sitl.sensors.suite import SensorSuite

from sensor_helpers import make_truth, run_frames


def _flight(quad, seed: int, frames: int = 100) -> list[SensorFrame]:
    def moving(truth, t):
        return dataclasses.replace(truth, t=t, p_w=(t, 0.5 * t, -1.0 - 0.1 * t),
                                   v_w=(1.0, 0.5, -0.1), omega_b=(0.1, -0.2, 0.05))
    suite = SensorSuite(quad, SensorConfig(), np.random.default_rng(seed))
    return run_frames(suite, make_truth(), frames, update=moving)


def test_same_seed_same_frames_different_seed_different(quad):
    a, b, c = _flight(quad, 42), _flight(quad, 42), _flight(quad, 43)
    assert pickle.dumps(a) == pickle.dumps(b)
    assert all(x.imu.gyro_b != y.imu.gyro_b for x, y in zip(a, c))
    assert [x.gps.p_w for x in a if x.gps] != [y.gps.p_w for y in c if y.gps]


def test_accumulate_draws_no_random_numbers(quad):
    rng = np.random.default_rng(1)
    suite = SensorSuite(quad, SensorConfig(), rng)
    before = rng.bit_generator.state
    for _ in range(100):
        suite.accumulate((0.1, 0.2, 0.3), (0.0, 0.0, -9.8), (600.0, 610.0, 620.0, 630.0))
    assert rng.bit_generator.state == before


def test_every_frame_draws_the_same_block(quad):
    """One sensor's schedule does not shift the others' noise."""
    slow = dataclasses.replace(SensorConfig(), esc=EscConfig(rate=1.0))
    fast = dataclasses.replace(SensorConfig(), esc=EscConfig(rate=50.0))
    a = run_frames(SensorSuite(quad, slow, np.random.default_rng(2)), make_truth(), 30)
    b = run_frames(SensorSuite(quad, fast, np.random.default_rng(2)), make_truth(), 30)
    assert [f.imu for f in a] == [f.imu for f in b]
    assert sum(f.rotor_speeds is not None for f in a) == 1
    assert sum(f.rotor_speeds is not None for f in b) == 30


def test_defaults_without_config_or_rng(quad):
    suite = SensorSuite(quad)
    frames = run_frames(suite, make_truth(), 60)
    assert all(f.imu is not None for f in frames)
    assert frames[0].attitude is None and frames[1].attitude is not None  # one frame of delay
    kinds = {"baro": 50, "range": 20, "battery": 10, "rotor_speeds": 10}
    for name, rate in kinds.items():
        assert sum(getattr(f, name) is not None for f in frames) == pytest.approx(
            rate * 1.2, abs=1), name
    assert sum(f.gps is not None for f in frames) == 6  # 5 Hz from t = 0.02, 160 ms late


def test_sample_without_accumulate_uses_the_truth(quad):
    suite = SensorSuite(quad, SensorConfig.ideal(), np.random.default_rng(3))
    tr = make_truth(t=0.5, omega_b=(0.1, 0.2, 0.3))
    frame = suite.sample(tr)
    assert frame.imu.gyro_b == pytest.approx(tr.omega_b)
    assert frame.imu.accel_b == pytest.approx(tr.f_b)


def test_battery_monitor(quad):
    suite = SensorSuite(quad, SensorConfig(), np.random.default_rng(4))
    frames = run_frames(suite, make_truth(), 5000)
    batt = [f.battery for f in frames if f.battery is not None]
    v = np.array([b.voltage for b in batt])
    i = np.array([b.current for b in batt])
    assert v.mean() == pytest.approx(11.5, abs=0.005) and v.std() == pytest.approx(0.02, rel=0.1)
    assert i.mean() == pytest.approx(12.0, abs=0.02) and i.std() == pytest.approx(0.1, rel=0.1)
    assert all(b.remaining == 0.8 for b in batt)


def test_esc_speeds_are_quantised_and_noisy(quad):
    suite = SensorSuite(quad, SensorConfig(), np.random.default_rng(5))
    speeds = (600.0, 610.0, 620.0, 630.0)
    frames = run_frames(suite, make_truth(rotor_speeds=speeds), 5000)
    rep = np.array([f.rotor_speeds for f in frames if f.rotor_speeds is not None])
    q = suite.config.esc.quantum
    np.testing.assert_allclose(rep / q, np.round(rep / q), atol=1e-9)
    np.testing.assert_allclose(rep.mean(axis=0), speeds, atol=0.2)
    assert rep.std(axis=0) == pytest.approx([np.hypot(2.0, q / np.sqrt(12))] * 4, rel=0.1)


def test_ideal_suite_reports_the_truth(quad):
    suite = SensorSuite(quad, SensorConfig.ideal(delays=False), np.random.default_rng(6))
    tr = make_truth(omega_b=(0.1, -0.2, 0.3), p_w=(1.0, 2.0, -3.0), v_w=(0.1, 0.2, 0.3))
    frame = run_frames(suite, tr, 1)[0]
    assert frame.imu.gyro_b == pytest.approx(tr.omega_b, abs=1e-12)
    assert frame.attitude.q_wb == pytest.approx(tr.q_wb, abs=1e-12)
    assert frame.gps.p_w == pytest.approx(tr.p_w) and frame.gps.v_w == pytest.approx(tr.v_w)
    assert frame.range.distance == pytest.approx(3.0)
    assert frame.rotor_speeds == pytest.approx(tr.rotor_speeds)


def test_rejects_bad_physics_dt(quad):
    with pytest.raises(ValueError, match="physics_dt"):
        SensorSuite(quad, physics_dt=0.0)


@pytest.mark.parametrize("off", ["accel_bias", "gyro_bias", "ahrs_bias", "gps_walk"])
def test_turning_one_error_source_off_leaves_every_other_draw_as_it_was(quad, off):
    """An ablation compares like with like: the same seed with one source's σ at zero gives
    the same gyro noise, GPS noise and AHRS readings, and differs in that source alone."""
    d = SensorConfig()
    R = dataclasses.replace
    cfg = {"accel_bias": R(d, accel=R(d.accel, bias_sigma=0.0)),
           "gyro_bias": R(d, gyro=R(d.gyro, bias_sigma=0.0)),
           "ahrs_bias": R(d, ahrs=R(d.ahrs, bias_sigma=0.0)),
           "gps_walk": R(d, gps=R(d.gps, walk_h=0.0, walk_v=0.0))}[off]
    full = run_frames(SensorSuite(quad, d, np.random.default_rng(5)), make_truth(), 60)
    ablated = run_frames(SensorSuite(quad, cfg, np.random.default_rng(5)), make_truth(), 60)
    gyro_off = SensorSuite(quad, cfg, np.random.default_rng(5)).gyro.bias
    gyro_on = SensorSuite(quad, d, np.random.default_rng(5)).gyro.bias
    for a, b in zip(full, ablated):
        # the gyro differs by its bias alone (and only when that is the source turned off)
        np.testing.assert_allclose(np.subtract(a.imu.gyro_b, b.imu.gyro_b),
                                   np.subtract(gyro_on, gyro_off), atol=1e-12)
        assert a.imu.mag_b == b.imu.mag_b
    if off != "accel_bias":
        assert [x.imu.accel_b for x in full] == [x.imu.accel_b for x in ablated]
    if off != "ahrs_bias":
        assert [x.attitude for x in full] == [x.attitude for x in ablated]
    if off != "gps_walk":
        assert [x.gps for x in full] == [x.gps for x in ablated]
