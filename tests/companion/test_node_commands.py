"""Commands by the book on the GCS link (companion/ground/commands.py): COMMAND_LONG and
COMMAND_INT each answered once, to their sender; NaN in unused parameters; refusals that can
pass later TEMPORARILY_REJECTED; only messages for this vehicle acted on; a ground station
without sticks flies; the pilot's sticks lost are centred and never replayed."""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

from node_rig import Mode, ModeConfig, NodeRig

ML = mavutil.mavlink
ARM = ML.MAV_CMD_COMPONENT_ARM_DISARM


@pytest.fixture
def rig():
    with NodeRig() as r:
        yield r


def acks(rig, mark: int, cmd: int) -> list:
    return [m for m in rig.gcs_msgs[mark:] if m.get_type() == "COMMAND_ACK" and m.command == cmd]


def test_every_command_is_acked_once_to_its_sender(rig):
    rig.converge()
    for cmd, params in ((ARM, (1,)), (ML.MAV_CMD_DO_SET_MODE, (1, 2)), (12345, ())):
        mark = len(rig.gcs_msgs)
        rig.command(cmd, *params)
        (ack,) = acks(rig, mark, cmd)
        assert (ack.target_system, ack.target_component) == (255, 190)
    assert ack.result == ML.MAV_RESULT_UNSUPPORTED


def test_command_int_is_answered_too(rig):
    rig.converge()
    mark = len(rig.gcs_msgs)
    rig.gcs.mav.command_int_send(1, 1, ML.MAV_FRAME_GLOBAL_RELATIVE_ALT, ML.MAV_CMD_NAV_TAKEOFF,
                                 0, 0, 0, 0, math.nan, math.nan, 0, 0, 2.0)
    rig.poll_node()
    (ack,) = acks(rig, mark, ML.MAV_CMD_NAV_TAKEOFF)
    assert ack.result == ML.MAV_RESULT_ACCEPTED and rig.node.supervisor.mode == Mode.TAKEOFF
    assert (ack.target_system, ack.target_component) == (255, 190)


def test_a_position_command_must_come_as_command_int(rig):
    rig.converge()
    ack = rig.command(ML.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, 47.39, 8.54, 500.0)
    assert ack.result == ML.MAV_RESULT_COMMAND_INT_ONLY


def test_mavsdk_arm_and_disarm_leave_param2_nan_and_work(rig):
    """MAVSDK's ARM_DISARM leaves param2 NaN, as the spec allows for an unused parameter."""
    rig.converge()
    assert rig.command(ARM, 1, math.nan, *(math.nan,) * 5).result == ML.MAV_RESULT_ACCEPTED
    assert rig.node.supervisor.armed
    assert rig.command(ARM, 0, math.nan, *(math.nan,) * 5).result == ML.MAV_RESULT_ACCEPTED
    assert not rig.node.supervisor.armed


def test_messages_for_another_system_change_nothing_and_are_counted(rig):
    rig.take_off(2.0)
    before = rig.node.params.get("FS_GCS_TMO_S")
    rig.gcs.mav.param_set_send(42, 1, b"FS_GCS_TMO_S", 9.0, ML.MAV_PARAM_TYPE_REAL32)
    rig.gcs.mav.command_long_send(42, 1, ARM, 0, 0, 21196, 0, 0, 0, 0, 0)  # a kill for 42
    rig.gcs.mav.command_long_send(1, 77, ARM, 0, 0, 21196, 0, 0, 0, 0, 0)  # another component
    rig.frames(5)
    assert rig.node.params.get("FS_GCS_TMO_S") == before
    assert rig.node.supervisor.armed and rig.node.stats.not_for_us == 3
    # broadcast (0, 0) is for everyone
    ack = None
    mark = len(rig.gcs_msgs)
    rig.gcs.mav.command_long_send(0, 0, ARM, 0, 0, 21196, 0, 0, 0, 0, 0)
    rig.poll_node()
    (ack,) = acks(rig, mark, ARM)
    assert ack.result == ML.MAV_RESULT_ACCEPTED and not rig.node.supervisor.armed


def test_standard_modes_are_set_by_the_standard_command(rig):
    rig.converge()
    ack = rig.command(ML.MAV_CMD_DO_SET_STANDARD_MODE, ML.MAV_STANDARD_MODE_ALTITUDE_HOLD)
    assert ack.result == ML.MAV_RESULT_ACCEPTED and rig.node.supervisor.armed_mode == Mode.ALT_HOLD
    ack = rig.command(ML.MAV_CMD_DO_SET_STANDARD_MODE, ML.MAV_STANDARD_MODE_ORBIT)
    assert ack.result == ML.MAV_RESULT_FAILED


def test_flight_termination_cuts_the_motors(rig):
    rig.take_off(2.0)
    ack = rig.command(ML.MAV_CMD_DO_FLIGHTTERMINATION, 1)
    assert ack.result == ML.MAV_RESULT_ACCEPTED and not rig.node.supervisor.armed


def test_a_ground_station_without_sticks_arms_takes_off_and_holds():
    """QGC and MAVSDK send heartbeats and commands but no MANUAL_CONTROL: the sticks count as
    centred (hold), never as zero throttle, and the throttle check does not apply."""
    with NodeRig() as rig:
        rig.sticks = False
        rig.take_off(2.0)
        rig.frames(300)  # 6 s: TAKEOFF hands over to ALT_HOLD, which holds
        assert rig.node.supervisor.mode == Mode.ALT_HOLD
        assert abs(rig.altitude() - 2.0) < 0.2
        assert not rig.node.supervisor.gcs_failsafe


def test_a_stick_that_stops_is_centred_and_never_replayed():
    with NodeRig(modes=ModeConfig(stick_timeout_s=0.5)) as rig:
        rig.take_off(2.0)
        rig.frames(150)
        rig.pilot = (0, 0, 1000, 0)  # full climb
        rig.frames(10)
        rig.sticks = False  # the sticks stop; heartbeats go on
        mark = len(rig.gcs_msgs)
        rig.frames(50)
        assert any("Pilot input lost" in t for t in rig.texts(mark))
        alt = rig.altitude()
        rig.frames(100)
        assert abs(rig.altitude() - alt) < 0.3  # holds: the full-climb stick is not replayed
        assert rig.node.supervisor.mode == Mode.ALT_HOLD and not rig.node.supervisor.gcs_failsafe
        rig.pilot = (0, 0, 500, 0)
        rig.sticks = True  # back: flown from the new input
        rig.frames(25)
        assert rig.node.pilot.live and rig.node.pilot.z == pytest.approx(0.5)


# ---------------------------------------------------------------- SET_MODE, the message

CUSTOM = ML.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def set_mode_message(rig, base_mode: int, custom_mode: int):
    """SET_MODE as QGroundControl's generic and PX4 plugins send it (Vehicle::setFlightMode:
    MAV_CMD_DO_SET_MODE_is_supported() false); returns the COMMAND_ACK 11 and the texts."""
    mark = len(rig.gcs_msgs)
    rig.gcs.mav.set_mode_send(1, base_mode, custom_mode)
    rig.poll_node()
    return rig.ack_since(mark, ML.MAVLINK_MSG_ID_SET_MODE), rig.texts(mark)


def test_a_set_mode_message_changes_the_mode_as_do_set_mode_does(rig):
    rig.take_off(2.0)
    # QGC keeps the heartbeat's other base_mode bits (armed, …) and adds the custom flag
    base = ML.MAV_MODE_FLAG_SAFETY_ARMED | CUSTOM
    ack, _ = set_mode_message(rig, base, 0)  # ArduCopter STABILIZE: our ATTITUDE
    assert ack.result == ML.MAV_RESULT_ACCEPTED and rig.node.supervisor.mode == Mode.ATTITUDE
    assert (ack.target_system, ack.target_component) == (255, 190)
    ack, _ = set_mode_message(rig, base, 2)  # ALT_HOLD
    assert ack.result == ML.MAV_RESULT_ACCEPTED and rig.node.supervisor.mode == Mode.ALT_HOLD


def test_a_set_mode_message_in_px4_numbers_on_a_px4_link(rig):
    rig.take_off(2.0)
    rig.node.mode_numbers = "px4"
    ack, _ = set_mode_message(rig, CUSTOM, 7 << 16)  # PX4 STABILIZED: ATTITUDE
    assert ack.result == ML.MAV_RESULT_ACCEPTED and rig.node.supervisor.mode == Mode.ATTITUDE


@pytest.mark.parametrize("base, custom, said", [
    (CUSTOM, 6, "RTL not supported"),  # an ArduCopter mode we do not fly
    (CUSTOM, 12345, "unknown mode 12345"),
    (ML.MAV_MODE_FLAG_SAFETY_ARMED, 2, "base_mode 128 has no custom mode"),
])
def test_a_set_mode_message_refused_changes_nothing_and_says_why(rig, base, custom, said):
    rig.take_off(2.0)
    before = rig.node.supervisor.mode
    ack, texts = set_mode_message(rig, base, custom)
    assert ack.result == ML.MAV_RESULT_DENIED and rig.node.supervisor.mode == before
    assert any(said in t for t in texts), texts


def test_a_set_mode_message_for_another_system_is_not_for_us(rig):
    rig.take_off(2.0)
    before, mark = rig.node.supervisor.mode, len(rig.gcs_msgs)
    rig.gcs.mav.set_mode_send(42, CUSTOM, 0)
    rig.frames(3)
    assert rig.node.supervisor.mode == before != Mode.ATTITUDE
    assert rig.ack_since(mark, ML.MAVLINK_MSG_ID_SET_MODE) is None


def test_a_refused_land_or_reposition_says_why(rig):
    """Every refusal comes with its STATUSTEXT, not a bare DENIED (a stock GCS shows the text)."""
    rig.converge()
    mark = len(rig.gcs_msgs)
    assert rig.command(ML.MAV_CMD_NAV_LAND).result == ML.MAV_RESULT_DENIED
    rig.gcs.mav.command_int_send(1, 1, ML.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 ML.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, math.nan,
                                 473977000, 85456000, 5.0)
    rig.poll_node()
    assert rig.ack_since(mark, ML.MAV_CMD_DO_REPOSITION).result == ML.MAV_RESULT_DENIED
    texts = rig.texts(mark)
    assert "LAND refused: disarmed" in texts and "Reposition refused: disarmed" in texts
