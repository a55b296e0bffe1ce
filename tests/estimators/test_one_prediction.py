"""One prediction per frame: the attitude EKF's prior and its update share the transition.

The law flies on ``prior(frame, dt)`` and the update runs after the setpoint
(companion/estimators/deferred.py); both need ``f(x, ω, dt)`` and its Jacobian for the same
state, gyro and dt, so the filter computes it once (issue 17: ``prior()`` re-implemented the
transition and ``update()`` predicted again). The prior is then exactly the state the update
predicts, bit for bit."""

from __future__ import annotations

import copy

import pytest

from companion.estimators import AttitudeEkf, AttitudeEkfConfig
from companion.estimators import ekf_attitude
from estim_synth import Noise, bench_profile, fly


@pytest.fixture(scope="module")
def manoeuvres():
    return fly(6.0, bench_profile, Noise(), seed=4)


def test_prior_and_update_compute_the_transition_once_per_frame(manoeuvres, monkeypatch):
    frames, truth = manoeuvres
    est = AttitudeEkf(AttitudeEkfConfig(q0=truth[0].q_wb))
    calls = []
    inner = ekf_attitude.quat_exp  # exp((ω − b) dt): the prediction's rotation
    monkeypatch.setattr(ekf_attitude, "quat_exp", lambda rv: calls.append(1) or inner(rv))
    for frame in frames:
        est.prior(frame, 0.02)
        est.update(frame, 0.02)
    tilt_aids = sum(1 for frame in frames if frame.gps is not None)  # update_tilt's own exp
    assert len(frames) <= len(calls) <= len(frames) + tilt_aids


def test_the_prior_is_the_predicted_state_bit_for_bit(manoeuvres):
    frames, truth = manoeuvres
    est = AttitudeEkf(AttitudeEkfConfig(q0=truth[0].q_wb))
    for k, frame in enumerate(frames):
        prior = est.prior(frame, 0.02)
        twin = copy.deepcopy(est)
        twin.predict(frame.imu.gyro_b, 0.02)
        assert prior.q_wb == twin.q_wb
        assert prior.omega_b == twin.estimate().omega_b
        est.update(frame, 0.02)


def test_an_update_without_its_prior_predicts_as_before(manoeuvres):
    """The update alone (no prior first, a changed dt) computes its own transition."""
    frames, truth = manoeuvres
    with_prior = AttitudeEkf(AttitudeEkfConfig(q0=truth[0].q_wb))
    alone = AttitudeEkf(AttitudeEkfConfig(q0=truth[0].q_wb))
    for k, frame in enumerate(frames):
        dt = 0.02 if k % 7 else 0.021
        with_prior.prior(frame, 0.02)  # a prior for another dt every 7th frame: not reused
        assert with_prior.update(frame, dt) == alone.update(frame, dt)
