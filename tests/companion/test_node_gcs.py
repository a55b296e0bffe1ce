"""The companion node over real UDP (127.0.0.1, ephemeral ports): the plant endpoint in lockstep on
one side, a pymavlink ground station on the other (tests/companion/node_rig.py).

Arming refusals, emergency stop, the failsafes, the PARAM protocol, refused GCS input, and the
``--output attitude`` path. The node's clock is the plant clock, so no test sleeps.
"""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

from mavhil.contract import CUSTOM_MODE
from node_rig import Mode, ModeConfig, NodeRig, tilt_deg

ML = mavutil.mavlink
ARM = ML.MAV_CMD_COMPONENT_ARM_DISARM
ARMED = ML.MAV_MODE_FLAG_SAFETY_ARMED


@pytest.fixture
def rig():
    r = NodeRig()
    yield r
    r.close()


def _hil(rig, since=0):
    return [m for _, m in rig.setpoints[since:] if m.get_type() == "HIL_ACTUATOR_CONTROLS"]


# ---------------------------------------------------------------- the loop itself


def test_each_frame_is_answered_with_its_time_usec(rig):
    rig.frames(30)
    hil = _hil(rig)
    assert len(hil) == 30
    assert rig.node.stats.frames == 30 and rig.node.stats.setpoints == 30
    # the plant measures sample → applied from the time_usec the setpoint carries:
    # exactly the radio's 20 ms each way
    lat = rig.ep.stats.latencies
    assert len(lat) >= 29 and all(abs(x - 0.04) < 1e-6 for x in lat)  # the last in flight
    # disarmed: the setpoints are zero and say so
    assert all(not m.mode & ARMED and not any(m.controls[:4]) for m in hil)


def test_the_node_polls_either_side_of_when_the_next_frame_is_due(rig):
    """Real time, ``--spin-ms``: a frame arrives one frame interval after the last one; the
    node polls rather than sleeps within spin_s of that (mavhil/link/wait.py)."""
    node = rig.node
    node.spin_s = 1e-3
    assert node.spin_window() == (None, None)  # no interval seen yet
    rig.frames(3)
    arrived = _hil(rig)[-1].time_usec * 1e-6 + 0.02  # sampled, then 20 ms of radio
    lo, hi = node.spin_window()
    assert lo == pytest.approx(arrived + 0.02 - 1e-3, abs=1e-9)
    assert hi == pytest.approx(arrived + 0.02 + 1e-3, abs=1e-9)
    node.spin_s = 0.0
    assert node.spin_window() == (None, None)


def test_the_setpoint_goes_before_the_estimators_corrections_and_they_are_made():
    """The EKF's measurement update waits until the frame's setpoint has gone (the law flew
    on its prior), and is done before the frame ends."""
    with NodeRig(estimator="ekf") as rig:
        rig.frames(10)
        stats = rig.node.stats
        assert len(stats.answer_us) == len(stats.compute_us) == 10
        assert all(a < c for a, c in zip(stats.answer_us, stats.compute_us))
        last = _hil(rig)[-1].time_usec * 1e-6
        assert rig.node.stack.estimator.estimate().t == pytest.approx(last)  # updated


# ---------------------------------------------------------------- arming


def test_arming_before_any_frame_is_refused_estimator_not_converged(rig):
    ack = rig.command(ARM, 1)
    assert ack is not None and ack.result == ML.MAV_RESULT_TEMPORARILY_REJECTED  # it will converge
    assert any("Arming refused: estimator not converged" in t for t in rig.texts())
    assert rig.node.supervisor.mode == Mode.DISARMED


def test_arming_with_throttle_up_is_refused_then_accepted_with_it_low(rig):
    rig.converge()
    rig.pilot = (0, 0, 500, 0)  # half throttle
    rig.frame()
    mark = len(rig.gcs_msgs)
    ack = rig.command(ARM, 1)
    assert ack.result == ML.MAV_RESULT_TEMPORARILY_REJECTED
    assert any("throttle not low" in t for t in rig.texts(mark))
    assert rig.node.supervisor.mode == Mode.DISARMED
    rig.pilot = (0, 0, 0, 0)
    rig.frame()
    ack = rig.command(ARM, 1)
    assert ack.result == ML.MAV_RESULT_ACCEPTED
    assert rig.node.supervisor.armed
    rig.frames(55)  # one heartbeat period
    assert rig.heartbeats()[-1].base_mode & ARMED


# ---------------------------------------------------------------- emergency stop


def test_emergency_stop_cuts_the_motors_at_once_in_the_air(rig):
    rig.take_off(2.0)
    rig.frames(10)
    assert rig.altitude() > 1.5
    assert _hil(rig)[-1].mode & ARMED and max(_hil(rig)[-1].controls[:4]) > 0.2
    n_before = len(rig.setpoints)
    mark = len(rig.gcs_msgs)
    ack = rig.command(ARM, 0, 21196)  # force disarm, no frame in between
    assert ack.result == ML.MAV_RESULT_ACCEPTED
    assert any("EMERGENCY STOP" in t for t in rig.texts(mark))
    # the very next actuator message, sent before any new sensor frame: disarmed, zero
    after = _hil(rig, n_before)
    assert after, "no HIL_ACTUATOR_CONTROLS right after the kill"
    assert not after[0].mode & ARMED and not any(after[0].controls)
    rig.frames(10)
    assert all(not m.mode & ARMED and not any(m.controls) for m in _hil(rig, n_before))
    assert rig.node.supervisor.mode == Mode.DISARMED
    assert max(rig.plant.truth().rotor_speeds) < 0.5 * rig.plant.airframe.hover_omega()


# ---------------------------------------------------------------- failsafes


def test_gcs_silence_levels_holds_altitude_then_lands():
    with NodeRig(modes=ModeConfig(gcs_timeout_s=1.0, gcs_land_after_s=3.0)) as rig:
        rig.take_off(2.0)
        rig.pilot = (300, 0, 500, 0)  # the pilot was tilting when the link went
        rig.frames(5)
        rig.gcs_alive = False
        mark = len(rig.gcs_msgs)
        t_lost = rig.ep.t
        rig.frames_until(lambda: any("GCS link lost" in t for t in rig.texts(mark)), 80)
        assert 1.0 <= rig.ep.t - t_lost <= 1.2
        rig.frames(60)  # beat the heartbeat period
        assert any(h.custom_mode == CUSTOM_MODE[Mode.ALT_HOLD] for h in rig.heartbeats(mark))
        alt_hold = rig.altitude()
        assert alt_hold > 1.5
        # level: the stale pilot tilt is dropped
        assert tilt_deg(rig.plant.truth().q_wb) < 3.0
        rig.frames_until(lambda: any("GCS still lost: landing" in t for t in rig.texts(mark)),
                         150)
        rig.frames(60)
        assert any(h.custom_mode == CUSTOM_MODE[Mode.LAND] for h in rig.heartbeats(mark))
        rig.frames_until(lambda: rig.node.supervisor.mode == Mode.DISARMED, 400)
        assert rig.altitude() < 0.2
        assert any("Landed: disarmed" in t for t in rig.texts(mark))


def test_vehicle_link_loss_is_reported_and_the_node_stops_commanding(rig):
    rig.take_off(2.0)
    mark, n_set = len(rig.gcs_msgs), len(rig.setpoints)
    rig.vehicle_alive = False
    rig.frames(30)  # 0.6 s with no sensor frame
    assert any("Vehicle link lost" in t for t in rig.texts(mark))
    assert rig.node.supervisor.vehicle_failsafe
    assert len(rig.setpoints) == n_set  # nothing sent while blind


def test_low_battery_lands(rig):
    rig.take_off(2.0)
    mark = len(rig.gcs_msgs)
    rig.plant.battery.soc = 0.02  # nearly empty: the voltage falls below battery_land_v
    rig.frames_until(lambda: rig.node.supervisor.mode == Mode.LAND, 400)  # 5 s low
    assert any(t.startswith("Battery") and "landing" in t for t in rig.texts(mark))
    rig.frames(60)
    assert any(h.custom_mode == CUSTOM_MODE[Mode.LAND] for h in rig.heartbeats(mark))


# ---------------------------------------------------------------- PARAM protocol


def _param_values(msgs):
    return [m for m in msgs if m.get_type() == "PARAM_VALUE"]


def test_param_request_list_returns_every_parameter_with_count_and_index(rig):
    rig.gcs.mav.param_request_list_send(1, 1)
    rig.poll_node()
    values = _param_values(rig.gcs_msgs)
    names = rig.node.params.names()
    assert len(values) == len(names) > 20
    assert {v.param_count for v in values} == {len(names)}
    assert sorted(v.param_index for v in values) == list(range(len(names)))
    for v in values:
        assert v.param_id == names[v.param_index]
        assert len(v.param_id) <= 16
        assert v.param_value == pytest.approx(rig.node.params.get(v.param_id), rel=1e-6)


def test_param_read_by_name_and_by_index(rig):
    names = rig.node.params.names()
    rig.gcs.mav.param_request_read_send(1, 1, b"FS_GCS_TMO_S", -1)
    rig.poll_node()
    (v,) = _param_values(rig.gcs_msgs)
    assert v.param_id == "FS_GCS_TMO_S" and v.param_value == pytest.approx(5.0)
    assert v.param_index == names.index("FS_GCS_TMO_S")
    rig.gcs.mav.param_request_read_send(1, 1, b"", 3)
    rig.poll_node()
    v = _param_values(rig.gcs_msgs)[-1]
    assert v.param_index == 3 and v.param_id == names[3]


def test_param_set_echoes_refusals_keep_the_old_value_and_the_file_reloads(tmp_path):
    path = tmp_path / "params.toml"
    with NodeRig(params_path=str(path)) as rig:
        rig.gcs.mav.param_set_send(1, 1, b"FS_GCS_TMO_S", 2.5, ML.MAV_PARAM_TYPE_REAL32)
        rig.poll_node()
        v = _param_values(rig.gcs_msgs)[-1]
        assert v.param_id == "FS_GCS_TMO_S" and v.param_value == pytest.approx(2.5)
        assert rig.node.supervisor.config.gcs_timeout_s == pytest.approx(2.5)
        first = len(rig.gcs_msgs)
        for bad in (math.nan, -1.0, 1e9, 1.0):  # 1 s: under its range (1 Hz heartbeats)
            mark = len(rig.gcs_msgs)
            rig.gcs.mav.param_set_send(1, 1, b"FS_GCS_TMO_S", bad,
                                       ML.MAV_PARAM_TYPE_REAL32)
            rig.poll_node()
            (echo,) = _param_values(rig.gcs_msgs[mark:])
            assert echo.param_value == pytest.approx(2.5), bad  # the value in force
        assert rig.node.supervisor.config.gcs_timeout_s == pytest.approx(2.5)
        assert rig.node.stats.refused_gcs == 4
        # said at once, then rate-limited (one STATUSTEXT a reason a second, summed)
        assert rig.texts(first) == ["PARAM_SET FS_GCS_TMO_S: not finite",
                                    "PARAM_SET FS_GCS_TMO_S: outside [2, 60]"]
        rig.frames(60)  # 1.2 s
        mark = len(rig.gcs_msgs)
        rig.gcs.mav.param_set_send(1, 1, b"FS_GCS_TMO_S", 0.0, ML.MAV_PARAM_TYPE_REAL32)
        rig.poll_node()
        assert "PARAM_SET FS_GCS_TMO_S: outside [2, 60] (2 more)" in rig.texts(mark)
        # a gain of the attitude law takes effect in the law
        rig.gcs.mav.param_set_send(1, 1, b"TPD_K_PH", 0.5, ML.MAV_PARAM_TYPE_REAL32)
        rig.poll_node()
        assert rig.node.stack.law.gains.k_ph == pytest.approx(0.5)
    assert "FS_GCS_TMO_S = 2.5" in path.read_text()
    with NodeRig(params_path=str(path)) as again:
        assert again.node.supervisor.config.gcs_timeout_s == pytest.approx(2.5)
        assert again.node.stack.law.gains.k_ph == pytest.approx(0.5)


# ---------------------------------------------------------------- refused GCS input


def test_out_of_range_manual_control_is_refused_with_a_statustext(rig):
    rig.pilot = (200, 0, 0, 0)
    rig.frame()
    assert rig.node.pilot.x == pytest.approx(0.2)
    mark = len(rig.gcs_msgs)
    rig.gcs.mav.manual_control_send(1, 2000, 0, 0, 0, 0)
    rig.gcs.mav.manual_control_send(1, 0, 0, -5000, 0, 0)
    rig.poll_node()
    assert sum("MANUAL_CONTROL refused" in t for t in rig.texts(mark)) >= 1
    assert rig.node.stats.refused_gcs == 2
    assert rig.node.pilot.x == pytest.approx(0.2)  # the last good input stays


def test_a_stream_of_bad_sticks_is_one_statustext_a_second_summed(rig):
    """A joystick driver sending garbage at 50 Hz: every one refused and counted, the
    STATUSTEXTs one a second, the next saying how many more (not 50 a second on the link)."""
    rig.frame()
    mark = len(rig.gcs_msgs)
    for _ in range(2):  # 2 s of frames, 1 bad MANUAL_CONTROL each
        for _ in range(50):
            rig.gcs.mav.manual_control_send(1, 2000, 0, 0, 0, 0)
            rig.frame()
    said = [t for t in rig.texts(mark) if "MANUAL_CONTROL refused" in t]
    assert rig.node.stats.refused_gcs == 100
    assert 2 <= len(said) <= 3, said
    assert said[0] == "MANUAL_CONTROL refused: out of range"
    assert said[1].startswith("MANUAL_CONTROL refused: out of range (") and "more)" in said[1]


def test_nan_command_parameters_are_refused_with_a_statustext(rig):
    rig.converge()
    for cmd, params in ((ARM, (math.nan,)), (ML.MAV_CMD_DO_SET_MODE, (1, math.nan))):
        mark = len(rig.gcs_msgs)
        ack = rig.command(cmd, *params)
        assert ack.result == ML.MAV_RESULT_DENIED
        assert any("NaN" in t for t in rig.texts(mark))
    assert rig.node.supervisor.mode == Mode.DISARMED
    # NaN where MAVLink means "unused" (NAV_TAKEOFF's yaw) is fine
    ack = rig.command(ML.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 2.0)
    assert ack.result == ML.MAV_RESULT_ACCEPTED


def test_unknown_mode_is_refused(rig):
    rig.converge()
    mark = len(rig.gcs_msgs)
    ack = rig.command(ML.MAV_CMD_DO_SET_MODE, 1, 42)
    assert ack.result == ML.MAV_RESULT_DENIED
    assert any("unknown mode 42" in t for t in rig.texts(mark))


@pytest.mark.parametrize("p2, p3, expect", [
    (2, 0, Mode.ALT_HOLD),  # MAVProxy "mode ALT_HOLD"
    (5, 0, Mode.POSITION),  # MAVProxy "mode LOITER"
    (0, 0, Mode.ATTITUDE),  # MAVProxy "mode STABILIZE"
    (4, 3, Mode.POSITION),  # MAVSDK hold(): PX4 AUTO.LOITER
    (6, 0, "RTL not supported"),  # MAVProxy "rtl", MAVSDK offboard.start() (PX4 6, 0)
    (4, 5, "AUTO.RTL not supported"),  # MAVSDK return_to_launch()
])
def test_mode_numbers_of_other_tools_mean_what_they_say_or_are_refused(rig, p2, p3, expect):
    """Disarmed, a mode request chooses the mode arming enters; one refused changes nothing."""
    rig.converge()
    mark = len(rig.gcs_msgs)
    ack = rig.command(ML.MAV_CMD_DO_SET_MODE, 1, p2, p3)
    if expect == Mode.POSITION:  # understood, and refused: this rig's estimator has no position
        assert ack.result == ML.MAV_RESULT_TEMPORARILY_REJECTED
        assert any("POSITION refused: no position" in t for t in rig.texts(mark))
    elif isinstance(expect, Mode):
        assert ack.result == ML.MAV_RESULT_ACCEPTED and rig.node.supervisor.armed_mode == expect
    else:
        assert ack.result == ML.MAV_RESULT_DENIED
        assert rig.node.supervisor.armed_mode == Mode.ATTITUDE
        assert any(expect in t for t in rig.texts(mark))


# ---------------------------------------------------------------- --output attitude


def test_attitude_output_takes_off_and_hovers_through_the_onboard_controller():
    with NodeRig(output="attitude") as rig:
        rig.take_off(2.0)
        rig.frames(100)
        kinds = {m.get_type() for _, m in rig.setpoints[-100:]}
        assert kinds == {"SET_ATTITUDE_TARGET"}
        assert rig.ep.fc.active
        alts = []
        for _ in range(50):
            rig.frame()
            alts.append(rig.altitude())
        assert all(abs(a - 2.0) < 0.2 for a in alts), (min(alts), max(alts))
        assert tilt_deg(rig.plant.truth().q_wb) < 3.0


def _scenario_node(airframe: str, controller: str):
    """The node a scripted flight builds (testbed/run.py), without links."""
    import tomllib

    from companion.assembly import build_node
    from testbed.run import companion_spec
    from testbed.scenario import parse_scenario
    sc = parse_scenario(tomllib.loads(f'duration_s = 1.0\n[vehicle]\nairframe = "{airframe}"\n'
                                      f'[companion]\ncontroller = "{controller}"\n'), "x.toml")
    return build_node(companion_spec(sc, (0.2, 0.0, 0.4)), None, None, wall=lambda: 0.0)


@pytest.mark.parametrize("airframe, controller", [
    ("quad-1250", c) for c in ("pid", "quaternion", "nonlinear", "backstepping", "lqr")
] + [("trirotor", "backstepping"), ("trirotor", "pid")])
def test_parameter_names_fit_mavlink_whole_and_once(airframe, controller):
    """Every name ≤ 16 characters by abbreviation (companion/params.py), never cut short."""
    from companion.params import ABBREVIATIONS
    node = _scenario_node(airframe, controller)
    names = node.params.names()
    assert len(names) == len(set(names)) > 5
    for name in names:
        assert len(name) <= 16 and not name.endswith("_"), name
        assert not any(word in ABBREVIATIONS for word in name.split("_")), name
    if airframe == "quad-1250":
        assert {"FS_VEH_TMO_S", "FLT_TAKEOFF_ALT", "FS_GCS_LND_AFT_S"} <= set(names)
    # every law's gains, tuples included, one parameter per element
    expected = {"backstepping": "BS_C_ATT_6", "nonlinear": "NL_K_RATE_Z", "lqr": "LQR_R_Z",
                "pid": "PID_YAW_KD" if airframe == "quad-1250" else "PPID_KD_ATT_Z",
                "quaternion": "TPD_K_PH"}[controller]
    assert expected in names
    assert not any("INERTIA" in n or n.endswith("_MASS") for n in names)


def test_a_parameter_in_a_tuple_of_gains_sets_that_element_only():
    node = _scenario_node("quad-1250", "backstepping")
    before = node.stack.law.gains.c_att
    assert node.params.set("BS_C_ATT_2", 7.5) == 7.5
    after = node.stack.law.gains.c_att
    assert after[1] == 7.5 and after[:1] + after[2:] == before[:1] + before[2:]
    assert node.params.get("BS_C_ATT_2") == 7.5


@pytest.mark.parametrize("controller, name", [("pid", "PID_ROLL_KP"), ("quaternion", "TPD_K_PH"),
                                              ("nonlinear", "NL_K_P_X"), ("lqr", "LQR_R_X")])
def test_a_gain_set_in_flight_keeps_the_laws_state(controller, name):
    """A PARAM_SET hands the law its new gains (set_gains): the same law, with its integrators
    and filters as they were; the altitude loop's integral likewise."""
    import copy

    from companion import registry
    from companion.control import AttitudeSetpoint
    from companion.estimate import Estimate
    from companion.flight import FlightStack
    from companion.modes import Supervisor
    from companion.params import stack_params
    from mavhil.airframe import load_airframe
    from mavhil.geometry import euler_to_quat
    af = load_airframe("quad-1250")
    stack = FlightStack(af, law=registry.make_controller(controller, af))
    est = Estimate(0.0, (1.0, 0.0, 0.0, 0.0), (0.01, 0.0, 0.0), altitude=1.0, climb_rate=0.0)
    target = AttitudeSetpoint(tuple(euler_to_quat(0.05, 0.03, 0.0)), 10.0)
    for _ in range(20):
        stack.law.update(est, target, 0.02)
    stack.alt_ctl.integral = 0.3
    law = stack.law
    state = {k: copy.deepcopy(v) for k, v in vars(law).items()
             if k in ("integral", "_rate_f", "omega_d", "_last_cmd")}
    table = stack_params(stack, Supervisor())
    before = table.get(name)
    table.set(name, 1.1 * before)
    assert stack.law is law and table.get(name) == pytest.approx(1.1 * before)
    assert {k: getattr(law, k) for k in state} == state
    if controller == "pid":
        assert any(law.integral)  # there was state to keep
    table.set("ALT_KP", 1.1 * table.get("ALT_KP"))
    assert stack.alt_ctl.integral == 0.3
