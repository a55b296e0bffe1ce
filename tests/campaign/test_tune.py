"""``mavhil tune`` (testbed/tune.py): the cost of a flight, the search over a law's gains,
and the parameter file it writes, which ``mavhil companion --params`` and ``mavhil up
--params`` load."""

from __future__ import annotations

import argparse
import json
import math

import pytest

from companion.assembly import CompanionSpec, build_node
from mavhil.errors import ConfigError
from testbed.cli import main
from testbed.scenario import Criterion
from testbed.tune import CAP, FAIL_PENALTY, flight_cost, params_text, setup, tune
from testbed.up import child_commands, params_flags

CRITERIA = (Criterion("a.tilt.settling_time_s", max=2.0), Criterion("flight.crashed",
                                                                    equals=False),
            Criterion("b.x.y", min=4.0))


def _row(a, crashed=False, b=8.0, verdict=None):
    checks = [{"metric": "a.tilt.settling_time_s", "value": a,
               "passed": a is not None and a <= 2.0},
              {"metric": "flight.crashed", "value": crashed, "passed": not crashed},
              {"metric": "b.x.y", "value": b, "passed": b >= 4.0}]
    ok = all(c["passed"] for c in checks)
    return {"verdict": verdict or ("pass" if ok else "fail"), "criteria": json.dumps(checks)}


def test_the_cost_of_a_flight_is_its_mean_use_of_the_limits_plus_the_failures():
    assert flight_cost(_row(1.0), CRITERIA) == pytest.approx((0.5 + 0.0 + 0.5) / 3)
    assert flight_cost(_row(3.0), CRITERIA) == pytest.approx((1.5 + 0 + 0.5) / 3 + FAIL_PENALTY)
    assert flight_cost(_row(None, crashed=True), CRITERIA) == pytest.approx(
        (CAP + CAP + 0.5) / 3 + 2 * FAIL_PENALTY)
    assert flight_cost(_row(1.0, b=2.0), CRITERIA) == pytest.approx(
        (0.5 + 0 + 2.0) / 3 + FAIL_PENALTY)
    assert flight_cost({"verdict": "error", "criteria": "[]"}, CRITERIA) > CAP


def test_a_failed_check_the_scenario_did_not_write_is_a_failure_not_a_criterion():
    # the campaign row's take-off check and the verdict rule's (testbed/campaign/fly.py): a
    # KeyError stopped mavhil tune on the first row that had them
    row = _row(1.0)
    checks = json.loads(row["criteria"]) + [
        {"metric": "flight.took_off", "value": True, "passed": True},
        {"metric": "verdict.unstable", "value": "hold tilt rms 9.9° > 5°", "passed": False}]
    row = {"verdict": "fail", "criteria": json.dumps(checks)}
    assert flight_cost(row, CRITERIA) == pytest.approx((0.5 + 0.0 + 0.5) / 3 + FAIL_PENALTY)


def test_the_gains_searched_by_default_are_the_law_s_nonzero_gains_not_its_limits():
    s = setup("altitude-step", "pid")
    assert set(s.gains) >= {"PID_ROLL_KP", "PID_ROLL_KI", "PID_ROLL_KD", "PID_YAW_KD"}
    assert not any(w in n for n in s.gains for w in ("I_MAX", "I_RNG", "CUTOFF"))
    assert s.mass_scales == (0.85, 1.15) and s.seeds == (0, 1, 2, 3, 4)
    chosen = setup("altitude-step", "pid", patterns="PID_ROLL_K?", seeds=(0,))
    assert chosen.gains == ("PID_ROLL_KP", "PID_ROLL_KI", "PID_ROLL_KD")
    flights = chosen.flights(chosen.start)
    assert len(flights) == 2
    sc = flights[1].scenario()
    assert sc.vehicle.mass_scale == 1.15 and sc.companion.controller == "pid"
    assert dict(sc.companion.params)["PID_ROLL_KD"] == chosen.start[2]
    assert dict(sc.companion.params)["ALT_V_UP"] == 3.5  # the scenario's own kept
    for patterns, field in (("PID_NOPE", "gains"), ("PID_D_CUTOFF_HZ", "gains")):
        with pytest.raises(ConfigError) as err:
            setup("altitude-step", "pid", patterns=patterns)
        assert err.value.source == "--gains"


def _fake_fly(best: dict):
    """Flies nothing: each of a flight's criteria with a limit uses (0.3 + d) of it, d the
    squared log-distance of the flight's gains from ``best`` (a minimum to find)."""
    def fly(flights):
        rows = []
        for f in flights:
            gains = dict(f.axes)
            d = sum(math.log(gains[k] / v) ** 2 for k, v in best.items())
            checks = []
            for c in f.scenario().criteria:
                value = False if c.equals is not None else c.max * (0.3 + d)
                checks.append({"metric": c.metric, "value": value, "passed": c.check(value)})
            ok = all(ch["passed"] for ch in checks)
            rows.append({"verdict": "pass" if ok else "fail", "criteria": json.dumps(checks)})
        return rows
    return fly


def test_the_search_finds_lower_cost_gains_than_the_bundled_ones(tmp_path):
    s = setup("altitude-step", "pid", patterns="PID_ROLL_KP,PID_ROLL_KD", seeds=(0,))
    best = {"PID_ROLL_KP": s.start[0] * 1.5, "PID_ROLL_KD": s.start[1] * 0.8}
    result = tune(s, _fake_fly(best), max_evaluations=40)
    assert result.bundled.values == s.start
    assert result.best.cost < result.bundled.cost
    assert len(result.history) <= 40
    found = dict(zip(s.gains, result.best.values))
    assert found["PID_ROLL_KP"] == pytest.approx(best["PID_ROLL_KP"], rel=0.15)
    assert found["PID_ROLL_KD"] == pytest.approx(best["PID_ROLL_KD"], rel=0.15)
    text = params_text(result, "mavhil tune altitude-step --controller pid")
    path = tmp_path / "tuned.params.toml"
    path.write_text(text)
    node = build_node(CompanionSpec(airframe="quad-650", controller="pid"), None, None,
                      params_path=str(path))
    assert node.params.get("PID_ROLL_KP") == pytest.approx(found["PID_ROLL_KP"], rel=1e-6)
    args = argparse.Namespace(airframe="quad-650", controller="pid", estimator=None,
                              output="motors", params=str(path), latency_ms=20.0, loss=0.0,
                              baud=0, seed=0, vehicle_port=14540, gcs_port=14551,
                              gcs_extra_port=14550, sitl_arg=[])
    assert child_commands(args, None)["companion"][-2:] == ["--params", str(path.resolve())]


def test_up_refuses_a_parameter_file_the_companion_would_refuse(tmp_path):
    path = tmp_path / "bad.params.toml"
    path.write_text("PID_ROLL_KP = 0.05\nTPD_K_PH = 1.0\n# end: 2 parameters\n")
    args = argparse.Namespace(airframe="quad-650", controller="pid", estimator=None,
                              output="motors", params=str(path))
    with pytest.raises(ConfigError) as err:
        params_flags(args)
    assert err.value.source == str(path) and err.value.field == "TPD_K_PH"


def test_tune_flies_its_cost_campaigns_on_a_cluster_and_writes_the_file(tmp_path, capsys):
    out = tmp_path / "pi4.params.toml"
    code = main(["tune", "pi4-recovery", "--controller", "quaternion", "--gains", "TPD_K_PH",
                 "--seeds", "1", "--mass-error", "0.1", "--max-evaluations", "2",
                 "--workers", "1", "--out", str(out), "--json"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code in (0, 1) and result["evaluations"] == 2 and result["flights"] == 2
    assert result["cost"] <= result["bundled_cost"]
    text = out.read_text()
    assert "bundled gains: cost" in text and "TPD_K_PH = " in text
    node = build_node(CompanionSpec(airframe="quad-1250"), None, None, params_path=str(out))
    assert node.params.get("TPD_K_PH") == pytest.approx(result["gains"]["TPD_K_PH"])
