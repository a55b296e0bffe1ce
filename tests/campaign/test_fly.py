"""One campaign flight (testbed/campaign/fly.py): its row, the same flight in-process as over
UDP, and the row's command flying it again alone to the same figures."""

from __future__ import annotations

import json
import math
import shlex

import numpy as np
import pytest

from campaign_files import write_campaign
from testbed.campaign.fly import UNSTABLE, flight_row, fly_flight, margin
from testbed.campaign.spec import expand, load_campaign
from testbed.cli import main
from testbed.run import run_scenario
from testbed.scenario import Criterion
from testbed.score import score

WALL_CLOCK = ("flight.wall_s", "flight.realtime_factor", "flight.compute_us_p50",
              "flight.compute_us_p99")


def _envelope_flight(family: str, **axes):
    spec = load_campaign("campaigns/envelope.toml")
    for f in expand(spec):
        if f.family == family and all(f.value(k) == v for k, v in axes.items()):
            return f
    raise AssertionError(f"no {family} flight with {axes}")


def test_a_campaign_flight_is_the_same_in_process_as_over_udp():
    """Why a campaign flies in-process: in lockstep the flight is bit for bit the one the
    programs fly over loopback UDP (a lossy link, drawn per packet, included)."""
    f = _envelope_flight("loss", loss=0.05, controller="pid", airframe="quad-650", seed=1)
    sc = f.scenario()
    a, b = run_scenario(sc, in_process=True), run_scenario(sc, in_process=False)
    assert (a.transport, b.transport) == ("in-process", "udp")
    for name in ("t", "p_w", "q_wb", "omega_b", "motors"):
        np.testing.assert_array_equal(np.asarray(getattr(a.log, name)),
                                      np.asarray(getattr(b.log, name)), err_msg=name)
    assert a.up_lost == b.up_lost > 0 and a.down_lost == b.down_lost
    ra, rb = score(a), score(b)
    assert ra["criteria"] == rb["criteria"] and ra["passed"] == rb["passed"]


def test_the_row_s_command_flies_the_same_flight_alone(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    flight = expand(load_campaign(write_campaign(tmp_path)))[-1]
    row = fly_flight(flight)
    assert row["verdict"] in ("pass", "fail") and not row["error"]
    argv = shlex.split(row["command"])
    assert argv[:2] == ["mavhil", "fly"]
    code = main([*argv[1:], "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == (0 if row["passed"] else 1)
    again = {c["metric"]: c["value"] for c in report["criteria"]}
    assert again == {c["metric"]: c["value"] for c in json.loads(row["criteria"])}
    assert report["flight"]["max_tilt_deg"] == row["flight.max_tilt_deg"]
    assert report["segments"]["tilt"]["tilt"]["rise_time_s"] == row["tilt.tilt.rise_time_s"]


def test_a_row_has_the_axes_every_metric_and_the_verdict(tmp_path):
    flight = [f for f in expand(load_campaign(write_campaign(tmp_path)))
              if f.family == "heavy"][0]
    row = fly_flight(flight)
    assert row["family"] == "heavy" and row["seed"] == 4
    assert row["controller"] == "quaternion" and row["latency_ms"] == 20.0
    assert isinstance(row["mass_scale"], float)
    assert json.loads(row["axes"]) == dict(flight.axes)
    assert row["scenario_hash"] == flight.scenario_hash and row["code_version"]
    assert {"flight.crashed", "flight.max_tilt_deg", "tilt.tilt.settling_time_s",
            "start.altitude.max_error_m"} <= set(row)
    assert not any(k.startswith("flight.") and isinstance(v, (list, dict))
                   for k, v in row.items())


def test_a_flight_that_cannot_run_is_an_error_row_not_an_exception(tmp_path):
    flight = expand(load_campaign(write_campaign(tmp_path)))[0]
    broken = type(flight)(**{**flight.__dict__, "data": {"duration_s": -1.0}})
    row = fly_flight(broken)
    assert row["verdict"] == "error" and "duration_s" in row["error"]
    assert row["worst_margin"] == -math.inf


@pytest.mark.parametrize("criterion, value, passed, expected", [
    (Criterion("a", max=2.0), 1.0, True, 0.5),
    (Criterion("a", max=2.0), 3.0, False, -0.5),
    (Criterion("a", min=4.0), 2.0, False, -0.5),
    (Criterion("a", min=1.0, max=3.0), 2.9, True, pytest.approx(0.1 / 3.0)),
    (Criterion("a", max=2.0), math.nan, False, -math.inf),
    (Criterion("a", max=2.0), None, False, -math.inf),
    (Criterion("a", equals=False), True, False, -1.0),
    (Criterion("a", max=0.0), 0.0, True, 0.0),
])
def test_the_margin_of_a_criterion(criterion, value, passed, expected):
    assert margin({"value": value, "passed": passed, "criterion": criterion}) == expected


def test_a_crash_is_the_verdict_whatever_the_criteria_say(tmp_path):
    flight = expand(load_campaign(write_campaign(tmp_path)))[0]
    report = {"passed": True, "criteria": [], "segments": {},
              "flight": {"crashed": True, "max_tilt_deg": 170.0}}
    row = flight_row(flight, report, (), 0.1)
    assert row["verdict"] == "crash" and row["flight.crashed"] is True


def test_a_failed_check_the_scenario_did_not_write_is_in_the_row(tmp_path):
    # the take-off check score.py adds, and the verdict rule's instability: a flight failed by
    # either said 'fail' with no failed metric (an unstable tilt-steps flight, 03de6023c91a895b)
    flight = expand(load_campaign(write_campaign(tmp_path)))[0]
    crit = Criterion("hover.tilt.rms_deg", max=2.0)
    report = {"passed": False, "verdict": "unstable",
              "verdict_reasons": ["level-2 tilt rms 9.9° > 5°"],
              "criteria": [{"metric": crit.metric, "value": 1.0, "limit": crit.describe(),
                            "passed": True},
                           {"metric": "flight.took_off", "value": False,
                            "limit": "= true (a take-off in the timeline)", "passed": False}],
              "segments": {}, "flight": {"crashed": False}}
    row = flight_row(flight, report, (crit,), 0.1)
    assert row["verdict"] == "fail"
    assert row["failed"] == f"flight.took_off,{UNSTABLE}"
    checks = {c["metric"]: c for c in json.loads(row["criteria"])}
    assert checks[UNSTABLE]["value"] == "level-2 tilt rms 9.9° > 5°"
    assert not checks["flight.took_off"]["passed"] and checks[crit.metric]["passed"]
    assert row["worst_margin"] == -1.0
