"""Behaviour of the attitude estimators on synthetic flights with seeded noise.

Each factory builds an estimator given its initial attitude; every test runs all of them.
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from companion.estimators import (AttitudeEkf, AttitudeEkfConfig, ComplementaryConfig,
                                  ComplementaryFilter, Estimator, NavEkf, NavEkfConfig)
from estim_synth import Noise, bench_profile, fly, hover_profile, tilt_heading_error
from mavhil.geometry import IDENTITY, euler_to_quat, quat_mul
from mavhil.measurements import ImuSample, SensorFrame

FACTORIES = {
    "complementary-quest": lambda q0: ComplementaryFilter(ComplementaryConfig(q0=q0)),
    "complementary-triad": lambda q0: ComplementaryFilter(ComplementaryConfig(q0=q0,
                                                                              method="triad")),
    "ekf": lambda q0: AttitudeEkf(AttitudeEkfConfig(q0=q0)),
}


def run(est, frames, truth, inject=None):
    errs = []
    for i, (fr, tr) in enumerate(zip(frames, truth)):
        if inject is not None:
            fr = inject(i, fr)
        e = est.update(fr, 0.02)
        errs.append(tilt_heading_error(e.q_wb, tr.q_wb))
    return e, np.degrees(np.array(errs))


@pytest.fixture(scope="module")
def hover():
    return fly(40.0, hover_profile, Noise(), seed=11)


@pytest.mark.parametrize("name", FACTORIES)
def test_is_an_estimator(name):
    assert isinstance(FACTORIES[name](IDENTITY), Estimator)


@pytest.mark.parametrize("name", FACTORIES)
@pytest.mark.parametrize("axis", [(1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.6, 0.0, 0.8)])
def test_converges_from_90_degree_error(name, axis, hover):
    frames, truth = hover
    s = math.sin(math.pi / 4)
    q_err = (math.cos(math.pi / 4), s * axis[0], s * axis[1], s * axis[2])
    q0 = quat_mul(truth[0].q_wb, q_err)
    q0 = (-q0[0], -q0[1], -q0[2], -q0[3])  # the sign flip must not matter
    est = FACTORIES[name](q0)
    e, errs = run(est, frames[:1500], truth[:1500])
    assert errs[0, 0] > 40.0 or abs(errs[0, 1]) > 40.0
    assert np.all(errs[-250:, 0] < 1.0)
    assert np.all(np.abs(errs[-250:, 1]) < 3.0)
    assert e.health.converged


@pytest.mark.parametrize("name", FACTORIES)
def test_constant_gyro_bias_learned_within_30_s(name):
    bias = (0.02, -0.02, 0.02)
    frames, truth = fly(30.0, hover_profile, Noise(gyro_bias=bias), seed=12)
    est = FACTORIES[name](truth[0].q_wb)
    e, errs = run(est, frames, truth)
    np.testing.assert_allclose(e.gyro_bias_b, bias, atol=0.004)
    assert np.all(errs[-250:, 0] < 1.0)
    # the rate it reports is the gyro minus the learned bias
    np.testing.assert_allclose(e.omega_b, truth[-1].omega_b, atol=0.02)


@pytest.mark.parametrize("name", FACTORIES)
def test_magnetic_disturbance_moves_heading_not_tilt(name):
    # from 10 s a horizontal disturbance of 1.2e-5 T across the north field (≈ 30° deflection)
    noise = Noise(mag_disturbance=lambda t: (0.0, 1.2e-5, 0.0) if t >= 10.0 else (0.0, 0.0, 0.0))
    frames, truth = fly(30.0, hover_profile, noise, seed=13)
    est = FACTORIES[name](truth[0].q_wb)
    _, errs = run(est, frames, truth)
    assert np.max(np.abs(errs[-250:, 1])) > 10.0  # the heading follows the field ...
    assert np.max(errs[250:, 0]) < 1.2  # ... the tilt does not (after the start-up transient)


@pytest.mark.parametrize("name", FACTORIES)
def test_nan_and_out_of_range_samples_rejected(name, hover):
    frames, truth = hover
    nan = float("nan")

    def inject(i, fr):
        if 500 <= i < 600 and i % 3 == 0:
            imu = fr.imu
            bad = [ImuSample(imu.t, (nan, 0.0, 0.0), imu.accel_b, imu.mag_b),
                   ImuSample(imu.t, imu.gyro_b, (nan, nan, nan), imu.mag_b),
                   ImuSample(imu.t, imu.gyro_b, imu.accel_b, (float("inf"), 0.0, 0.0)),
                   ImuSample(imu.t, (1e3, 0.0, 0.0), imu.accel_b, imu.mag_b),
                   ImuSample(imu.t, imu.gyro_b, (0.0, 0.0, 0.0), imu.mag_b)][(i // 3) % 5]
            return dataclasses.replace(fr, imu=bad)
        return fr

    _, clean = run(FACTORIES[name](truth[0].q_wb), frames[:1000], truth[:1000])
    est = FACTORIES[name](truth[0].q_wb)
    e, errs = run(est, frames[:1000], truth[:1000], inject)
    assert all(math.isfinite(c) for c in e.q_wb + e.omega_b + e.gyro_bias_b)
    assert e.health.rejected >= 30
    assert np.max(errs[250:, 0]) < 1.0 and np.max(np.abs(errs[250:, 1])) < 3.0
    # the bad samples cost at most the information they would have carried
    assert np.max(np.abs(errs[:, 0] - clean[:, 0])) < 0.5


@pytest.mark.parametrize("name", FACTORIES)
def test_all_zero_rates_level_stays_level(name):
    from estim_synth import MAG_NED
    est = FACTORIES[name](IDENTITY)
    for k in range(200):
        e = est.update(SensorFrame(0.02 * (k + 1), ImuSample(0.02 * (k + 1), (0.0, 0.0, 0.0),
                                                            (0.0, 0.0, -9.80665), MAG_NED)), 0.02)
    np.testing.assert_allclose(e.q_wb, IDENTITY, atol=1e-9)
    np.testing.assert_allclose(e.gyro_bias_b, (0.0, 0.0, 0.0), atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(list(FACTORIES)),
       st.lists(st.tuples(st.tuples(*[st.floats(-40.0, 40.0)] * 3),
                          st.tuples(*[st.floats(-200.0, 200.0)] * 3),
                          st.tuples(*[st.floats(-1e-4, 1e-4)] * 3),
                          st.floats(1e-4, 0.1)), min_size=1, max_size=30))
def test_quaternion_stays_unit_norm(name, samples):
    est = FACTORIES[name](euler_to_quat(0.1, -0.2, 0.3))
    t = 0.0
    for gyro, accel, mag, dt in samples:
        t += dt
        e = est.update(SensorFrame(t, ImuSample(t, gyro, accel, mag)), dt)
        n = math.sqrt(sum(c * c for c in e.q_wb))
        assert abs(n - 1.0) < 1e-9
        assert e.q_wb[0] >= 0.0


@pytest.fixture(scope="module")
def bench_flight():
    return fly(45.0, bench_profile, Noise(), seed=14)


@pytest.mark.parametrize("kind", ["complementary", "ekf"])
def test_multirotor_accel_model_keeps_tilt_in_manoeuvres(kind, bench_flight):
    """A filter that assumes f ≈ −g tilts by degrees while the vehicle accelerates."""
    frames, truth = bench_flight
    q0 = truth[0].q_wb
    make = {"complementary": lambda m: ComplementaryFilter(ComplementaryConfig(q0=q0,
                                                                               accel_model=m)),
            "ekf": lambda m: AttitudeEkf(AttitudeEkfConfig(q0=q0, accel_model=m))}[kind]
    ts = np.array([t.t for t in truth])
    rms = {}
    for model in ("multirotor", "naive"):
        _, errs = run(make(model), frames, truth)
        rms[model] = math.sqrt(np.mean(errs[ts > 18.0, 0] ** 2))
    assert rms["multirotor"] < 1.0
    assert rms["naive"] > 5.0


def test_nav_ekf_is_an_estimator():
    assert isinstance(NavEkf(NavEkfConfig()), Estimator)


def test_attitude_ekf_does_not_depend_on_the_sign_of_its_quaternion():
    """q and −q are one attitude: a filter holding the other sign (x_q → −x_q, and P's
    quaternion–bias blocks negated with it) must give the same estimates. Heading south
    (yaw ≈ π, w ≈ 0) the filter's own w ≥ 0 rule flips the sign back and forth."""
    import copy

    def south(t):
        return 0.02 * math.sin(0.7 * t), 0.015 * math.sin(0.5 * t + 1.0), \
            math.pi + 0.05 * math.sin(0.5 * t)
    frames, truth = fly(12.0, south, Noise(gyro_bias=(0.02, -0.02, 0.02)), seed=14)
    a = AttitudeEkf(AttitudeEkfConfig(q0=truth[0].q_wb))
    for fr in frames[:300]:
        a.update(fr, 0.02)
    b = copy.deepcopy(a)
    ekf = b._ekf
    assert np.abs(ekf.P[:4, 4:]).max() > 1e-9  # there is a cross-covariance to get right
    x = ekf.x.copy()
    x[:4] *= -1.0
    P = ekf.P.copy()
    P[:4, 4:] *= -1.0
    P[4:, :4] *= -1.0
    ekf.x, ekf.P = x, P
    b._xl = [float(v) for v in x[:, 0]]
    for fr in frames[300:]:
        ea, eb = a.update(fr, 0.02), b.update(fr, 0.02)
        sign = 1.0 if ea.q_wb[0] * eb.q_wb[0] + ea.q_wb[1] * eb.q_wb[1] >= 0 else -1.0
        np.testing.assert_allclose(ea.q_wb, [sign * c for c in eb.q_wb], atol=1e-9)
        np.testing.assert_allclose(ea.gyro_bias_b, eb.gyro_bias_b, atol=1e-9)


def test_a_gps_acceleration_stops_counting_a_second_after_its_fix():
    """The accelerometer's σ is inflated by the horizontal acceleration between the last two
    GPS velocities; after a GPS loss that old acceleration must not keep inflating it."""
    from mavhil.measurements import GpsSample

    ekf = AttitudeEkf(AttitudeEkfConfig())
    hover = ImuSample(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, -9.81), (0.2, 0.0, 0.4))

    def sigma() -> float:  # the accelerometer block's 1σ (unit-vector units)
        return math.sqrt(ekf._accel_block(hover.accel_b)[0][3])  # ("dir", z, u, σ², gate)

    calm = sigma()
    t = 0.0
    for k in range(100):  # 2 s level, GPS at 5 Hz accelerating at 2 m/s² northwards
        t = 0.02 * (k + 1)
        gps = GpsSample(t, (0.0, 0.0, 0.0), (2.0 * t, 0.0, 0.0), True) if k % 10 == 9 else None
        ekf.update(SensorFrame(t, dataclasses.replace(hover, t=t), gps=gps), 0.02)
    inflated = sigma()
    assert inflated > 1.5 * calm
    for k in range(100):  # the GPS is lost: 2 s more of IMU only
        t += 0.02
        ekf.update(SensorFrame(t, dataclasses.replace(hover, t=t)), 0.02)
    assert sigma() == pytest.approx(calm)
