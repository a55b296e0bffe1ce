"""AHRS passthrough/fusion, the null estimator, and delay compensation."""

import math
from dataclasses import replace

import numpy as np
import pytest

from companion.estimate import Estimate
from companion.estimators import (AhrsFusion, AhrsPassthrough, ComplementaryFilter,
                                  DelayCompensator, Estimator, TruthEstimator, slerp)
from mavhil.geometry import IDENTITY, euler_to_quat, quat_angle, quat_to_euler
from mavhil.measurements import AttitudeSample, ImuSample, SensorFrame

G = 9.80665
MAG = (2.1e-5, 0.07e-5, 4.3e-5)


def frame(t, q=None, omega=(0.0, 0.0, 0.0)):
    att = AttitudeSample(t, q, omega) if q is not None else None
    return SensorFrame(t, ImuSample(t, (0.0, 0.0, 0.0), (0.0, 0.0, -G), MAG), attitude=att)


@pytest.mark.parametrize("cls", [TruthEstimator, AhrsPassthrough])
def test_passthrough_uses_ahrs_and_rejects_bad(cls):
    est = cls()
    assert isinstance(est, Estimator)
    q = euler_to_quat(0.2, -0.1, 1.0)
    e = est.update(frame(0.02, q, (0.1, 0.2, 0.3)), 0.02)
    np.testing.assert_allclose(e.q_wb, q, atol=1e-12)
    assert e.omega_b == (0.1, 0.2, 0.3)
    assert e.health.converged
    for bad in [(math.nan, 0.0, 0.0, 1.0), (2.0, 0.0, 0.0, 0.0)]:
        e = est.update(frame(0.04, bad), 0.02)
        np.testing.assert_allclose(e.q_wb, q, atol=1e-12)
    assert e.health.rejected == 2


def test_passthrough_goes_stale():
    est = AhrsPassthrough(stale_s=0.1)
    est.update(frame(0.02, IDENTITY), 0.02)
    for k in range(2, 10):
        e = est.update(frame(0.02 * k), 0.02)
    assert not e.health.converged


def test_slerp_midpoint_and_ends():
    p, q = euler_to_quat(0, 0, 0), euler_to_quat(0, 0, 1.0)
    assert quat_angle(slerp(p, q, 0.0), p) < 1e-9
    assert quat_angle(slerp(p, q, 1.0), q) < 1e-9
    assert abs(quat_to_euler(slerp(p, q, 0.5))[2] - 0.5) < 1e-9
    # shortest path whatever the sign
    assert abs(quat_to_euler(slerp(p, tuple(-c for c in q), 0.5))[2] - 0.5) < 1e-9


def test_fusion_weights_and_fallback():
    q_ahrs = euler_to_quat(0.0, 0.0, 0.4)
    fused = AhrsFusion(ComplementaryFilter(), weight=0.5)
    e = fused.update(frame(0.02, q_ahrs), 0.02)
    # own filter says identity (level, field north), AHRS says yaw 0.4: half way
    assert abs(quat_to_euler(e.q_wb)[2] - 0.2) < 0.01
    for k in range(2, 30):
        e = fused.update(frame(0.02 * k), 0.02)  # AHRS silent: own estimate only
    assert abs(quat_to_euler(e.q_wb)[2]) < 0.01
    with pytest.raises(ValueError):
        AhrsFusion(ComplementaryFilter(), weight=1.5)


J = (0.0232, 0.0232, 0.0468)


def est_at(t, q=IDENTITY, omega=(0.0, 0.0, 0.0)):
    return Estimate(t=t, q_wb=q, omega_b=omega)


def test_delay_zero_commands_constant_rate():
    dc = DelayCompensator(J, motor_tau=0.0)
    e = dc.predict(est_at(1.0, omega=(0.0, 0.0, 0.5)), 0.1)
    assert e.t == pytest.approx(1.1)
    assert quat_to_euler(e.q_wb)[2] == pytest.approx(0.05, abs=1e-9)
    assert dc.predict(est_at(1.0), 0.0) == est_at(1.0)


def test_delay_pending_commands_closed_form():
    """A roll moment M answering the sample at t_e − L/2 acts for the last L/2 of the window."""
    L, M = 0.1, 0.05
    dc = DelayCompensator(J, motor_tau=0.0, substep=0.0005)
    dc.record(0.0, (0.0, 0.0, 0.0))
    dc.record(1.0 - L / 2, (M, 0.0, 0.0))
    e = dc.predict(est_at(1.0), L)
    alpha = M / J[0]
    t_on = L / 2
    assert e.omega_b[0] == pytest.approx(alpha * t_on, rel=1e-6)
    assert quat_to_euler(e.q_wb)[0] == pytest.approx(0.5 * alpha * t_on ** 2, rel=1e-3)
    # a command already acting at t_e (answered before t_e − L) acts for the whole window
    dc2 = DelayCompensator(J, motor_tau=0.0, substep=0.0005)
    dc2.record(1.0 - 2 * L, (M, 0.0, 0.0))
    e2 = dc2.predict(est_at(1.0), L)
    assert e2.omega_b[0] == pytest.approx(alpha * L, rel=1e-6)


def test_delay_motor_lag_slows_the_response():
    fast = DelayCompensator(J, motor_tau=0.0)
    slow = DelayCompensator(J, motor_tau=0.05)
    for dc in (fast, slow):
        dc.record(0.0, (0.0, 0.0, 0.0))
        dc.record(0.95, (0.0, 0.05, 0.0))
    w_fast = fast.predict(est_at(1.0), 0.1).omega_b[1]
    w_slow = slow.predict(est_at(1.0), 0.1).omega_b[1]
    assert 0.0 < w_slow < w_fast


def test_delay_ignores_nan_and_out_of_order_commands():
    dc = DelayCompensator(J, motor_tau=0.0)
    dc.record(0.5, (math.nan, 0.0, 0.0))
    dc.record(0.9, (0.01, 0.0, 0.0))
    dc.record(0.8, (1.0, 0.0, 0.0))
    e = dc.predict(est_at(1.0), 0.2)
    assert all(math.isfinite(c) for c in e.q_wb + e.omega_b)
    assert e.omega_b[0] == pytest.approx(0.01 / J[0] * 0.1, rel=1e-6)
    with pytest.raises(ValueError):
        DelayCompensator((0.0, 1.0, 1.0))


# ---------------------------------------------------------------- the vertical channel

def test_vertical_prediction_without_commands_is_the_climb_rate():
    from companion.estimators.vertical_delay import VerticalPredictor
    vp = VerticalPredictor(1.25)
    e = vp.predict(replace(est_at(1.0), altitude=5.0, climb_rate=0.4), 0.2, 0.0)
    assert e.altitude == pytest.approx(5.08) and e.climb_rate == 0.4
    assert vp.predict(est_at(1.0), 0.2, 0.0) == est_at(1.0)  # no height: untouched


def test_vertical_pending_thrust_closed_form():
    """A thrust step ΔT answering the sample at t_e − L/2 acts for the last L/2 of the window:
    Δḣ = (ΔT/m) L/2, Δh = ½ (ΔT/m) (L/2)²; one already acting all along adds nothing to the
    acceleration measured at the sample."""
    from companion.estimators.vertical_delay import VerticalPredictor
    m, L, T0, dT = 1.25, 0.2, 12.26, 2.0
    vp = VerticalPredictor(m, motor_tau=0.0, substep=0.0005)
    vp.record(0.0, T0)
    vp.record(1.0 - L / 2, T0 + dT)
    e = vp.predict(replace(est_at(1.0), altitude=5.0, climb_rate=0.0), L, 0.0, T0)
    assert e.climb_rate == pytest.approx(dT / m * L / 2, rel=1e-6)
    assert e.altitude - 5.0 == pytest.approx(0.5 * dT / m * (L / 2) ** 2, rel=1e-3)
    # a mass 20 % off: the hover thrust is not the nominal m g, and it changes nothing
    heavy = VerticalPredictor(m / 1.2, motor_tau=0.0)
    heavy.record(0.0, 1.2 * m * G)
    e = heavy.predict(replace(est_at(1.0), altitude=5.0, climb_rate=0.0), L, 0.0, 1.2 * m * G)
    assert e.altitude == pytest.approx(5.0) and e.climb_rate == pytest.approx(0.0)


def test_climb_acceleration_of_the_specific_force():
    from companion.estimators.vertical_delay import climb_acceleration
    assert climb_acceleration(IDENTITY, (0.0, 0.0, -G)) == pytest.approx(0.0)
    assert climb_acceleration(IDENTITY, (0.0, 0.0, -G - 1.0)) == pytest.approx(1.0)
    q = euler_to_quat(math.radians(30.0), 0.0, 0.4)  # tilted, thrust g/cos 30°: level flight
    assert climb_acceleration(q, (0.0, 0.0, -G / math.cos(math.radians(30.0)))) == \
        pytest.approx(0.0, abs=1e-12)


# ---------------------------------------------------------------- every field carried

def _full_estimate():
    """An Estimate with no field at its default, each field's value distinct (one that a
    field added later must be given too, or the test below names it)."""
    from companion.estimate import EstimatorHealth
    values = {"t": 1.0, "q_wb": euler_to_quat(0.1, -0.2, 0.3), "omega_b": (0.1, 0.2, 0.3),
              "gyro_bias_b": (1e-3, 2e-3, 3e-3), "p_w": (1.0, 2.0, -5.0),
              "v_w": (0.5, -0.5, 0.1), "altitude": 5.0, "climb_rate": -0.1,
              "health": EstimatorHealth(True, 7, 0.5)}
    return Estimate(**values), values


def test_the_estimate_builders_before_the_setpoint_carry_every_other_field():
    """with_height and the delay compensation build their Estimate field by field (cheaper
    than dataclasses.replace before the setpoint): every field they do not predict must come
    through, including one added to Estimate later."""
    from dataclasses import fields
    from companion.estimate import with_height
    est, values = _full_estimate()
    assert {f.name for f in fields(Estimate)} == set(values)  # a new field: give it above
    moved = with_height(est, 7.0, 0.3)
    assert moved == replace(est, altitude=7.0, climb_rate=0.3)
    dc = DelayCompensator((0.02, 0.02, 0.04), motor_tau=0.0)
    ahead = dc.predict(est, 0.04)
    for name in ("gyro_bias_b", "v_w", "climb_rate", "health"):
        assert getattr(ahead, name) == getattr(est, name), name
    assert ahead.t == pytest.approx(1.04)
