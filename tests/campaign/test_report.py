"""The campaign report (testbed/campaign/report.py) on rows made here."""

from __future__ import annotations

import json
import math

from testbed.campaign.report import failure_kinds, pass_rates, report_text, worst_flights


def _row(i, verdict, *, controller="pid", loss=0.0, failed="", margin=0.0, family="hover"):
    crit = [{"metric": m, "value": 3.0, "limit": "≤ 2", "passed": False}
            for m in filter(None, failed.split(","))]
    return {"flight_id": f"id{i}", "campaign": "c", "family": family, "seed": i % 3,
            "code_version": "v", "verdict": verdict, "passed": verdict == "pass",
            "failed": failed, "criteria": json.dumps(crit), "worst_margin": margin,
            "axes": json.dumps({"controller": controller, "loss": loss}),
            "controller": controller, "loss": loss, "command": f"mavhil fly x --override seed={i}",
            "error": "Boom: the reason" if verdict == "error" else ""}


ROWS = ([_row(i, "pass", loss=0.01 * i) for i in range(10)]
        + [_row(10, "fail", controller="lqr", loss=0.09, failed="a.tilt.rms_deg", margin=-0.5),
           _row(11, "fail", controller="lqr", loss=0.1, failed="a.tilt.rms_deg,b.x.y",
                margin=-math.inf),
           _row(12, "crash", controller="lqr", failed="flight.crashed", margin=-1.0),
           _row(13, "error", controller="lqr", margin=-math.inf, family="upset")])


def test_pass_rates_per_value_and_a_drawn_axis_in_bins():
    by = {x["value"]: x for x in pass_rates(ROWS, "controller")}
    assert (by["pid"]["flights"], by["pid"]["pass_pct"]) == (10, 100.0)
    assert (by["lqr"]["flights"], by["lqr"]["passed"], by["lqr"]["crashed"],
            by["lqr"]["errors"]) == (4, 0, 1, 1)
    bins = pass_rates(ROWS, "loss")
    assert len(bins) == 5 and sum(b["flights"] for b in bins) == 14
    assert bins[0]["value"].startswith("[0, ") and bins[-1]["value"].endswith("]")
    assert bins[-1]["pass_pct"] < 100.0
    seeds = pass_rates(ROWS, "seed")
    assert [s["value"] for s in seeds] == [0, 1, 2]  # a seed is a level, never a bin


def test_the_worst_flights_are_errors_then_crashes_then_the_furthest_off():
    assert [r["flight_id"] for r in worst_flights(ROWS, 3)] == ["id13", "id12", "id11"]
    assert worst_flights(ROWS, 10)[-1]["flight_id"] == "id10"


def test_failure_kinds_count_each_failed_criterion_per_family():
    kinds = failure_kinds(ROWS)
    assert kinds[0] == ("hover", "a.tilt.rms_deg", 2, 13)
    assert ("upset", "error", 1, 1) in kinds


def test_the_text_names_each_worst_flight_s_failures_and_command():
    text = report_text(ROWS, worst=2)
    assert "14 flights, 10 passed (71.4 %), 2 failed, 1 crashed, 1 errors" in text
    assert "ERROR upset" in text and "Boom: the reason" in text
    assert "flight.crashed = 3 (want ≤ 2)" in text and "mavhil fly x --override seed=12" in text


def test_a_results_folder_reports_the_flights_its_campaign_flies_now(tmp_path, capsys):
    """After a scenario of the campaign changes (here a criterion) and the campaign resumes,
    its folder holds the rows of the old flights too; ``mavhil campaign report FOLDER``
    counts the flights the campaign flies now, as ``report SPEC.toml`` does, and says how many
    rows it left out. Rows written here, none flown."""
    from campaign_files import write_campaign
    from testbed.campaign.spec import expand, load_campaign
    from testbed.campaign.table import ResultStore
    from testbed.campaign_cli import choose_flights
    from testbed.cli import main

    def rows_of(spec_path, verdict):
        spec = load_campaign(spec_path)
        flights = choose_flights(spec, expand(spec), None, None)
        return [dict(_row(i, verdict), flight_id=f.flight_id, scenario_hash=f.scenario_hash)
                for i, f in enumerate(flights)]

    folder = tmp_path / "results"
    spec = write_campaign(tmp_path)
    old = rows_of(spec, "fail")
    spec = write_campaign(tmp_path, criteria="[[criteria]]\nmetric = \"tilt.tilt.max_deg\"\n"
                                             "max = 90.0\n")  # the hover's criteria changed
    new = rows_of(spec, "pass")
    assert {r["scenario_hash"] for r in old}.isdisjoint(r["scenario_hash"] for r in new)
    ResultStore(folder).write(old + new)
    (folder / "campaign.json").write_text(json.dumps(
        {"name": "small", "spec": str(spec), "slice": None, "sample": None,
         "flights": len(new)}))
    assert main(["campaign", "report", str(folder)]) == 0
    out = capsys.readouterr().out
    assert f"{len(old)} rows of earlier runs left out" in out
    assert f"{len(new)} flights, {len(new)} passed (100.0 %)" in out
    (folder / "campaign.json").unlink()  # no record of the run: every row counts
    assert main(["campaign", "report", str(folder)]) == 0
    assert f"{len(old) + len(new)} flights, {len(new)} passed" in capsys.readouterr().out
