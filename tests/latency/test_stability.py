"""The attitude loop over a slow link: stable at 60 ms each way with delay compensation (the
bundled latency-hover flight: hover, a 12° pilot tilt step, back to level, a level hold), and
— what the compensation is for — not without it."""

from __future__ import annotations

import pytest

from testbed.latency import (Thresholds, apply_impairment, classify, flight_metrics,
                                    with_compensation)
from testbed.run import run_scenario
from testbed.scenario import load_scenario
from testbed.score import score


def _fly(latency_ms: float, compensation: bool):
    sc = with_compensation(apply_impairment(load_scenario("latency-hover"), "latency-ms",
                                            latency_ms), compensation)
    result = run_scenario(sc, in_process=True)
    report = score(result)
    metrics = flight_metrics(result, report)
    return result, report, metrics, classify(metrics, Thresholds(), sc.scoring.tilt_band_deg)


def test_stable_at_60_ms_each_way_with_compensation():
    result, report, m, (verdict, why) = _fly(60.0, True)
    assert result.scenario.companion.delay_compensation
    assert m["latency_ms_p50"] == pytest.approx(120.0)
    assert verdict != "unstable", why
    assert not m["crashed"]
    step = report["segments"]["tilt-step"]["tilt"]
    assert step["rise_time_s"] < 0.5  # the pilot's 12° step is followed
    assert step["overshoot_pct"] < 25.0
    assert m["max_tilt_deg"] < 20.0
    assert m["last_rms_deg"] < 2.0  # the level hold is quiet again
    hold = report["segments"]["hold"]["tilt"]
    assert hold["max_deg"] < 5.0


def test_unstable_at_60_ms_each_way_without_compensation():
    """It crashes; the crash detection (companion/modes.py) disarms it at the impact, so it
    then lies level on the ground (before, it bounced on, 80° off the target at the end)."""
    result, _, m, (verdict, why) = _fly(60.0, False)
    assert verdict == "unstable" and why[0] == "crash", why
    assert any(text.startswith("Crash:") for _, _, text in result.log.texts)
