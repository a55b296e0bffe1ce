"""Scripted flights: scenario files, determinism over UDP and in-process, the bundled set,
and the shape of ``mavhil fly --json``."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from mavhil.errors import ConfigError
from testbed.run import run_scenario
from testbed.scenario import (bundled_scenarios, load_scenario, parse_scenario,
                                     scenario_path)
from testbed.score import score, to_jsonable

BASE = """
duration_s = 1.0
[initial]
position = [0, 0, -5]
mode = "ALT_HOLD"
pilot = [0, 0, 0.5, 0]
"""


def _parse(extra: str) -> object:
    return parse_scenario(tomllib.loads(BASE + extra), "test.toml")


@pytest.mark.parametrize("extra, field", [
    ("[vehicle]\nmass_scale = -1\n", "vehicle.mass_scale"),
    ("[vehicle]\nmotor_gains = [1, 1]\n", "vehicle.motor_gains"),
    ("[vehicle]\nairframe = \"no-such-frame\"\n", "vehicle.airframe"),
    ("[companion]\ncontroller = \"magic\"\n", "companion.controller"),
    ("[link.up]\nloss = 1.5\n", "link.up.loss"),
    ("[link]\nlatency = 20\n", "link.latency"),
    ("[wind]\nkind = \"gust\"\ntau = 0\n", "wind.tau"),
    ("[[disturbance]]\nstart = 1.0\n", "disturbance[0].duration"),
    ("[[timeline]]\nt = 0.5\naction = \"fly\"\n", "timeline[0].action"),
    ("[[timeline]]\nt = 0.5\naction = \"pilot\"\nx = 2.0\n", "timeline[0].x"),
    ("[[timeline]]\nt = 5.0\naction = \"arm\"\n", "timeline[0].t"),
    ("[[timeline]]\nt = 0.5\naction = \"mode\"\n", "timeline[0].mode"),
    ("[[timeline]]\nt = 0.5\naction = \"arm\"\n[[timeline]]\nt = 0.2\naction = \"arm\"\n",
     "timeline[1].t"),
    ("[[criteria]]\nmetric = \"nowhere.tilt.rms_deg\"\nmax = 1\n", "criteria[0].metric"),
    ("[[criteria]]\nmetric = \"flight.crashed\"\n", "criteria[0].max"),
    ("surprise = 1\n", "initial.surprise"),  # after [initial]: in that table
    ("[gcs]\nheartbeat_jitter_ms = -1\n", "gcs.heartbeat_jitter_ms"),
    ("[gcs]\nsticks = false\n[[timeline]]\nt = 0.5\naction = \"pilot\"\nz = 0.5\n",
     "timeline[0].action"),
])
def test_a_bad_scenario_names_the_file_and_field(extra, field):
    with pytest.raises(ConfigError) as err:
        _parse(extra)
    assert err.value.source == "test.toml"
    assert err.value.field == field, str(err.value)


def test_missing_duration_and_missing_file_are_named(tmp_path):
    with pytest.raises(ConfigError) as err:
        parse_scenario({}, "x.toml")
    assert err.value.field == "duration_s"
    with pytest.raises(ConfigError) as err:
        load_scenario(tmp_path / "absent.toml")
    assert "absent.toml" in err.value.source


def test_a_binary_file_or_a_directory_as_scenario_is_named(tmp_path):
    (tmp_path / "image.toml").write_bytes(b"\x89PNG\r\n\x1a\n\xff")
    (tmp_path / "folder.toml").mkdir()
    for name, field in (("image.toml", "toml"), ("folder.toml", "scenario")):
        with pytest.raises(ConfigError) as err:
            load_scenario(tmp_path / name)
        assert err.value.source == str(tmp_path / name) and err.value.field == field


def test_link_directions_inherit_and_override():
    sc = _parse("[link]\nlatency_ms = 20\nloss = 0.1\n[link.down]\nlatency_ms = 5\n")
    assert sc.link.up.latency_ms == 20 and sc.link.up.loss == 0.1
    assert sc.link.down.latency_ms == 5 and sc.link.down.loss == 0.1


def test_unknown_companion_parameter_is_named():
    sc = _parse("[companion.params]\nNOT_A_PARAM = 1.0\n")
    with pytest.raises(ConfigError) as err:
        run_scenario(sc, in_process=True)
    assert err.value.field == "companion.params.NOT_A_PARAM"


@pytest.mark.parametrize("value", ["0.0", "9999.0"])
def test_a_companion_parameter_out_of_its_range_is_named_before_the_flight(value):
    sc = _parse(f"[companion.params]\nTPD_K_PH = {value}\n")
    with pytest.raises(ConfigError, match="outside") as err:
        run_scenario(sc, in_process=True)
    assert err.value.field == "companion.params.TPD_K_PH"


SHORT = """
duration_s = 2.0
seed = 7
[vehicle]
airframe = "quad-1250"
[link]
latency_ms = 20
jitter_ms = 4
loss = 0.05
[wind]
kind = "gust"
mean = [1.0, 0.0, 0.0]
sigma = 0.5
tau = 0.5
[[disturbance]]
start = 0.8
duration = 0.1
torque_b = [0.05, 0, 0]
[initial]
position = [0, 0, -5]
tilt_deg = 20
tilt_axis = [1, 0, 0]
mode = "ALT_HOLD"
pilot = [0, 0, 0.5, 0]
[[timeline]]
t = 0.6
action = "pilot"
x = 0.2
[[timeline]]
t = 1.0
action = "attitude"
roll_deg = 5
[[timeline]]
t = 1.5
action = "kill"
"""


def test_udp_and_in_process_fly_the_same_truth():
    sc = parse_scenario(tomllib.loads(SHORT), "short.toml")
    a = run_scenario(sc, in_process=True)
    b = run_scenario(sc, in_process=False)
    assert a.transport == "in-process" and b.transport == "udp"
    assert len(a.log.t) == len(b.log.t) == 100
    for name in ("t", "p_w", "v_w", "q_wb", "omega_b", "motors"):
        np.testing.assert_allclose(np.asarray(getattr(a.log, name)),
                                   np.asarray(getattr(b.log, name)), rtol=0, atol=1e-9,
                                   err_msg=name)
    assert a.latencies == b.latencies
    assert a.up_lost == b.up_lost > 0  # the 5 % loss did happen, identically
    assert a.down_lost == b.down_lost
    # what the ground station saw, at the same plant times
    for name in ("texts", "acks", "modes", "targets"):
        assert getattr(a.log, name) == getattr(b.log, name), name
    assert a.setpoints == b.setpoints and b.lockstep_timeouts == 0
    # the kill at 1.5 s cut the motors in both
    assert a.log.motors[-1] == (0.0,) * 4
    assert [x[1] for x in a.log.fired] == [x[1] for x in b.log.fired]


def test_attitude_target_from_the_gcs_is_flown_and_nan_is_refused():
    sc = parse_scenario(tomllib.loads(BASE.replace("1.0", "2.0") + """
[link]
latency_ms = 20
[[timeline]]
t = 0.2
action = "attitude"
roll_deg = 10
name = "roll"
"""), "att.toml")
    rep = score(run_scenario(sc, in_process=True))
    seg = rep["segments"]["roll"]["tilt"]
    assert seg["target_deg"] == pytest.approx(10.0, abs=1e-6)
    assert seg["settling_time_s"] < 1.0 and seg["steady_state_deg"] < 1.0


@pytest.mark.parametrize("name", bundled_scenarios())
def test_every_bundled_scenario_meets_its_criteria_in_process(name):
    rep = score(run_scenario(load_scenario(name), in_process=True))
    failed = [c for c in rep["criteria"] if not c["passed"]]
    assert rep["passed"], failed


def test_fly_json_shape(capsys):
    from testbed.cli import main
    code = main(["fly", "pi4-recovery", "--in-process", "--json"])
    out = capsys.readouterr().out.strip().splitlines()
    rep = json.loads(out[-1])
    assert code == (0 if rep["passed"] else 1)
    assert rep["passed"] is True
    assert set(rep) >= {"scenario", "transport", "passed", "criteria", "flight", "segments"}
    f = rep["flight"]
    for key in ("crashed", "max_tilt_deg", "latency_ms_p50", "latency_ms_p99", "latency_ms_max",
                "frames_lost", "compute_us_p50", "compute_us_p99"):
        assert key in f
    assert f["latency_ms_p50"] == pytest.approx(40.0, abs=1.0)  # 20 ms each way + a frame
    tilt = rep["segments"]["start"]["tilt"]
    for key in ("settling_time_s", "rms_deg", "max_deg", "steady_state_deg", "max_tilt_deg"):
        assert key in tilt
    for c in rep["criteria"]:
        assert set(c) == {"metric", "value", "limit", "passed"}


def test_fly_list_names_the_bundled_scenarios(capsys):
    from testbed.cli import main
    assert main(["fly", "--list"]) == 0
    out = capsys.readouterr().out
    for name in bundled_scenarios():
        assert name in out
    assert scenario_path("pi4-recovery").exists()
    assert main(["fly", "--list", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert sorted(listed) == bundled_scenarios()
    pi4 = listed["pi4-recovery"]
    assert pi4["estimator"] == "ahrs" and pi4["duration_s"] > 0


def test_to_jsonable_turns_nan_into_null():
    assert json.dumps(to_jsonable({"a": math.nan, "b": (1.0, np.float64(2.0))})) == \
        '{"a": null, "b": [1.0, 2.0]}'


def _spy(monkeypatch, name):
    from testbed import run as run_mod
    made = []
    real = getattr(run_mod, name)

    def spy(*args, **kwargs):
        made.append(real(*args, **kwargs))
        return made[-1]
    monkeypatch.setattr(run_mod, name, spy)
    return made


def test_the_lockstep_companion_child_is_ended_even_on_failure(monkeypatch):
    from testbed import run as run_mod
    made = _spy(monkeypatch, "CompanionChild")
    sc = parse_scenario(tomllib.loads(SHORT), "short.toml")
    r = run_scenario(sc)
    assert len(r.log.t) == 100 and r.setpoints > 0 and r.compute_us
    assert r.lockstep_timeouts == 0
    assert not made[-1].proc.is_alive()
    monkeypatch.setattr(run_mod.ScriptedGcs, "turn", lambda *a: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        run_scenario(sc)
    assert not made[-1].proc.is_alive()
    # it saw the parent go (the end of its control pipe) and left by itself: not killed
    # after close()'s 5 s wait, as it was while it held a copy of the parent's pipe end
    assert made[-1].proc.exitcode == 0


def test_a_companion_child_that_fails_is_reported_with_its_traceback(monkeypatch):
    import multiprocessing

    from testbed import run as run_mod
    sc = parse_scenario(tomllib.loads(SHORT), "short.toml")
    from testbed import pipeline

    def broken(*args, **kwargs):
        raise RuntimeError("no-such-law")
    monkeypatch.setattr(pipeline, "build_node", broken)  # the forked child's
    with pytest.raises(run_mod.FlightError, match="no-such-law"):
        run_scenario(sc)
    assert multiprocessing.active_children() == []


def test_a_real_time_companion_process_flies_and_is_ended_even_on_failure(monkeypatch):
    from testbed import run as run_mod
    made = _spy(monkeypatch, "CompanionChild")
    sc = parse_scenario(tomllib.loads(SHORT), "short.toml")
    r = run_scenario(sc, clock="realtime")
    assert len(r.log.t) >= 100 and r.setpoints > 0 and r.compute_us and r.arrival_latencies
    assert not made[-1].proc.is_alive()
    monkeypatch.setattr(run_mod.ScriptedGcs, "turn", lambda *a: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        run_scenario(sc, clock="realtime")
    assert not made[-1].proc.is_alive() and made[-1].proc.exitcode == 0
    with pytest.raises(ValueError):
        run_scenario(sc, in_process=True, clock="realtime")


# ------------------------------------------ the 1.25 kg quad's published PID gains, end to end


def _published(edit=lambda text: text):
    text = edit(scenario_path("quad-1250-published-pid").read_text())
    return parse_scenario(tomllib.loads(text), "quad-1250-published-pid.toml")


def test_the_published_pid_gains_fly_over_udp_the_same_flight_as_in_process():
    sc = _published()
    a, b = run_scenario(sc, in_process=True), run_scenario(sc)
    assert b.transport == "udp" and a.log.q_wb == b.log.q_wb
    rep = score(b)
    assert rep["passed"], rep["criteria"]
    assert rep["segments"]["level"]["tilt"]["settling_time_s"] < 2.5


@pytest.mark.parametrize("edit", [
    pytest.param(lambda t: t.replace("motor_tau = 0.001\n", ""), id="the airframe's 50 ms motors"),
    pytest.param(lambda t: t.replace("rate = 1000.0", "rate = 50.0"), id="the 50 Hz radio"),
])
def test_the_published_pid_gains_diverge_outside_the_papers_conditions(edit):
    # K_d / K_p = 12.5 ms: a 50 ms motor lag, or a 20 ms hold, is more than the loop can take
    sc = _published(edit)
    f = score(run_scenario(sc, in_process=True))["flight"]
    assert f["crashed"] or f["max_tilt_deg"] > 30.0


def test_plot_draws_a_trajectory_flight_with_its_reference(tmp_path):
    pytest.importorskip("matplotlib")
    from testbed.fly_cli import plot
    text = scenario_path("trirotor-ellipse").read_text().replace("duration_s = 42.0",
                                                                 "duration_s = 3.0")
    result = run_scenario(parse_scenario(tomllib.loads(text), "ellipse.toml"), in_process=True)
    out = tmp_path / "ellipse.png"
    plot(result, str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
    import matplotlib.pyplot as plt
    assert not plt.get_fignums()  # the figure was closed
