"""Parameters: a range for every one (companion/params.py), the PARAM_SET rules on the GCS link
(companion/ground/parameters.py), and a parameter file that is never half written, never half
loaded, and never stops a flight (companion/param_file.py)."""

from __future__ import annotations

import logging
import math
import os
import struct
from pathlib import Path

import pytest
from pymavlink import mavutil

from companion import registry
from companion.assembly import CompanionSpec, build_node
from companion.control.tilt_pd import T_I
from companion.ground.parameters import NOT_SAVED
from companion.param_file import END_LINE, ParamFile, write_atomic
from companion.params import ParamError
from mavhil.airframe import airframe_names, load_airframe
from mavhil.errors import ConfigError
from node_rig import NodeRig

ML = mavutil.mavlink
STACKS = [(af, law) for af in airframe_names()
          for law in (registry.POSE_LAWS if load_airframe(af).tilting else registry.ATTITUDE_LAWS)]
#: per bundled law, the gains of its tilt (roll and pitch) loops: 0 opens the loop
TILT_GAINS = {
    "quaternion": ["TPD_K_PH", "TPD_K_DH"],
    "pid": ["PID_ROLL_KP", "PID_ROLL_KD", "PID_PITCH_KP", "PID_PITCH_KD"],
    "nonlinear": ["NL_K_P_X", "NL_K_P_Y", "NL_K_RATE_X", "NL_K_RATE_Y"],
    "backstepping": ["BS_C_ATT_1", "BS_C_ATT_2", "BS_C_ATT_3", "BS_C_ATT_4"],
    "lqr": ["LQR_Q_ANGLE_X", "LQR_Q_ANGLE_Y", "LQR_R_X", "LQR_R_Y"],
    "trirotor-pid": ["PPID_KP_ATT_X", "PPID_KP_ATT_Y", "PPID_KD_ATT_X", "PPID_KD_ATT_Y"],
}


def _node(airframe="quad-1250", controller="quaternion", **kw):
    return build_node(CompanionSpec(airframe=airframe, controller=controller), None, None,
                      wall=lambda: 0.0, **kw)


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


# ---------------------------------------------------------------- ranges


@pytest.mark.parametrize("airframe, controller", STACKS)
def test_every_parameter_of_every_bundled_stack_has_a_finite_range_holding_its_default(
        airframe, controller):
    params = _node(airframe, controller).params
    assert len(params.names()) > 20
    for name, p in params.params.items():
        assert p.range == "declared", name  # from the field's metadata, not a fallback
        assert math.isfinite(p.lo) and math.isfinite(p.hi) and p.lo < p.hi, name
        assert p.lo <= p.get() <= p.hi, name
        assert p.type == ML.MAV_PARAM_TYPE_REAL32, name
        huge = max(9999.0, 2.0 * p.hi)  # 9999, or past a range scaled to the airframe
        for bad in (huge, -huge, math.nan, math.inf, -math.inf):
            with pytest.raises(ParamError):
                params.set(name, bad)
        assert params.set(name, p.get()) == p.get()  # the default is taken back


@pytest.mark.parametrize("airframe, controller", STACKS)
def test_zero_and_9999_are_refused_for_the_tilt_gains_and_nothing_changes(airframe, controller):
    node = _node(airframe, controller)
    law = node.stack.law
    key = "trirotor-pid" if airframe == "trirotor" and controller == "pid" else controller
    for name in TILT_GAINS[key]:
        before, gains = node.params.get(name), law.gains
        # 9999 is refused unless the airframe's own weight is near it (LQR's R on quad-650 is
        # 366: its range, a 100th to 100×, reaches 36 615)
        huge = max(9999.0, 2.0 * node.params.params[name].hi)
        for bad in (0.0, huge, -before):
            with pytest.raises(ParamError, match="outside"):
                node.params.set(name, bad)
        assert law.gains is gains and node.params.get(name) == before
        # the range is a 20th to 20 times the airframe's tuned gain (a weight: 100th to 100×)
        assert node.params.set(name, 2.0 * before) == pytest.approx(2.0 * before)


def test_ranges_follow_the_airframe_so_each_holds_its_own_tuned_gains():
    small, large = _node("quad-650").params, _node("quad-offboard").params
    k650, kbig = small.get("TPD_K_PH"), large.get("TPD_K_PH")
    assert kbig > 10 * k650
    assert small.params["TPD_K_PH"].hi == pytest.approx(20 * k650)
    with pytest.raises(ParamError):
        small.set("TPD_K_PH", kbig * 2)  # fine on the big quad, 25× the small one's


def test_an_integral_is_bounded_by_its_loops_gain_and_zero_stays_allowed():
    params = _node().params
    # the bundled quaternion law's integral time T_I (issue 16's weak motors)
    assert params.get("TPD_K_IH") == pytest.approx(params.get("TPD_K_PH") / T_I)
    assert params.params["TPD_K_IH"].hi == pytest.approx(10 * params.get("TPD_K_PH"))
    assert params.set("TPD_K_IH", 0.5) == 0.5 and params.set("TPD_K_IH", 0.0) == 0.0
    assert params.params["TPD_I_MAX"].lo == 0.0  # an integrator limit may be 0, never < 0
    with pytest.raises(ParamError):
        params.set("TPD_I_MAX", -0.01)


def test_a_bound_that_came_back_through_float32_is_taken_as_the_bound():
    params = _node().params
    full = params.get("ALT_THR_MAX")  # the airframe's full thrust: the range's top
    assert params.params["ALT_THR_MAX"].hi == full
    back = _f32(full)
    assert back != full
    assert params.set("ALT_THR_MAX", back) == full
    with pytest.raises(ParamError):
        params.set("ALT_THR_MAX", full * 1.001)


def test_a_motor_lag_set_in_flight_retargets_the_lead_and_keeps_the_rotor_speeds():
    """FLT_MOTOR_LAG is read where the lead and the delay compensators were built: a PARAM_SET
    reaches them (it was accepted and read back, and changed nothing), and the lead's speed
    model of the rotors (Ω̂) is not reset by it."""
    node = _node("quad-650")
    stack = node.stack
    stack.lead.start((200.0, 210.0, 220.0, 230.0))
    before = stack.lead.speeds([224.0] * 4, [0.936] * 4, None, 0.02)
    omega = list(stack.lead.omega)
    assert node.params.set("FLT_MOTOR_LAG", 0.04) == pytest.approx(0.04)
    assert stack.config.motor_lag == pytest.approx(0.04)
    assert stack.lead.omega == omega
    assert stack.delay.motor_tau == stack.vertical.motor_tau == pytest.approx(0.04)
    stack.lead.omega = list(omega)
    after = stack.lead.speeds([224.0] * 4, [0.936] * 4, None, 0.02)
    # a faster target lag: a larger lead toward the same speeds
    assert all(abs(a - 224.0) > abs(b - 224.0) for a, b in zip(after, before))
    node.params.set("FLT_MOTOR_LAG", 0.3)  # slower than the motor: no lead, the motor's lag
    assert not stack.lead.active and stack.delay.motor_tau == pytest.approx(0.178)


def test_a_law_whose_set_gains_raises_is_refused_and_keeps_its_gains():
    node = _node(controller="lqr")
    law = node.stack.law
    gains, k = law.gains, law.K.copy()

    def broken(_):
        raise ArithmeticError("no solution")

    law.configure = broken
    with pytest.raises(ParamError, match="refused by its owner"):
        node.params.set("LQR_R_X", 4.0)
    assert law.gains == gains and (law.K == k).all()


# ---------------------------------------------------------------- PARAM_SET on the link


def _values(msgs, name=None):
    return [m for m in msgs if m.get_type() == "PARAM_VALUE" and name in (None, m.param_id)]


def test_a_param_set_of_another_type_is_refused_with_the_value_in_force_and_a_statustext():
    with NodeRig() as rig:
        before = rig.node.params.get("TPD_K_PH")
        for ptype in (ML.MAV_PARAM_TYPE_INT32, ML.MAV_PARAM_TYPE_UINT8, 0):
            mark = len(rig.gcs_msgs)
            rig.gcs.mav.param_set_send(1, 1, b"TPD_K_PH", 0.5, ptype)
            rig.poll_node()
            (echo,) = _values(rig.gcs_msgs[mark:])
            assert echo.param_value == pytest.approx(before)
            assert echo.param_type == ML.MAV_PARAM_TYPE_REAL32
        assert rig.node.stack.law.gains.k_ph == before
        assert rig.node.stats.refused_gcs == 3
        texts = rig.texts()
        assert "PARAM_SET TPD_K_PH: INT32, not REAL32" in texts
        assert len([t for t in texts if t.startswith("PARAM_SET TPD_K_PH")]) <= 3
        mark = len(rig.gcs_msgs)
        rig.gcs.mav.param_set_send(1, 1, b"TPD_K_PH", 0.5, ML.MAV_PARAM_TYPE_REAL32)
        rig.poll_node()
        assert _values(rig.gcs_msgs[mark:])[0].param_value == pytest.approx(0.5)


def test_a_flood_of_refused_param_sets_gets_one_statustext_a_second():
    with NodeRig() as rig:
        for k in range(200):
            rig.gcs.mav.param_set_send(1, 1, b"TPD_K_PH", 1000.0 + k, ML.MAV_PARAM_TYPE_REAL32)
            if k % 50 == 49:
                rig.poll_node()
        rig.poll_node()
        assert rig.node.stats.refused_gcs == 200
        assert len(_values(rig.gcs_msgs, "TPD_K_PH")) == 200  # each one answered
        assert len([t for t in rig.texts() if "TPD_K_PH" in t]) == 1


def test_a_param_set_of_no_such_parameter_gets_a_statustext_and_no_value():
    with NodeRig() as rig:
        rig.gcs.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, ML.MAV_PARAM_TYPE_REAL32)
        rig.poll_node()
        assert not _values(rig.gcs_msgs)
        assert "PARAM_SET: no such parameter" in rig.texts()


# ---------------------------------------------------------------- the file


def _saved(tmp_path, **values) -> Path:
    """A parameter file saved by the companion with ``values`` set (and its last good copy)."""
    path = tmp_path / "params.toml"
    node = _node()
    for name, value in values.items():
        node.params.set(name, value)
    assert ParamFile(path).save(node.params) is None
    return path


def test_a_saved_file_ends_with_its_count_and_has_a_last_good_copy(tmp_path):
    path = _saved(tmp_path, TPD_K_PH=0.5)
    lines = path.read_text().splitlines()
    node = _node()
    assert lines[-1] == END_LINE.format(n=len(node.params.names()))
    assert (tmp_path / "params.toml.bak").read_text() == path.read_text()
    assert ParamFile(path).load(node.params) == []
    assert node.params.get("TPD_K_PH") == 0.5
    assert sorted(os.listdir(tmp_path)) == ["params.toml", "params.toml.bak"]  # no temp files


def test_the_node_saves_each_set_atomically_with_the_end_line_and_a_last_good_copy(tmp_path):
    path = tmp_path / "params.toml"
    with NodeRig(params_path=str(path)) as rig:
        rig.gcs.mav.param_set_send(1, 1, b"TPD_K_PH", 0.5, ML.MAV_PARAM_TYPE_REAL32)
        rig.poll_node()
    text = path.read_text()
    assert "TPD_K_PH = 0.5" in text and text.splitlines()[-1].startswith("# end: ")
    assert (tmp_path / "params.toml.bak").read_text() == text


def test_an_atomic_write_that_fails_leaves_the_old_file_whole(tmp_path, monkeypatch):
    path = tmp_path / "p.toml"
    path.write_text("old\n")
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd)))
    write_atomic(path, "new\n")
    assert path.read_text() == "new\n" and len(synced) == 2  # the file, then its folder

    def full_disk(*_):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(OSError):
        write_atomic(path, "newer but lost\n")
    assert path.read_text() == "new\n"
    assert os.listdir(tmp_path) == ["p.toml"]


def _truncated(path: Path, keep_lines: int) -> None:
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:keep_lines]))


def test_a_truncated_file_that_still_parses_is_not_loaded_and_the_last_good_one_is(
        tmp_path, caplog):
    """The issue's case: a write cut short left 26 of the keys, and the file still parsed."""
    path = _saved(tmp_path, TPD_K_PH=0.5, FS_GCS_TMO_S=8.0)  # the last good copy
    node = _node()
    node.params.set("TPD_K_PH", 0.7)
    node.params.set("FS_GCS_TMO_S", 9.0)
    path.write_text(ParamFile.text(node.params))  # a newer file …
    _truncated(path, 27)  # … cut short: the header and 26 values, which parse
    import tomllib
    assert len(tomllib.loads(path.read_text())) == 26
    with caplog.at_level(logging.WARNING):
        with NodeRig(params_path=str(path)) as rig:
            assert rig.node.params.get("TPD_K_PH") == 0.5  # all of the last good copy …
            assert rig.node.params.get("FS_GCS_TMO_S") == 8.0  # … none of the cut file
            rig.frames(3)  # a ground station is heard: told once
            rig.frames(3)
            assert rig.texts().count("Params file bad: last good copy loaded") == 1
    logged = "\n".join(caplog.messages)
    assert f"{path}: end: no end line" in logged and "params.toml.bak" in logged
    assert not (tmp_path / "params.toml.bad").exists()  # nothing saved: left as it was
    assert len(tomllib.loads(path.read_text())) == 26


BAD_FILES = {
    "binary": (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe", "toml"),
    "not UTF-8": ("TPD_K_PH = 0.5 # caf\xe9\n".encode("latin-1"), "toml"),
    "not TOML": (b"TPD_K_PH: 0.5\n", "toml"),
    "no end line": (b"# mavhil companion parameters\nTPD_K_PH = 0.5\n", "end"),  # ours, cut
    "a wrong count": (b"TPD_K_PH = 0.5\nTPD_K_DH = 0.2\n# end: 3 parameters\n", "end"),
    "a string": (b'TPD_K_PH = "high"\n# end: 1 parameters\n', "TPD_K_PH"),
    "a boolean": (b"TPD_K_PH = true\n# end: 1 parameters\n", "TPD_K_PH"),
    "out of range": (b"TPD_K_PH = 0.0\n# end: 1 parameters\n", "TPD_K_PH"),
    "NaN": (b"TPD_K_PH = nan\n# end: 1 parameters\n", "TPD_K_PH"),
    "an unknown name": (b"TPD_K_PH = 0.5\nPID_ROLL_KP = 1.0\n# end: 2 parameters\n",
                        "PID_ROLL_KP"),
}


@pytest.mark.parametrize("kind", BAD_FILES)
def test_a_bad_file_is_named_with_its_field_and_the_last_good_copy_loaded(tmp_path, kind):
    path = _saved(tmp_path, TPD_K_PH=0.4)
    raw, field = BAD_FILES[kind]
    path.write_bytes(raw)
    node = _node()
    problems = ParamFile(path).load(node.params)
    assert problems[0].startswith(f"{path}: {field}: "), problems
    assert problems[-1] == f"loaded the last good copy {path}.bak"
    assert node.params.get("TPD_K_PH") == 0.4
    assert path.read_bytes() == raw  # untouched until a save …
    file = ParamFile(path)
    file.load(node.params)
    assert file.save(node.params) is None
    assert (tmp_path / "params.toml.bad").read_bytes() == raw  # … moves it aside, kept
    assert ParamFile(path).load(_node().params) == []


@pytest.mark.parametrize("kind", ["no end line", "out of range"])
def test_a_bad_file_without_a_last_good_copy_leaves_every_default(tmp_path, kind):
    path = tmp_path / "params.toml"
    path.write_bytes(BAD_FILES[kind][0].replace(b"0.5", b"0.3"))
    node = _node()
    default = node.params.get("TPD_K_PH")
    problems = ParamFile(path).load(node.params)
    assert problems[-1].endswith("the defaults are in force")
    assert node.params.get("TPD_K_PH") == default  # not the 0.3 of the cut file


def test_a_complete_file_with_fewer_parameters_loads_and_the_rest_keep_their_defaults(
        tmp_path):
    path = tmp_path / "params.toml"
    path.write_text("# by hand\nTPD_K_PH = 0.5\n\n# end: 1 parameters\n")
    node = _node()
    default = node.params.get("FS_GCS_TMO_S")
    assert ParamFile(path).load(node.params) == []
    assert node.params.get("TPD_K_PH") == 0.5 and node.params.get("FS_GCS_TMO_S") == default


@pytest.mark.parametrize("text", ["TPD_K_PH = 0.5\n",  # by hand: no header, no end line
                                  "TPD_K_PH = 0.5\n# end: 1 parameter\n"])  # or the singular
def test_a_file_written_by_hand_needs_no_end_line(tmp_path, text):
    path = tmp_path / "params.toml"
    path.write_text(text)
    node = _node()
    assert ParamFile(path).load(node.params) == []
    assert node.params.get("TPD_K_PH") == 0.5


def test_a_file_mavhil_wrote_without_its_end_line_is_incomplete(tmp_path):
    path = tmp_path / "params.toml"
    path.write_text("# mavhil companion parameters\nTPD_K_PH = 0.5\n")
    problems = ParamFile(path).load(_node().params)
    assert "end: no end line" in problems[0], problems
    path.write_text("TPD_K_PH = 0.5\nTPD_K_DH = 0.1\n# end: 1 parameters\n")  # by hand, wrong N
    assert "says 1 parameters, holds 2" in ParamFile(path).load(_node().params)[0]


def test_a_path_that_can_never_hold_the_file_is_refused_before_the_flight(tmp_path):
    for path, problem in ((tmp_path, "is a directory"),
                          (tmp_path / "gone" / "params.toml", "does not exist")):
        with pytest.raises(ConfigError, match=problem) as err:
            _node(params_path=str(path))
        assert err.value.source == str(path) and err.value.field == "params"


def _set_in_flight(rig, name: bytes, value: float):
    mark = len(rig.gcs_msgs)
    rig.gcs.mav.param_set_send(1, 1, name, value, ML.MAV_PARAM_TYPE_REAL32)
    rig.frame()
    rig.poll_node()
    return _values(rig.gcs_msgs[mark:], name.decode()), rig.texts(mark)


@pytest.mark.parametrize("how", ["folder removed", "a directory at the path"])
def test_an_unwritable_path_in_flight_is_reported_and_the_set_still_takes_effect(
        tmp_path, caplog, how):
    """Before: a valid PARAM_SET with an unwritable --params path killed the companion."""
    folder = tmp_path / "params"
    folder.mkdir()
    path = folder / "params.toml"
    with caplog.at_level(logging.WARNING), NodeRig(params_path=str(path)) as rig:
        rig.converge()
        if how == "folder removed":
            folder.rmdir()
        else:
            path.mkdir()
        echo, texts = _set_in_flight(rig, b"TPD_K_PH", 0.5)
        assert echo[-1].param_value == pytest.approx(0.5)
        assert rig.node.stack.law.gains.k_ph == 0.5  # in force, in memory
        assert NOT_SAVED in texts
        echo, texts = _set_in_flight(rig, b"TPD_K_DH", 0.25)
        assert rig.node.stack.law.gains.k_dh == 0.25
        not_saved = [m for m in caplog.messages if "parameters not saved" in m]
        assert len(not_saved) == 1 and str(path) in not_saved[0]  # logged once
        rig.frames(5)  # the flight goes on
        assert rig.node.stats.frames > 0 and rig.node.last_output is not None
        # writable again: the next set saves everything in force
        if how == "folder removed":
            folder.mkdir()
        else:
            path.rmdir()
        rig.frames(60)
        _set_in_flight(rig, b"FS_GCS_TMO_S", 7.0)
        assert any("saved again" in m for m in caplog.messages)
    text = path.read_text()
    assert "TPD_K_PH = 0.5" in text and "TPD_K_DH = 0.25" in text and "FS_GCS_TMO_S = 7.0" in text


def test_param_sets_that_arrive_together_are_saved_once(tmp_path, monkeypatch):
    saves = []
    real = ParamFile.save
    monkeypatch.setattr(ParamFile, "save", lambda self, t: (saves.append(1), real(self, t))[1])
    with NodeRig(params_path=str(tmp_path / "params.toml")) as rig:
        for k in range(20):
            rig.gcs.mav.param_set_send(1, 1, b"TPD_K_PH", 0.5 + 0.0625 * k,
                                       ML.MAV_PARAM_TYPE_REAL32)
        rig.poll_node(rounds=1)
        rig.poll_node()
    assert 1 <= len(saves) <= 3
    assert "TPD_K_PH = 1.6875" in (tmp_path / "params.toml").read_text()
