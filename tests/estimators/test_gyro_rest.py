"""The gyro bias measured at rest (companion/estimators/gyro_rest.py), each estimator taking it,
and the flight stack calibrating while disarmed, not while armed."""

import math

import numpy as np
import pytest

from companion.estimators import AttitudeEkf, ComplementaryFilter, NavEkf
from companion.estimators.base import DEFAULT_MAG_NED, GRAVITY
from companion.estimators.gyro_rest import GyroRestCalibration
from companion.flight import FlightConfig, FlightStack
from companion.modes import Mode
from companion.pilot_command import PilotCommand
from mavhil.airframe import load_airframe
from mavhil.measurements import ImuSample, SensorFrame

DT = 0.02
BIAS = (0.0012, -0.0021, 0.0009)  # rad/s: 0.07, −0.12, 0.05 °/s (the turn-on bias's 1σ 0.1°/s)
RATE_NOISE = 6e-4  # rad/s per 20 ms frame: the plant's gyro noise density over a frame mean
LEVEL = (0.0, 0.0, -GRAVITY)


def still(n, seed=3, bias=BIAS, accel=LEVEL):
    """n frames' (gyro, accel) of a vehicle standing still, seeded noise."""
    rng = np.random.default_rng(seed)
    w = np.asarray(bias) + RATE_NOISE * rng.standard_normal((n, 3))
    f = np.asarray(accel) + 0.01 * rng.standard_normal((n, 3))
    return [(tuple(a), tuple(b)) for a, b in zip(w.tolist(), f.tolist())]


def feed(cal, samples):
    return [cal.update(w, f, DT) for w, f in samples]


def test_a_still_vehicle_gives_its_bias_after_a_second():
    out = feed(GyroRestCalibration(sigma_floor=0.0), still(100))
    assert all(r is None for r in out[:49])  # under min_s of stillness: nothing yet
    bias, sigma = out[-1]
    assert sigma == pytest.approx(RATE_NOISE / math.sqrt(100), rel=0.3)
    np.testing.assert_allclose(bias, BIAS, atol=4 * sigma)


def test_the_mean_sigma_has_a_floor():
    rng_free = [(BIAS, LEVEL)] * 200  # a noiseless gyro: the mean's σ would be zero
    _, sigma = feed(GyroRestCalibration(), rng_free)[-1]
    assert sigma == 1e-4


def test_a_jolt_starts_the_window_again():
    samples = still(80)
    samples[60] = (samples[60][0], (0.8, 0.0, -GRAVITY))  # 0.8 m/s² off the window's first
    out = feed(GyroRestCalibration(), samples)
    assert out[59] is not None
    assert all(r is None for r in out[60:80])  # a new window, under a second old


def test_a_turning_vehicle_gives_nothing():
    samples = [((0.05 * math.sin(0.5 * k), 0.0, 0.0), LEVEL) for k in range(300)]
    assert all(r is None for r in feed(GyroRestCalibration(), samples))


@pytest.mark.parametrize("accel", [(0.0, 0.0, -0.5), (0.0, 0.0, -1.4 * GRAVITY)])
def test_free_fall_or_a_throw_is_not_rest(accel):
    assert all(r is None for r in feed(GyroRestCalibration(), still(100, accel=accel)))


def test_a_bad_sample_is_ignored_without_ending_the_window():
    samples = still(60)
    samples[30] = ((math.nan, 0.0, 0.0), LEVEL)
    cal = GyroRestCalibration()
    out = feed(cal, samples)
    assert out[30] is None and out[-1] is not None  # 59 good frames: 1.18 s
    assert cal.update(BIAS, LEVEL, math.inf) is None


def test_the_window_restarts_after_max_s():
    cal = GyroRestCalibration(min_s=1.0, max_s=2.0)
    out = feed(cal, still(160))
    restart = next(k for k in range(50, 160) if out[k] is None)
    assert 99 <= restart <= 101  # after 2 s (of 20 ms frames summed in floats)
    assert all(r is None for r in out[restart:restart + 48])  # ready again a second later
    assert out[-1] is not None


# ------------------------------------------------ the estimators take it

def test_the_complementary_filter_takes_the_bias():
    est = ComplementaryFilter()
    est.calibrate_gyro(BIAS, 1e-4)
    assert est._estimate(0.0).gyro_bias_b == BIAS


def test_the_attitude_ekf_takes_the_bias_and_its_spread_uncorrelated():
    est = AttitudeEkf()
    for k in range(20):  # correlations between the attitude and the bias build up
        est.update(frame(k * DT, (0.01, 0.0, 0.0)), DT)
    assert np.abs(est._ekf.P[:4, 4:]).max() > 0.0
    est.calibrate_gyro(BIAS, 2e-4)
    assert est.estimate().gyro_bias_b == pytest.approx(BIAS)
    np.testing.assert_allclose(est._ekf.P[4:, 4:], np.eye(3) * 4e-8)
    assert np.abs(est._ekf.P[:4, 4:]).max() == 0.0
    est._realign((1.0, 0.0, 0.0, 0.0))  # a re-alignment starts the bias from the calibration
    assert est.estimate().gyro_bias_b == pytest.approx(BIAS)
    np.testing.assert_allclose(est._ekf.P[4:, 4:], np.eye(3) * 4e-8)


def test_the_navigation_ekf_takes_the_bias_and_its_spread_uncorrelated():
    est = NavEkf()
    est.calibrate_gyro(BIAS, 2e-4)
    assert est.estimate().gyro_bias_b == pytest.approx(BIAS)
    bg = slice(10, 13)
    np.testing.assert_allclose(est._ekf.P[bg, bg], np.eye(3) * 4e-8)
    assert np.abs(np.delete(est._ekf.P[bg, :], np.s_[10:13], axis=1)).max() == 0.0
    est._reset_attitude((1.0, 0.0, 0.0, 0.0), None)
    assert est.estimate().gyro_bias_b == pytest.approx(BIAS)


# ------------------------------------------------ the flight stack calibrates while disarmed

def frame(t, gyro, accel=LEVEL):
    return SensorFrame(t=t, imu=ImuSample(t=t, gyro_b=gyro, accel_b=accel,
                                          mag_b=DEFAULT_MAG_NED))


@pytest.mark.parametrize("estimator", ["complementary", "ekf", "nav"])
def test_a_disarmed_stack_gives_its_estimator_the_bias_at_rest(estimator):
    from companion import registry
    af = load_airframe("quad-650")
    stack = FlightStack(af, estimator=registry.make_estimator(estimator, af))
    for k, (w, f) in enumerate(still(75)):
        out = stack.step(frame(k * DT, w, f), Mode.DISARMED, PilotCommand(), DT)
    np.testing.assert_allclose(out.estimate.gyro_bias_b, BIAS, atol=3e-4)


@pytest.mark.parametrize("on, mode", [(False, Mode.DISARMED), (True, Mode.ALT_HOLD)])
def test_no_calibration_when_off_or_armed(on, mode):
    af = load_airframe("quad-650")
    stack = FlightStack(af, FlightConfig(gyro_rest_calibration=on),
                        estimator=ComplementaryFilter())
    for k, (w, f) in enumerate(still(75)):
        out = stack.step(frame(k * DT, w, f), mode, PilotCommand(), DT)
    # the filter's own integral moves slowly (k/k_i ≈ 10 s): far from the bias after 1.5 s
    assert np.abs(np.subtract(out.estimate.gyro_bias_b, BIAS)).max() > 5e-4


def test_arming_ends_the_window_of_stillness():
    af = load_airframe("quad-650")
    stack = FlightStack(af, estimator=ComplementaryFilter())
    samples = still(80)
    for k, (w, f) in enumerate(samples[:60]):
        stack.step(frame(k * DT, w, f), Mode.DISARMED, PilotCommand(), DT)
    assert stack.gyro_rest.collecting
    stack.step(frame(60 * DT, *samples[60]), Mode.ALT_HOLD, PilotCommand(), DT)
    assert not stack.gyro_rest.collecting  # a disarmed stretch after it starts a new window
