"""The verdict rule (testbed/verdict.py) on synthetic signals: limit cycles in tilt and
altitude are unstable, transients that die away and steady climbs are not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbed.verdict import Thresholds, classify, stability_metrics

T = np.arange(0.0, 8.0, 0.02)
LAST = ("hold", 4.0, 8.0)


def _verdict(tilt, alt, last=LAST, since=0.0):
    m = stability_metrics(T, tilt, alt, last, since)
    return classify({**m, "crashed": False, "passed": True, "failed": []})


def test_quiet_hover_is_ok():
    assert _verdict(np.full(len(T), 0.8), np.zeros(len(T))) == ("ok", [])


def test_a_sustained_tilt_limit_cycle_is_unstable():
    verdict, why = _verdict(8.0 * np.abs(np.sin(2 * math.pi * 2.0 * T)), np.zeros(len(T)))
    assert verdict == "unstable" and "tilt rms" in why[0]


def test_a_return_to_level_still_under_way_at_the_end_is_not():
    tilt = np.where(T < 7.5, 10.0, 10.0 * np.exp(-(T - 7.5) / 0.15))  # held, then levelling
    assert _verdict(tilt, np.zeros(len(T)), last=("level", 7.0, 8.0))[0] == "ok"


def test_an_altitude_limit_cycle_is_unstable_and_a_climb_is_not():
    cycle = 0.5 * np.sin(2 * math.pi * 0.6 * T)
    verdict, why = _verdict(np.full(len(T), 0.8), cycle)
    assert verdict == "unstable" and "altitude oscillation" in why[0]
    climb = -(10.0 - 1.5 * T)  # target fixed, the vehicle climbing at 1.5 m/s: a trend
    assert _verdict(np.full(len(T), 0.8), climb)[0] == "ok"
    # a take-off (the target changed at 6.5 s) settling at the end: not in the window
    takeoff = np.where(T < 6.5, 0.0, -2.0 * np.exp(-(T - 6.5) / 0.4))
    assert _verdict(np.full(len(T), 0.8), takeoff, since=6.5)[0] == "ok"
    # no target at the end (killed): nothing to judge
    gone = np.where(T < 7.0, cycle, np.nan)
    m = stability_metrics(T, np.full(len(T), 0.8), gone, LAST)
    assert math.isnan(m["alt_oscillation_m"])


def test_thresholds_move_the_line():
    cycle = 0.35 * np.sin(2 * math.pi * 0.6 * T)
    m = stability_metrics(T, np.full(len(T), 0.8), cycle, LAST)
    assert m["alt_oscillation_m"] == pytest.approx(0.35 / math.sqrt(2), rel=0.1)
    base = {**m, "crashed": False, "passed": True, "failed": []}
    assert classify(base)[0] == "unstable"
    assert classify(base, Thresholds(unstable_alt_m=0.3))[0] == "ok"
