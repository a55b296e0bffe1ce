"""The GCS link's messages (mavhil/wire.py): SI in, MAVLink units out, through real packets."""

from __future__ import annotations

import math

import pytest

from mavhil import __version__, wire
from mavhil.dialect import mavlink2 as M
from mavhil.measurements import BatterySample

HOME = wire.Home()


@pytest.fixture
def mav():
    return M.MAVLink(None, srcSystem=1, srcComponent=1)


def through_wire(mav, *msgs):
    rx = M.MAVLink(None)
    return rx.parse_buffer(b"".join(bytes(m.pack(mav)) for m in msgs))


def test_global_position_in_dege7_mm_and_cm_s(mav):
    (back,) = through_wire(mav, wire.global_position_int(
        mav, 12.34, (10.0, -5.0, -3.0), (1.0, -2.0, -0.5), math.radians(-90.0), HOME))
    assert back.time_boot_ms == 12340
    assert (back.lat, back.lon, back.alt) == HOME.to_geodetic((10.0, -5.0, -3.0))
    assert back.alt == round((HOME.alt_m + 3.0) * 1000)  # AMSL
    assert back.relative_alt == 3000  # above home
    assert (back.vx, back.vy, back.vz) == (100, -200, -50)  # NED
    assert back.hdg == 27000  # west
    (back,) = through_wire(mav, wire.global_position_int(mav, 0.0, (0, 0, 0), (0, 0, 0), None,
                                                          HOME, up=1.25))
    assert back.hdg == 65535 and back.relative_alt == 1250


def test_home_position_is_the_origin_of_the_local_frame(mav):
    (back,) = through_wire(mav, wire.home_position(mav, HOME))
    assert back.latitude == round(HOME.lat_deg * 1e7)
    assert back.longitude == round(HOME.lon_deg * 1e7)
    assert back.altitude == round(HOME.alt_m * 1000)
    assert (back.x, back.y, back.z) == (0.0, 0.0, 0.0)
    assert all(math.isnan(c) for c in back.q)


def test_altitude_amsl_local_and_what_is_not_known(mav):
    (back,) = through_wire(mav, wire.altitude(mav, 2.0, 1.5, HOME))
    assert back.time_usec == 2_000_000
    assert back.altitude_amsl == pytest.approx(HOME.alt_m + 1.5)
    assert back.altitude_monotonic == pytest.approx(HOME.alt_m + 1.5)
    assert back.altitude_local == back.altitude_relative == pytest.approx(1.5)
    assert math.isnan(back.altitude_terrain) and back.bottom_clearance == -1.0
    (back,) = through_wire(mav, wire.altitude(mav, 2.0, 1.5, HOME, baro_altitude=480.0,
                                              terrain=1.4, clearance=1.45))
    assert back.altitude_monotonic == pytest.approx(480.0)
    assert back.altitude_terrain == pytest.approx(1.4)
    assert back.bottom_clearance == pytest.approx(1.45)


def test_vfr_hud(mav):
    (back,) = through_wire(mav, wire.vfr_hud(mav, (3.0, 4.0, 0.0), math.radians(359.7), 0.456,
                                             490.0, 0.5))
    assert back.groundspeed == pytest.approx(5.0) and back.airspeed == pytest.approx(5.0)
    assert back.heading == 0 and back.throttle == 46
    assert back.alt == pytest.approx(490.0) and back.climb == pytest.approx(0.5)


def test_sys_status_battery_in_mv_ca_and_percent(mav):
    bat = BatterySample(1.0, 11.1, 12.34, 0.756)
    (back,) = through_wire(mav, wire.sys_status(mav, 7, 5, 3, 0.25, bat))
    assert (back.onboard_control_sensors_present, back.onboard_control_sensors_enabled,
            back.onboard_control_sensors_health) == (7, 5, 3)
    assert back.load == 250
    assert (back.voltage_battery, back.current_battery, back.battery_remaining) == (11100, 1234, 76)
    (back,) = through_wire(mav, wire.sys_status(mav, 0, 0, 0, 0.0, None))
    assert (back.voltage_battery, back.current_battery, back.battery_remaining) == (65535, -1, -1)
    unknown = BatterySample(1.0, 11.0, 1.0, math.nan)  # no remaining charge said
    (back,) = through_wire(mav, wire.sys_status(mav, 0, 0, 0, 0.0, unknown))
    assert back.battery_remaining == -1


def test_battery_status_time_remaining_and_charge_state(mav):
    bat = BatterySample(1.0, 11.1, 10.0, 0.5)
    (back,) = through_wire(mav, wire.battery_status(mav, bat, 3, 754.4,
                                                    M.MAV_BATTERY_CHARGE_STATE_LOW))
    assert back.voltages[:4] == [3700, 3700, 3700, 65535] and back.current_battery == 1000
    assert back.battery_remaining == 50 and back.time_remaining == 754
    assert back.charge_state == M.MAV_BATTERY_CHARGE_STATE_LOW
    (back,) = through_wire(mav, wire.battery_status(mav, bat, 3))
    assert back.time_remaining == 0 and back.charge_state == 0
    (back,) = through_wire(mav, wire.battery_status(mav, BatterySample(1, 11, 1, math.nan), 3))
    assert back.battery_remaining == -1


def test_message_interval_in_us_off_and_unavailable(mav):
    got = through_wire(mav, wire.message_interval(mav, 33, 0.2),
                       wire.message_interval(mav, 33, None),
                       wire.message_interval(mav, 999, 0.2, available=False))
    assert [(m.message_id, m.interval_us) for m in got] == [(33, 200000), (33, -1), (999, 0)]


@pytest.mark.parametrize("text, expected", [
    ("0.1.0", (0, 1, 0, M.FIRMWARE_VERSION_TYPE_OFFICIAL)),
    ("1.2.3.dev4", (1, 2, 3, M.FIRMWARE_VERSION_TYPE_DEV)),
    ("2.0rc1", (2, 0, 0, M.FIRMWARE_VERSION_TYPE_RC)),
    ("3.1b2", (3, 1, 0, M.FIRMWARE_VERSION_TYPE_BETA)),
    ("3.1a2", (3, 1, 0, M.FIRMWARE_VERSION_TYPE_ALPHA)),
    ("1.0.0+local", (1, 0, 0, M.FIRMWARE_VERSION_TYPE_OFFICIAL)),
])
def test_firmware_version_bytes(text, expected):
    v = wire.firmware_version(text)
    assert (v >> 24, (v >> 16) & 255, (v >> 8) & 255, v & 255) == expected


def test_autopilot_version_carries_the_package_version(mav):
    caps = M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    (back,) = through_wire(mav, wire.autopilot_version(mav, caps, __version__))
    assert back.capabilities == caps
    assert back.flight_sw_version == wire.firmware_version(__version__)
    assert back.uid == 0 and back.vendor_id == 0


def test_a_short_statustext_is_one_message_with_id_zero(mav):
    (msg,) = wire.statustext(mav, 4, "Armed in ALT_HOLD", chunk_id=7)
    (back,) = through_wire(mav, msg)
    assert (back.id, back.chunk_seq, back.text) == (0, 0, "Armed in ALT_HOLD")
    assert wire.StatustextAssembler().feed(back) == "Armed in ALT_HOLD"


@pytest.mark.parametrize("length", [51, 100, 149, 150, 260])
def test_a_long_statustext_goes_in_chunks_and_comes_back_whole(mav, length):
    text = "".join(chr(ord("a") + i % 26) for i in range(length))
    msgs = wire.statustext(mav, 2, text, chunk_id=513)
    back = through_wire(mav, *msgs)
    assert all(m.id == 513 and m.severity == 2 for m in back)
    assert [m.chunk_seq for m in back] == list(range(len(back)))
    assert all(len(m.text) == 50 for m in back[:-1]) and len(back[-1].text) < 50
    assert len(back) == length // 50 + 1  # a text filling its last chunk gets an empty one
    asm = wire.StatustextAssembler()
    got = [asm.feed(m) for m in back]
    assert got[:-1] == [None] * (len(back) - 1) and got[-1] == text


def test_chunks_of_two_texts_interleaved_and_one_lost(mav):
    a = through_wire(mav, *wire.statustext(mav, 4, "A" * 120, chunk_id=1))
    b = through_wire(mav, *wire.statustext(mav, 4, "B" * 70, chunk_id=2))
    asm = wire.StatustextAssembler()
    assert [asm.feed(m) for m in (a[0], b[0], a[1], b[1])] == [None, None, None, "B" * 70]
    assert asm.feed(a[2]) == "A" * 120
    c = through_wire(mav, *wire.statustext(mav, 4, "C" * 120, chunk_id=3))
    assert [asm.feed(m) for m in (c[0], c[2])] == [None, "C" * 50 + "…" + "C" * 20]


def test_a_statustext_outside_ascii_and_a_bad_id(mav):
    (back,) = through_wire(mav, *wire.statustext(mav, 6, "tilt 5°"))
    assert back.text == "tilt 5?"
    with pytest.raises(ValueError, match="1..65535"):
        wire.statustext(mav, 6, "x" * 60, chunk_id=0)
