"""The rise time the scoring reports (testbed/score.py ``_rise``): 10 → 90 % of the response's
own final value (``_final``), as textbooks and MATLAB's ``stepinfo`` define it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbed.score import _final, _rise

TAU = 0.1
T = np.arange(0.0, 1.5, 0.001)


def first_order(final: float) -> np.ndarray:
    return final * (1.0 - np.exp(-T / TAU))


def test_a_first_order_step_rises_in_tau_ln_9():
    y = first_order(12.0)
    assert _rise(T, y, 0.0, 12.0, _final(T, y, 0.0, T[-1])) == pytest.approx(TAU * math.log(9.0),
                                                                           abs=2e-3)
    assert _rise(T, y, 0.0, 12.0) == pytest.approx(TAU * math.log(9.0), abs=2e-3)


def test_an_offset_final_value_still_rises_at_the_same_speed():
    """Settled 1.5° short of a 12° step (an estimator's bias): the same first-order rise; the
    shortfall is the steady-state error's to score. Against the reference it never got to
    90 % (10.8°), and was "no rise" (NaN)."""
    y = first_order(10.5)
    assert math.isnan(_rise(T, y, 0.0, 12.0))
    assert _rise(T, y, 0.0, 12.0, _final(T, y, 0.0, T[-1])) == pytest.approx(TAU * math.log(9.0),
                                                                           abs=2e-3)


@pytest.mark.parametrize("final", [0.0, 5.0, -3.0])
def test_a_response_that_ends_under_half_the_step_did_not_rise(final):
    y = first_order(final)
    assert math.isnan(_rise(T, y, 0.0, 12.0, _final(T, y, 0.0, T[-1])))


def test_the_final_value_of_a_short_segment_is_its_second_half():
    """0.6 s: the last 0.3 s, not the last 0.5 s (mostly the rise); 1.5 s: the last 0.5 s."""
    t = np.arange(0.0, 0.6, 0.02)
    y = np.where(t >= 0.3, 1.0, 0.0)
    assert _final(t, y, 0.0, 0.6) == pytest.approx(1.0)
    t = np.arange(0.0, 1.5, 0.02)
    y = np.where(t >= 1.0, 2.0, 0.0)
    assert _final(t, y, 0.0, 1.5) == pytest.approx(2.0)
