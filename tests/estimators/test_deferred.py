"""The prior and the deferred corrections (companion/estimators/deferred.py).

An EKF's ``prior(frame, dt)`` is the state its ``update`` predicts first, and leaves the filter
untouched; DeferredCorrection hands the law that prior and runs the update later, so the
filter's own estimates are the same as if it ran first.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest

from companion.estimators import (AttitudeEkf, AttitudeEkfConfig, ComplementaryConfig,
                                  ComplementaryFilter, NavEkf, NavEkfConfig)
from companion.estimators.deferred import DeferredCorrection
from estim_synth import Noise, bench_profile, fly
from mavhil.geometry import quat_angle

FACTORIES = {
    "ekf": lambda tr: AttitudeEkf(AttitudeEkfConfig(q0=tr.q_wb)),
    "nav": lambda tr: NavEkf(NavEkfConfig(q0=tr.q_wb, p0=tr.p_w)),
}


@pytest.fixture(scope="module")
def manoeuvres():
    return fly(12.0, bench_profile, Noise(), seed=4)


def _predicted(est, frame, dt):
    """The filter's state right after its own predict for this frame (a copy predicts)."""
    twin = copy.deepcopy(est)
    imu = frame.imu
    if isinstance(twin, NavEkf):
        twin.predict(imu.gyro_b, imu.accel_b, dt)
        x = twin.x
        return tuple(x[6:10]), tuple(x[0:3]), tuple(x[3:6])
    twin.predict(imu.gyro_b, dt)
    return twin.q_wb, None, None


@pytest.mark.parametrize("name", FACTORIES)
def test_the_prior_is_the_filters_own_prediction_and_changes_nothing(name, manoeuvres):
    frames, truth = manoeuvres
    est = FACTORIES[name](truth[0])
    twin = FACTORIES[name](truth[0])
    for k, frame in enumerate(frames):
        if k % 25 == 7:  # during manoeuvres, GPS fixes included
            q, p, v = _predicted(est, frame, 0.02)
            prior = est.prior(frame, 0.02)
            assert prior.t == frame.t
            assert np.allclose(prior.q_wb, q, rtol=0.0, atol=1e-12)
            if p is not None:
                assert np.allclose(prior.p_w, p, atol=1e-12)
                assert np.allclose(prior.v_w, v, atol=1e-12)
                assert prior.altitude == pytest.approx(-p[2], abs=1e-12)
        a, b = est.update(frame, 0.02), twin.update(frame, 0.02)
        assert a == b  # the prior left the filter as it was, bit for bit


@pytest.mark.parametrize("name", FACTORIES)
def test_a_frame_the_update_refuses_gives_the_estimate_as_it_stands(name, manoeuvres):
    frames, truth = manoeuvres
    est = FACTORIES[name](truth[0])
    for frame in frames[:50]:
        est.update(frame, 0.02)
    now = est.estimate()
    late = frames[10]
    bad_imu = dataclasses.replace(frames[50].imu, gyro_b=(math.nan, 0.0, 0.0))
    for frame, dt in ((late, 0.02), (dataclasses.replace(frames[50], imu=bad_imu), 0.02),
                      (frames[50], 0.0)):
        assert est.prior(frame, dt) == now


def test_the_law_gets_the_prior_and_the_filter_runs_as_if_first(manoeuvres):
    frames, truth = manoeuvres
    alone = FACTORIES["ekf"](truth[0])
    deferred = DeferredCorrection(FACTORIES["ekf"](truth[0]))
    lazy = DeferredCorrection(FACTORIES["ekf"](truth[0]))  # never told to finish
    missed = []
    for frame in frames:
        prior = deferred.estimate(frame, 0.02)
        assert lazy.estimate(frame, 0.02) == prior
        deferred.finish()
        posterior = alone.update(frame, 0.02)
        assert deferred.estimator.estimate() == posterior
        missed.append(math.degrees(quat_angle(prior.q_wb, posterior.q_wb)))
    # what the law misses is one frame's correction: once converged (2 s), hundredths of a
    # degree typically, a few tenths at most in these manoeuvres
    converged = sorted(missed[100:])
    assert 0.0 < converged[len(converged) // 2] < 0.02 and converged[-1] < 0.5


def test_an_estimator_without_a_prior_is_updated_at_once(manoeuvres):
    frames, truth = manoeuvres
    alone = ComplementaryFilter(ComplementaryConfig(q0=truth[0].q_wb))
    deferred = DeferredCorrection(ComplementaryFilter(ComplementaryConfig(q0=truth[0].q_wb)))
    for frame in frames[:100]:
        assert deferred.estimate(frame, 0.02) == alone.update(frame, 0.02)
