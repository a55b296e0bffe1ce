"""Identity, streams and telemetry on the GCS link (companion/ground/streams.py, messages.py),
through the whole node over UDP (tests/companion/node_rig.py): each message's fields against
the vehicle's state (SI in, MAVLink units out), message requests, intervals and the budget,
the legacy data streams, the standard modes, SYS_STATUS's bits, the landed state through a
flight, HEARTBEAT's system_status, long STATUSTEXTs."""

from __future__ import annotations

import math

import pytest

from companion.ground.messages import CAPABILITIES, GPS_STALE_S, MODES
from companion.ground import GcsSide
from companion.ground.streams import NETWORK_BUDGET, REQUESTABLE, STREAMS, Streams, link_budget
from mavhil import __version__, wire
from mavhil.atmosphere import altitude_from_pressure
from mavhil.contract import CUSTOM_MODE, MODE_NAMES, STANDARD_MODE
from mavhil.dialect import mavlink2 as ML
from mavhil.geometry import quat_to_euler
from mavhil.link import Codec, LinkGroup, Signing, extra, open_link, parse_address
from node_rig import Mode, NodeRig
from sitl.sensors.config import GpsConfig, SensorConfig

ARM = ML.MAV_CMD_COMPONENT_ARM_DISARM
REQUEST = ML.MAV_CMD_REQUEST_MESSAGE
SET_INTERVAL, GET_INTERVAL = ML.MAV_CMD_SET_MESSAGE_INTERVAL, ML.MAV_CMD_GET_MESSAGE_INTERVAL
HOME = wire.Home()
COMPONENT_METADATA = 397  # QGC asks for it; in no pymavlink dialect
S = ML  # MAV_SYS_STATUS_* bits


@pytest.fixture
def rig():
    with NodeRig() as r:
        yield r


def ask(rig, cmd: int, *params: float):
    """(COMMAND_ACK, the messages that came after it) for a COMMAND_LONG from the GCS."""
    mark = len(rig.gcs_msgs)
    ack = rig.command(cmd, *params)
    assert ack is not None, f"no ACK for {cmd}"
    assert (ack.target_system, ack.target_component) == (255, 190)  # to the sender
    after = rig.gcs_msgs[rig.gcs_msgs.index(ack, mark) + 1:]
    return ack, after


def request(rig, name_or_id, p2: float = 0.0):
    msg_id = name_or_id if not isinstance(name_or_id, str) else \
        extra.PROTOCOL_VERSION_ID if name_or_id == "PROTOCOL_VERSION" else \
        getattr(ML, f"MAVLINK_MSG_ID_{name_or_id}")
    return ask(rig, REQUEST, msg_id, p2)


def of(msgs, kind: str) -> list:
    return [m for m in msgs if m.get_type() == kind]


def said(rig, since: int = 0) -> list[str]:
    """The STATUSTEXTs since ``since``, long ones put back together."""
    texts = wire.StatustextAssembler()
    return [t for m in of(rig.gcs_msgs[since:], "STATUSTEXT") if (t := texts.feed(m))]


def newest(rig, kind: str, since: int = 0):
    got = of(rig.gcs_msgs[since:], kind)
    assert got, f"no {kind}"
    return got[-1]


# ---------------------------------------------------------------- REQUEST_MESSAGE


def test_every_message_the_vehicle_sends_can_be_requested(rig):
    rig.converge()
    for name in REQUESTABLE:
        if name in ("MESSAGE_INTERVAL", "AVAILABLE_MODES"):
            continue  # they take a parameter: below
        ack, after = request(rig, name)
        assert ack.result == ML.MAV_RESULT_ACCEPTED, name
        kind = f"UNKNOWN_{extra.PROTOCOL_VERSION_ID}" if name == "PROTOCOL_VERSION" else name
        assert of(after, kind), f"{name} did not follow its ACK"


def test_what_cannot_be_sent_now_or_ever_is_refused(rig):
    assert request(rig, "ATTITUDE")[0].result == ML.MAV_RESULT_TEMPORARILY_REJECTED  # no frame
    assert request(rig, "GPS_RAW_INT")[0].result == ML.MAV_RESULT_TEMPORARILY_REJECTED
    ack, after = request(rig, "HOME_POSITION")  # the start point is known from the start
    assert ack.result == ML.MAV_RESULT_ACCEPTED and of(after, "HOME_POSITION")
    for msg_id in (COMPONENT_METADATA, 60000, math.nan, 1.5):
        assert request(rig, msg_id)[0].result == ML.MAV_RESULT_DENIED
    assert request(rig, "AVAILABLE_MODES", len(MODES) + 1)[0].result == ML.MAV_RESULT_DENIED


def test_protocol_version_says_mavlink_2(rig):
    for cmd, params in ((REQUEST, (extra.PROTOCOL_VERSION_ID,)),
                        (ML.MAV_CMD_REQUEST_PROTOCOL_VERSION, (1,))):
        ack, after = ask(rig, cmd, *params)
        assert ack.result == ML.MAV_RESULT_ACCEPTED
        (raw,) = of(after, f"UNKNOWN_{extra.PROTOCOL_VERSION_ID}")
        (msg,) = extra.parser().parse_buffer(bytes(raw.get_msgbuf()))
        assert (msg.version, msg.min_version, msg.max_version) == (200, 200, 200)
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 1)


def test_autopilot_version_by_request_and_by_the_capabilities_command(rig):
    for cmd, params in ((REQUEST, (ML.MAVLINK_MSG_ID_AUTOPILOT_VERSION,)),
                        (ML.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,))):
        ack, after = ask(rig, cmd, *params, *(math.nan,) * 5)  # MAVSDK leaves the rest NaN
        assert ack.result == ML.MAV_RESULT_ACCEPTED
        (msg,) = of(after, "AUTOPILOT_VERSION")
        assert msg.capabilities == CAPABILITIES
        assert msg.capabilities & ML.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert not msg.capabilities & (ML.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                                       | ML.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                                       | ML.MAV_PROTOCOL_CAPABILITY_FTP)
        major, minor, patch = (int(x) for x in __version__.split(".")[:3])
        v = msg.flight_sw_version
        assert (v >> 24, (v >> 16) & 255, (v >> 8) & 255) == (major, minor, patch)
    assert ask(rig, ML.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0)[0].result == \
        ML.MAV_RESULT_DENIED


def test_mavproxy_gets_home_from_the_old_command_sent_to_component_0(rig):
    mark = len(rig.gcs_msgs)
    rig.gcs.mav.command_long_send(1, 0, ML.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
    rig.poll_node()
    (ack,) = of(rig.gcs_msgs[mark:], "COMMAND_ACK")
    assert ack.result == ML.MAV_RESULT_ACCEPTED
    home = newest(rig, "HOME_POSITION", mark)
    assert (home.latitude, home.longitude, home.altitude) == HOME.to_geodetic((0.0, 0.0, 0.0))
    assert (home.x, home.y, home.z) == (0.0, 0.0, 0.0)


# ---------------------------------------------------------------- each message's fields


def test_position_altitude_and_hud_are_the_estimate_about_home(rig):
    """An attitude-and-altitude estimator (complementary): GLOBAL_POSITION_INT takes the
    GPS fix horizontally, the estimate's altitude and climb vertically."""
    rig.take_off(1.5)
    rig.frames(20)
    node = rig.node
    est, gps = node.last_output.estimate, node.gps
    assert est.p_w is None and gps.fix and est.t - gps.t <= GPS_STALE_S
    (pos,) = of(request(rig, "GLOBAL_POSITION_INT")[1], "GLOBAL_POSITION_INT")
    lat, lon, _ = HOME.to_geodetic((gps.p_w[0], gps.p_w[1], -est.altitude))
    assert (pos.lat, pos.lon) == (lat, lon)
    assert pos.alt == round((HOME.alt_m + est.altitude) * 1000)
    assert pos.relative_alt == round(est.altitude * 1000) and pos.relative_alt > 1000
    assert pos.vz == round(-est.climb_rate * 100)
    assert (pos.vx, pos.vy) == (round(gps.v_w[0] * 100), round(gps.v_w[1] * 100))
    assert pos.hdg == wire.heading_cdeg(quat_to_euler(est.q_wb)[2])
    assert pos.time_boot_ms == wire.msec(est.t)
    # LOCAL_POSITION_NED says the same about the start (it sent x = y = 0 with a fix: a
    # console showed the vehicle parked at the start while VFR_HUD said 2.7 m/s)
    (loc,) = of(request(rig, "LOCAL_POSITION_NED")[1], "LOCAL_POSITION_NED")
    assert (loc.x, loc.y) == pytest.approx(gps.p_w[:2], abs=1e-5)
    assert (loc.vx, loc.vy) == pytest.approx(gps.v_w[:2], abs=1e-5)
    assert loc.z == pytest.approx(-est.altitude) and loc.vz == pytest.approx(-est.climb_rate)
    (alt,) = of(request(rig, "ALTITUDE")[1], "ALTITUDE")
    assert alt.altitude_relative == pytest.approx(est.altitude)
    assert alt.altitude_amsl == pytest.approx(HOME.alt_m + est.altitude)
    assert alt.altitude_monotonic == pytest.approx(altitude_from_pressure(node.baro.pressure))
    rng = node.rangefinder
    assert rng.valid and alt.bottom_clearance == pytest.approx(rng.distance)
    assert alt.altitude_terrain == pytest.approx(rng.distance, abs=0.02)  # nearly level
    (hud,) = of(request(rig, "VFR_HUD")[1], "VFR_HUD")
    assert hud.alt == pytest.approx(HOME.alt_m + est.altitude)
    assert hud.climb == pytest.approx(est.climb_rate)
    assert hud.groundspeed == pytest.approx(math.hypot(gps.v_w[0], gps.v_w[1]))
    thrust = node.last_output.target.thrust / node.stack.airframe.max_thrust()
    assert hud.throttle == round(100 * thrust) and 20 < hud.throttle < 90


def test_gps_and_battery_are_the_vehicles_reports(rig):
    rig.converge()
    rig.frames(5)
    node = rig.node
    (gps,) = of(request(rig, "GPS_RAW_INT")[1], "GPS_RAW_INT")
    sample = node.gps
    assert gps.time_usec == wire.usec(sample.t) and gps.fix_type == ML.GPS_FIX_TYPE_3D_FIX
    assert (gps.lat, gps.lon, gps.alt) == HOME.to_geodetic(sample.p_w)
    assert gps.h_acc == round(sample.h_acc * 1000)
    (bat,) = of(request(rig, "BATTERY_STATUS")[1], "BATTERY_STATUS")
    sample, cells = node.battery, node.stack.airframe.battery.cells
    assert sum(bat.voltages[:cells]) == pytest.approx(sample.voltage * 1000, abs=cells)
    assert all(v == 65535 for v in bat.voltages[cells:])
    assert bat.battery_remaining == round(sample.remaining * 100) and bat.battery_remaining > 90
    assert bat.current_battery == round(sample.current * 100)
    assert bat.charge_state == ML.MAV_BATTERY_CHARGE_STATE_OK
    (status,) = of(request(rig, "SYS_STATUS")[1], "SYS_STATUS")
    assert status.voltage_battery == round(sample.voltage * 1000)
    assert status.battery_remaining == round(sample.remaining * 100)


def test_battery_time_remaining_in_flight(rig):
    rig.take_off(1.5)
    rig.frames(50)  # a battery report from the climb
    (bat,) = of(request(rig, "BATTERY_STATUS")[1], "BATTERY_STATUS")
    sample, spec = rig.node.battery, rig.node.stack.airframe.battery
    assert sample.current > 1.0
    expected = sample.remaining * spec.capacity_mah * 3.6 / sample.current
    assert bat.time_remaining == pytest.approx(expected, abs=1)


def test_the_streams_go_at_their_rates_one_datagram_a_frame(rig):
    transport = rig.node_gcs.transport
    write, datagrams = transport.write, []
    transport.write = lambda buf: datagrams.append(bytes(buf)) or write(buf)  # counted
    rig.frames(100)  # 2 s
    for name in ("ATTITUDE", "ATTITUDE_QUATERNION", "ATTITUDE_TARGET", "LOCAL_POSITION_NED",
                 "SERVO_OUTPUT_RAW"):
        assert 19 <= len(of(rig.gcs_msgs, name)) <= 21, name
    assert 9 <= len(of(rig.gcs_msgs, "GLOBAL_POSITION_INT")) <= 11
    assert 7 <= len(of(rig.gcs_msgs, "VFR_HUD")) <= 9
    assert 3 <= len(of(rig.gcs_msgs, "SYS_STATUS")) <= 5
    assert 1 <= len(of(rig.gcs_msgs, "EXTENDED_SYS_STATE")) <= 3
    assert not of(rig.gcs_msgs, "HOME_POSITION")  # on request, or at an interval set
    peer = Codec(255, 190)
    kinds = [{m.get_type() for m in peer.decode(d)} for d in datagrams]
    assert len(datagrams) <= 100 + 2 + 1  # a frame's telemetry, the heartbeats, a mode change
    group = {"ATTITUDE", "ATTITUDE_QUATERNION", "ATTITUDE_TARGET", "LOCAL_POSITION_NED",
             "SERVO_OUTPUT_RAW"}
    with_group = [k for k in kinds if k & group]
    assert 19 <= len(with_group) <= 21 and all(group <= k for k in with_group)  # together,
    assert sum(len(k) for k in kinds) > 120  # and the slower streams in the frames between
    assert rig.node.ground.streams.load() < 4608  # the defaults fit a 57600-baud radio


# ---------------------------------------------------------------- intervals and the budget


def test_the_budget_of_each_kind_of_link():
    class Serial:  # a serial link as far as the budget goes (no device to open here)
        def __init__(self, baud):
            self.address = f"/dev/ttyUSB9,{baud}"
            self.parsed, self.mav = parse_address(self.address), None

    assert link_budget(Serial(57600)) == pytest.approx(4608.0)  # 80 % of baud / 10
    assert link_budget(Serial(921600)) == NETWORK_BUDGET
    with open_link("udpin:127.0.0.1:0", source_system=1, source_component=1,
                   timesync_period_s=None) as link:
        assert link_budget(link) == NETWORK_BUDGET
        # several ground-station links each get everything: the slowest bounds them all
        assert link_budget(LinkGroup([link, Serial(57600)])) == pytest.approx(4608.0)


def test_the_defaults_fit_a_radio_signed_and_are_slowed_on_a_slower_one(rig):
    defaults = {s.name: (1.0 / s.default_hz if s.default_hz else None) for s in STREAMS}
    signing = Signing(key=bytes(range(32)))
    with open_link("udpin:127.0.0.1:0", source_system=1, source_component=1,
                   signing=signing, timesync_period_s=None) as link:
        side = GcsSide(link, rig.node)
        radio = Streams(side, budget=4608.0)  # 57600 baud, each packet 13 bytes longer
        assert radio.load() <= 4608.0 and radio.load() > side.streams.load() - 1
        assert all(radio.interval(n) == defaults[n] for n in defaults)
        slow = Streams(side, budget=1000.0)  # 19200 baud and less
        assert slow.load() <= 1000.0
        factors = {slow.interval(n) / defaults[n] for n in defaults if defaults[n]}
        assert len({round(f, 9) for f in factors}) == 1 and factors.pop() > 4


def test_set_and_get_message_interval(rig):
    rig.converge()
    # MAVSDK asks EXTENDED_SYS_STATE at 1 Hz, the rest NaN
    ack = rig.command(SET_INTERVAL, ML.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 1e6, *(math.nan,) * 5)
    assert ack.result == ML.MAV_RESULT_ACCEPTED
    ack = rig.command(SET_INTERVAL, ML.MAVLINK_MSG_ID_GPS_RAW_INT, 100_000)
    assert ack.result == ML.MAV_RESULT_ACCEPTED
    mark = len(rig.gcs_msgs)
    rig.frames(50)
    assert 9 <= len(of(rig.gcs_msgs[mark:], "GPS_RAW_INT")) <= 11

    def interval(msg_id, via_request=False):
        ack, after = ask(rig, REQUEST, ML.MAVLINK_MSG_ID_MESSAGE_INTERVAL, msg_id) \
            if via_request else ask(rig, GET_INTERVAL, msg_id)
        assert ack.result == ML.MAV_RESULT_ACCEPTED
        (msg,) = of(after, "MESSAGE_INTERVAL")
        assert msg.message_id == msg_id
        return msg.interval_us

    assert interval(ML.MAVLINK_MSG_ID_GPS_RAW_INT) == 100_000
    assert interval(ML.MAVLINK_MSG_ID_GPS_RAW_INT, via_request=True) == 100_000
    assert interval(ML.MAVLINK_MSG_ID_EXTENDED_SYS_STATE) == 1_000_000
    assert interval(ML.MAVLINK_MSG_ID_HEARTBEAT) == 1_000_000
    assert interval(ML.MAVLINK_MSG_ID_HOME_POSITION) == -1  # on request only, until asked
    assert interval(ML.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == -1
    assert interval(COMPONENT_METADATA) == 0  # never sent
    # faster than the frames: every frame, reported as such, and said
    mark = len(rig.gcs_msgs)
    assert rig.command(SET_INTERVAL, ML.MAVLINK_MSG_ID_VFR_HUD, 1000).result == \
        ML.MAV_RESULT_ACCEPTED
    assert "VFR_HUD at 50 Hz, the frame rate" in rig.texts(mark)
    assert interval(ML.MAVLINK_MSG_ID_VFR_HUD) == 20_000
    # −1 off, 0 the default
    assert rig.command(SET_INTERVAL, ML.MAVLINK_MSG_ID_GPS_RAW_INT, -1).result == \
        ML.MAV_RESULT_ACCEPTED
    mark = len(rig.gcs_msgs)
    rig.frames(50)
    assert not of(rig.gcs_msgs[mark:], "GPS_RAW_INT")
    assert interval(ML.MAVLINK_MSG_ID_GPS_RAW_INT) == -1
    assert rig.command(SET_INTERVAL, ML.MAVLINK_MSG_ID_GPS_RAW_INT, 0).result == \
        ML.MAV_RESULT_ACCEPTED
    default = next(s.default_hz for s in STREAMS if s.name == "GPS_RAW_INT")
    assert interval(ML.MAVLINK_MSG_ID_GPS_RAW_INT) == round(1e6 / default)
    # a stream off by default, set on
    assert rig.command(SET_INTERVAL, ML.MAVLINK_MSG_ID_HOME_POSITION, 500_000).result == \
        ML.MAV_RESULT_ACCEPTED
    mark = len(rig.gcs_msgs)
    rig.frames(50)
    assert 1 <= len(of(rig.gcs_msgs[mark:], "HOME_POSITION")) <= 3


def test_fixed_and_on_request_messages_take_no_interval(rig):
    rig.frames(2)  # the ground station is heard: the node knows where to send
    mark = len(rig.gcs_msgs)
    for msg_id in (ML.MAVLINK_MSG_ID_HEARTBEAT, ML.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                   ML.MAVLINK_MSG_ID_AVAILABLE_MODES, COMPONENT_METADATA):
        assert rig.command(SET_INTERVAL, msg_id, 100_000).result == ML.MAV_RESULT_DENIED
    assert "Interval refused: HEARTBEAT is 1 Hz" in said(rig, mark)
    assert "Interval refused: AUTOPILOT_VERSION is sent on request only" in said(rig, mark)


def test_a_rate_over_the_links_budget_is_refused_and_changes_nothing(rig):
    streams = rig.node.ground.streams
    assert streams.budget == 20_000  # a UDP link
    mark = len(rig.gcs_msgs)
    results = {}
    for spec in STREAMS:  # everything at 50 Hz, one after the other, until it does not fit
        msg_id = getattr(ML, f"MAVLINK_MSG_ID_{spec.name}")
        results[spec.name] = rig.command(SET_INTERVAL, msg_id, 20_000).result
    refused = [n for n, r in results.items() if r == ML.MAV_RESULT_DENIED]
    assert refused and all(r in (ML.MAV_RESULT_ACCEPTED, ML.MAV_RESULT_DENIED)
                           for r in results.values())
    assert streams.load() <= streams.budget
    for name in refused:
        assert streams.interval(name) != 0.02  # unchanged
    texts = said(rig, mark)
    assert any(f"Rate refused: {refused[0]} at 50 Hz" in t and "20000 B/s budget" in t
               for t in texts), texts
    # slowing one down always fits
    assert rig.command(SET_INTERVAL, ML.MAVLINK_MSG_ID_ATTITUDE, 1e6).result == \
        ML.MAV_RESULT_ACCEPTED


def test_mavproxys_data_stream_request_sets_every_group(rig):
    streams = rig.node.ground.streams
    mark = len(rig.gcs_msgs)
    rig.gcs.mav.request_data_stream_send(1, 1, ML.MAV_DATA_STREAM_ALL, 4, 1)
    rig.poll_node()
    (answer,) = of(rig.gcs_msgs[mark:], "DATA_STREAM")
    assert (answer.stream_id, answer.message_rate, answer.on_off) == (0, 4, 1)
    for spec in STREAMS:
        expected = 0.25 if spec.group is not None else 1.0 / spec.default_hz \
            if spec.default_hz else None
        assert streams.interval(spec.name) == pytest.approx(expected) if expected else \
            streams.interval(spec.name) is None, spec.name
    mark = len(rig.gcs_msgs)
    rig.gcs.mav.request_data_stream_send(1, 1, ML.MAV_DATA_STREAM_EXTRA1, 0, 0)  # stop
    rig.gcs.mav.request_data_stream_send(1, 1, ML.MAV_DATA_STREAM_RAW_SENSORS, 10, 1)
    rig.poll_node()
    assert [(m.stream_id, m.message_rate, m.on_off) for m in of(rig.gcs_msgs[mark:],
                                                                "DATA_STREAM")] == \
        [(ML.MAV_DATA_STREAM_EXTRA1, 0, 0), (ML.MAV_DATA_STREAM_RAW_SENSORS, 0, 0)]
    assert streams.interval("ATTITUDE") is None and streams.interval("ATTITUDE_QUATERNION") is None
    rig.frames(25)
    assert not of(rig.gcs_msgs[mark:], "ATTITUDE")
    assert of(rig.gcs_msgs[mark:], "VFR_HUD")
    # over the budget: nothing changes, DATA_STREAM says the rate still in force
    mark = len(rig.gcs_msgs)
    rig.gcs.mav.request_data_stream_send(1, 1, ML.MAV_DATA_STREAM_ALL, 50, 1)
    rig.poll_node()
    (answer,) = of(rig.gcs_msgs[mark:], "DATA_STREAM")
    assert answer.message_rate == 4 and streams.interval("VFR_HUD") == pytest.approx(0.25)
    assert any("Rate refused: data stream 0 at 50 Hz" in t for t in said(rig, mark))


# ---------------------------------------------------------------- standard modes


def test_available_modes_are_complete_and_agree_with_the_contract(rig):
    ack, after = request(rig, "AVAILABLE_MODES", 0)  # all
    assert ack.result == ML.MAV_RESULT_ACCEPTED
    modes = of(after, "AVAILABLE_MODES")
    assert [m.mode_index for m in modes] == list(range(1, len(CUSTOM_MODE) + 1))
    assert all(m.number_modes == len(CUSTOM_MODE) for m in modes)
    assert {m.custom_mode for m in modes} == set(CUSTOM_MODE.values())
    for m, mode in zip(modes, MODES):
        assert m.custom_mode == CUSTOM_MODE[mode]
        assert m.standard_mode == STANDARD_MODE.get(mode, ML.MAV_STANDARD_MODE_NON_STANDARD)
        assert m.mode_name == ("" if mode in STANDARD_MODE else MODE_NAMES[m.custom_mode])
    assert {m.mode_name for m in modes} == {"", "ATTITUDE", "VELOCITY"}
    # QGC asks for them one index at a time
    for i in range(1, len(MODES) + 1):
        (one,) = of(request(rig, "AVAILABLE_MODES", i)[1], "AVAILABLE_MODES")
        assert (one.mode_index, one.custom_mode) == (i, modes[i - 1].custom_mode)


def test_current_mode_follows_a_mode_change_at_once(rig):
    rig.frames(110)  # at 0.5 Hz: once in 2 s
    first = newest(rig, "CURRENT_MODE")
    assert first.custom_mode == CUSTOM_MODE[Mode.ATTITUDE]  # disarmed: the mode arming enters
    mark = len(rig.gcs_msgs)
    ack, after = ask(rig, ML.MAV_CMD_DO_SET_MODE, ML.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                     CUSTOM_MODE[Mode.ALT_HOLD])
    assert ack.result == ML.MAV_RESULT_ACCEPTED
    (changed,) = of(after, "CURRENT_MODE")  # no frame in between: told on the change
    assert (changed.standard_mode, changed.custom_mode, changed.intended_custom_mode) == \
        (ML.MAV_STANDARD_MODE_ALTITUDE_HOLD, CUSTOM_MODE[Mode.ALT_HOLD], 0)
    rig.frames(150)  # and at 0.5 Hz after that
    assert 1 <= len(of(rig.gcs_msgs[mark:], "CURRENT_MODE")) - 1 <= 2
    assert newest(rig, "HEARTBEAT").custom_mode == changed.custom_mode
    (monitor,) = of(request(rig, "AVAILABLE_MODES_MONITOR")[1], "AVAILABLE_MODES_MONITOR")
    assert monitor.seq == 0


# ---------------------------------------------------------------- SYS_STATUS


def bits(status, bit) -> tuple[bool, bool, bool]:
    return (bool(status.onboard_control_sensors_present & bit),
            bool(status.onboard_control_sensors_enabled & bit),
            bool(status.onboard_control_sensors_health & bit))


def test_the_gps_is_unhealthy_until_it_has_a_fix():
    sensors = SensorConfig(gps=GpsConfig(time_to_fix=2.0))
    with NodeRig(sensors=sensors) as rig:
        rig.frames(50)
        status = newest(rig, "SYS_STATUS")
        assert bits(status, S.MAV_SYS_STATUS_SENSOR_GPS) == (True, True, False)
        assert not of(rig.gcs_msgs, "GLOBAL_POSITION_INT")  # no position without a fix
        assert newest(rig, "GPS_RAW_INT").fix_type == ML.GPS_FIX_TYPE_NO_FIX
        rig.frames(100)  # the fix at 2 s, reported 0.15 s later; SYS_STATUS at 2 Hz
        assert bits(newest(rig, "SYS_STATUS"), S.MAV_SYS_STATUS_SENSOR_GPS) == \
            (True, True, True)
        assert newest(rig, "GPS_RAW_INT").fix_type == ML.GPS_FIX_TYPE_3D_FIX
        assert of(rig.gcs_msgs, "GLOBAL_POSITION_INT")


def test_sensor_bits_say_what_the_vehicle_has(rig):
    rig.converge()
    rig.frames(30)
    status = newest(rig, "SYS_STATUS")
    for bit in (S.MAV_SYS_STATUS_SENSOR_3D_GYRO, S.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
                S.MAV_SYS_STATUS_SENSOR_3D_MAG, S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
                S.MAV_SYS_STATUS_SENSOR_GPS, S.MAV_SYS_STATUS_AHRS,
                S.MAV_SYS_STATUS_SENSOR_BATTERY):
        assert bits(status, bit) == (True, True, True), bit
    assert bits(status, S.MAV_SYS_STATUS_SENSOR_RC_RECEIVER) == (False, False, False)
    # no fence: none present, and no breach (MAVProxy warns of one without the health bit)
    assert bits(status, S.MAV_SYS_STATUS_GEOFENCE) == (False, False, True)
    assert bits(status, S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS) == (True, False, True)
    rig.command(ARM, 1)
    rig.frames(30)
    assert bits(newest(rig, "SYS_STATUS"), S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS) == \
        (True, True, True)
    rig.vehicle_alive = False  # the vehicle link goes: the IMU's sensors are not healthy
    rig.frames(40)
    (status,) = of(request(rig, "SYS_STATUS")[1], "SYS_STATUS")
    assert bits(status, S.MAV_SYS_STATUS_SENSOR_3D_GYRO) == (True, True, False)
    assert bits(status, S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)[2] is False


def test_prearm_is_healthy_exactly_when_arming_would_pass(rig):
    prearm = S.MAV_SYS_STATUS_PREARM_CHECK

    def healthy() -> bool:
        (status,) = of(request(rig, "SYS_STATUS")[1], "SYS_STATUS")
        assert bits(status, prearm)[:2] == (True, True)
        return bits(status, prearm)[2]

    def arms() -> bool:
        ok = rig.command(ARM, 1).result == ML.MAV_RESULT_ACCEPTED
        if ok:
            assert rig.command(ARM, 0).result == ML.MAV_RESULT_ACCEPTED
        return ok

    rig.frames(2)  # frames, but the estimator has not converged
    assert not healthy() and not arms()
    rig.converge()
    assert healthy() and arms()
    rig.pilot = (0, 0, 600, 0)  # throttle up
    rig.frame()
    assert not healthy() and not arms()
    rig.pilot = (0, 0, 0, 0)
    rig.frame()
    assert healthy() and arms()
    rig.command(ML.MAV_CMD_DO_SET_MODE, ML.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                CUSTOM_MODE[Mode.ALT_HOLD])
    assert rig.node.params.get("FS_BAT_MIN_V") < rig.node.battery.voltage
    rig.gcs.mav.param_set_send(1, 1, b"FS_BAT_MIN_V", 13.0, ML.MAV_PARAM_TYPE_REAL32)
    rig.poll_node()
    assert not healthy() and not arms()  # the battery below the arming minimum
    (bat,) = of(request(rig, "BATTERY_STATUS")[1], "BATTERY_STATUS")
    assert bat.charge_state == ML.MAV_BATTERY_CHARGE_STATE_LOW


# ---------------------------------------------------------------- the landed state, the state


def test_landed_state_through_a_take_off_and_a_landing(rig):
    rig.sticks = False
    assert rig.command(SET_INTERVAL, ML.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 100_000).result == \
        ML.MAV_RESULT_ACCEPTED
    rig.converge()
    rig.take_off(1.5)
    rig.frames_until(lambda: rig.node.supervisor.mode == Mode.ALT_HOLD, 400)
    rig.frames(50)
    assert rig.command(ML.MAV_CMD_NAV_LAND).result == ML.MAV_RESULT_ACCEPTED
    rig.frames_until(lambda: not rig.node.supervisor.armed, 600)
    rig.frames(20)
    states = [m.landed_state for m in of(rig.gcs_msgs, "EXTENDED_SYS_STATE")]
    seen = [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]]
    assert seen == [ML.MAV_LANDED_STATE_ON_GROUND, ML.MAV_LANDED_STATE_TAKEOFF,
                    ML.MAV_LANDED_STATE_IN_AIR, ML.MAV_LANDED_STATE_LANDING,
                    ML.MAV_LANDED_STATE_ON_GROUND]


def test_system_status_critical_in_a_failsafe_and_emergency_after_a_kill(rig):
    rig.take_off(1.5)
    rig.frames(55)
    assert newest(rig, "HEARTBEAT").system_status == ML.MAV_STATE_ACTIVE
    rig.gcs_alive = False  # the GCS goes quiet: after FS_GCS_TMO_S, the GCS failsafe
    rig.frames_until(lambda: rig.node.supervisor.gcs_failsafe, 400)
    rig.frames(55)
    assert newest(rig, "HEARTBEAT").system_status == ML.MAV_STATE_CRITICAL
    rig.gcs_alive = True
    rig.frames(55)
    assert newest(rig, "HEARTBEAT").system_status == ML.MAV_STATE_ACTIVE
    assert rig.command(ARM, 0, 21196).result == ML.MAV_RESULT_ACCEPTED  # the kill
    rig.frames(110)
    assert newest(rig, "HEARTBEAT").system_status == ML.MAV_STATE_EMERGENCY  # until re-armed
    rig.frames_until(lambda: rig.node.status(rig.node.now()).landed, 200)
    rig.pilot = (0, 0, 0, 0)  # throttle low to arm
    rig.frames(25)
    assert rig.command(ARM, 1).result == ML.MAV_RESULT_ACCEPTED
    rig.frames(55)
    assert newest(rig, "HEARTBEAT").system_status == ML.MAV_STATE_ACTIVE


def test_system_status_emergency_in_the_battery_failsafe(rig):
    rig.take_off(1.5)
    rig.gcs.mav.param_set_send(1, 1, b"FS_BAT_LND_V", 12.5, ML.MAV_PARAM_TYPE_REAL32)
    rig.frames_until(lambda: rig.node.supervisor.battery_failsafe, 400)  # low for FS_BAT_LOW_S
    rig.frames(55)
    assert rig.node.supervisor.mode == Mode.LAND
    assert newest(rig, "HEARTBEAT").system_status == ML.MAV_STATE_EMERGENCY
    (bat,) = of(request(rig, "BATTERY_STATUS")[1], "BATTERY_STATUS")
    assert bat.charge_state == ML.MAV_BATTERY_CHARGE_STATE_CRITICAL


# ---------------------------------------------------------------- STATUSTEXT


def test_a_long_statustext_arrives_in_chunks_and_is_put_back_together(rig):
    rig.frames(2)  # the ground station is heard: the node knows where to send
    text = "Rate refused: " + "x" * 120 + " the end"
    mark = len(rig.gcs_msgs)
    rig.node.ground.text(4, text)
    rig.node.ground.text(6, "short")
    rig.poll_node(rounds=1)
    chunks = of(rig.gcs_msgs[mark:], "STATUSTEXT")
    assert [m.chunk_seq for m in chunks[:-1]] == [0, 1, 2]
    assert len({m.id for m in chunks[:-1]}) == 1 and chunks[0].id != 0
    assert (chunks[-1].id, chunks[-1].text) == (0, "short")
    asm = wire.StatustextAssembler()
    assert [t for m in chunks if (t := asm.feed(m))] == [text, "short"]


def test_a_clock_that_goes_back_restarts_the_streams_at_once():
    """A new plant's clock starts at 0: each stream is due again one interval on, not once the
    new clock passes the time the old one had reached."""
    from companion.ground.streams import StreamSpec, _Stream
    st = _Stream(StreamSpec("ATTITUDE", 10.0, "EXTRA1"), 0.1, 0.0)
    sent = [t for t in (k * 0.02 for k in range(3000)) if st.due(t)]  # 60 s of frames
    assert len(sent) == pytest.approx(600, abs=2)
    after = [t for t in (k * 0.02 for k in range(50)) if st.due(t)]  # the new clock's first 1 s
    assert len(after) >= 9 and after[0] <= 0.12
