"""The delay compensators' compiled loops (delay_kernels.py) against their Python loops: equal
to the last bit on random command histories (a full history that has dropped its oldest, one
short of the window, none), with the moment or thrust given or taken from the history, and
with rates small enough for quat_exp's series."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimate import Estimate
from companion.estimators.delay import CommandHistory, DelayCompensator, compiled_delay
from companion.estimators.vertical_delay import VerticalPredictor

pytestmark = pytest.mark.skipif(compiled_delay() is None, reason="numba missing or MAVHIL_JIT=0")

INERTIA = (0.011, 0.013, 0.021)


def histories(rng, n_records, record):
    """``n_records`` commands answering samples 20 ms apart up to t = 1 s."""
    for i in range(n_records):
        record(1.0 - 0.02 * (n_records - 1 - i), rng)


def random_estimate(rng, tiny=False):
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    omega = rng.standard_normal(3) * (1e-12 if tiny else 1.0)
    return Estimate(1.0, tuple(q.tolist()), tuple(omega.tolist()), altitude=rng.normal(2.0),
                    climb_rate=rng.normal(0.0, 0.5))


def both(part, call):
    """``call(part)`` with the compiled loop and with the Python one."""
    compiled = call(part)
    part._compiled = None
    try:
        return compiled, call(part)
    finally:
        part._compiled = compiled_delay()


@pytest.mark.parametrize("n_records", [0, 5, 64, 90])
@pytest.mark.parametrize("given", [False, True])
@pytest.mark.parametrize("tiny", [False, True])
def test_attitude_loop_is_the_python_loop(n_records, given, tiny):
    rng = np.random.default_rng(n_records + 100 * given + 1000 * tiny)
    dc = DelayCompensator(INERTIA, motor_tau=0.03, substep=0.005)
    m = 0.0 if tiny else 0.2
    histories(rng, n_records, lambda t, r: dc.record(t, tuple((r.standard_normal(3) * m).tolist())))
    for _ in range(10):
        est = random_estimate(rng, tiny)
        now = tuple((rng.standard_normal(3) * m).tolist()) if given else None
        latency = float(rng.uniform(0.001, 0.12))
        fast, slow = both(dc, lambda d: d.predict(est, latency, now))
        assert fast == slow


@pytest.mark.parametrize("n_records", [1, 5, 64, 90])
@pytest.mark.parametrize("thrust_now", [None, 11.5, math.nan])
def test_vertical_loop_is_the_python_loop(n_records, thrust_now):
    rng = np.random.default_rng(n_records)
    vp = VerticalPredictor(1.25, motor_tau=0.04, substep=0.005)
    histories(rng, n_records, lambda t, r: vp.record(t, float(r.normal(12.0, 2.0))))
    for _ in range(10):
        est = random_estimate(rng)
        latency = float(rng.uniform(0.001, 0.12))
        a_up = float(rng.normal(0.0, 1.0))
        fast, slow = both(vp, lambda v: v.predict(est, latency, a_up, thrust_now))
        assert fast == slow


def test_history_keeps_the_newest_in_order():
    h = CommandHistory(3, 2)
    for i in range(5):
        h.append(float(i), (i, -i))
    assert len(h) == 3 and h.newest_time == 4.0
    assert h.lists() == ([2.0, 3.0, 4.0], [[2.0, -2.0], [3.0, -3.0], [4.0, -4.0]])
    h.clear()
    assert len(h) == 0 and h.lists() == ([], [])
