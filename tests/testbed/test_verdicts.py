"""Honest verdicts (issue 15, item 8): a flight whose take-off never happened fails, and a
criterion on a metric that does not exist is refused when the scenario loads, not after."""

from __future__ import annotations

import tomllib

import pytest

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from mavhil.errors import ConfigError
from testbed.metrics import FLIGHT_METRICS, SEGMENT_METRICS
from testbed.run import run_scenario
from testbed.scenario import parse_scenario
from testbed.score import score, summary_table

# a take-off asked for before the estimator has converged: the companion refuses to arm
NO_TAKEOFF = """
name = "never-took-off"
duration_s = 1.5
[[timeline]]
t = 0.1
action = "takeoff"
altitude = 1.5
name = "climb"
[[criteria]]
metric = "flight.crashed"
equals = false
"""


def test_a_scenario_whose_take_off_never_happened_fails():
    report = score(run_scenario(parse_scenario(tomllib.loads(NO_TAKEOFF), "t.toml"),
                                in_process=True))
    assert not report["flight"]["took_off"]
    assert report["flight"]["arming_refused"] >= 1
    assert not report["passed"]
    took = [c for c in report["criteria"] if c["metric"] == "flight.took_off"]
    assert took and not took[0]["passed"]
    table = summary_table(report)
    assert table.splitlines()[-1] == "FAILED: never-took-off"
    assert "vehicle said at" in table and "Arming refused" in table  # not only in --json
    head = next(line for line in table.splitlines() if line.startswith("segment"))
    assert "to s tilt settle s" in head  # the headings apart ("to stilt settle s" before)
    # every metric the score computes has a name the criteria may use
    assert set(report["flight"]) <= FLIGHT_METRICS
    for seg in report["segments"].values():
        for signal, metrics in seg.items():
            if isinstance(metrics, dict):
                assert set(metrics) <= SEGMENT_METRICS[signal], signal


@pytest.mark.parametrize("metric, said", [
    ("flight.crashd", "no flight metric 'crashd' (did you mean 'crashed'?)"),
    ("climb.tilts.rms_deg", "no signal 'tilts' (did you mean 'tilt'?)"),
    ("climb.altitude.settle_time_s", "did you mean 'settling_time_s'?"),
])
def test_a_criterion_on_a_metric_that_does_not_exist_is_refused_on_load(metric, said):
    text = NO_TAKEOFF.replace('metric = "flight.crashed"', f'metric = "{metric}"')
    with pytest.raises(ConfigError) as e:
        parse_scenario(tomllib.loads(text), "t.toml")
    assert e.value.field == "criteria[0].metric"
    assert said in e.value.problem
