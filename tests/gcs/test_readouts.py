"""The readouts a pilot expects, from the standard messages a vehicle sends (fed to the
telemetry model as pymavlink messages): position and ground speed, the altitude target, battery
charge and time left, the radio, take-off / landing / crash, and what changed while the link
was down."""

from __future__ import annotations

import math

import pytest

from gcs.battery import TimeLeft, cells_of, lipo_percent
from gcs.flight_events import FlightEvents
from gcs.telemetry import TelemetryModel
from mavhil.contract import RADIO_LOSS


def test_position_only_with_a_position_estimate(feed):
    m = TelemetryModel()
    m.update(feed.make("local_position_ned", 0, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0), 0.0)
    assert not m.has_position(0.0) and m.ground_speed(0.0) is None  # altitude only
    m.update(feed.make("local_position_ned", 0, 3.0, -4.0, -2.0, 0.3, 0.4, 0.0), 0.1)
    assert m.has_position(0.1)
    assert (m.north, m.east) == pytest.approx((3.0, -4.0))
    assert m.ground_speed(0.1) == pytest.approx(0.5)
    m.update(feed.make("vfr_hud", 0.0, 1.25, 90, 50, 12.0, 0.1), 0.2)
    assert m.ground_speed(0.2) == pytest.approx(1.25)  # the vehicle's own figure first


def test_global_position_int_means_a_position_estimate(feed):
    m = TelemetryModel()
    m.update(feed.make("local_position_ned", 0, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0), 0.0)
    m.update(feed.make("global_position_int", 0, 473977420, 85455940, 490000, 2000, 0, 0, 0,
                       9000), 0.5)
    assert m.has_position(0.5) and not m.has_position(10.0)
    m.update(feed.make("home_position", 473977420, 85455940, 488000, 0, 0, 0, [1, 0, 0, 0],
                       0, 0, 0), 0.6)
    assert m.home == pytest.approx((47.397742, 8.545594, 488.0))


def test_altitude_target_from_position_target(feed):
    m = TelemetryModel()
    ignore_z = 4
    m.update(feed.make("position_target_local_ned", 0, 1, 0b110111111011, math.nan, math.nan,
                       -2.5, 0, 0, 0, 0, 0, 0, 0, 0), 0.0)
    assert m.altitude_target == pytest.approx(2.5)
    m.update(feed.make("position_target_local_ned", 0, 1, ignore_z, 0, 0, -9.0, 0, 0, 0, 0, 0,
                       0, 0, 0), 0.1)
    assert m.altitude_target == pytest.approx(2.5)  # z ignored by its type_mask


def test_battery_charge_reported_or_estimated_and_time_left(feed):
    m = TelemetryModel()
    m.update(feed.make("sys_status", 0, 0, 0, 0, 12600, -1, -1, 0, 0, 0, 0, 0, 0), 0.0)
    assert m.battery_estimated and m.battery_pct == pytest.approx(100.0)
    m.update(feed.make("sys_status", 0, 0, 0, 0, 11550, -1, -1, 0, 0, 0, 0, 0, 0), 1.0)
    assert m.battery_pct == pytest.approx(55.0)  # 3.85 V a cell
    m.update(feed.make("sys_status", 0, 0, 0, 0, 11550, 1200, 64, 0, 0, 0, 0, 0, 0), 2.0)
    assert not m.battery_estimated and m.battery_pct == 64.0
    cells = [4000, 4000, 4000] + [65535] * 7
    m.update(feed.make("battery_status", 0, 0, 0, 2500, cells, 500, -1, -1, 50, 420), 3.0)
    assert m.battery_pct == 50 and m.battery_time_left_s == 420.0


def test_time_left_from_the_fall_of_the_charge(feed):
    m = TelemetryModel()
    m.update(feed.make("heartbeat", 2, 12, 128 | 1, 2, 4), 0.0)  # armed
    for k in range(31):  # 80 % falling 0.1 %/s for 30 s
        m.update(feed.make("sys_status", 0, 0, 0, 0, 11800, 1000, 80 - k // 10, 0, 0, 0, 0, 0,
                           0), float(k))
        if k < 19:
            assert m.battery_time_left_s is None  # not 20 s of readings yet
    assert m.battery_time_left_s == pytest.approx(77.0 / 0.1, rel=0.1)


def test_lipo_curve_and_cells():
    assert cells_of(12.6) == 3 and cells_of(9.9) == 3 and cells_of(16.8) == 4
    assert lipo_percent(3 * 4.2) == 100.0 and lipo_percent(3 * 3.2, cells=3) == 0.0
    assert lipo_percent(3.73, cells=1) == pytest.approx(20.0)
    t = TimeLeft(window_s=60, min_span_s=20)
    assert all(t.update(k, 50.0) is None for k in range(30))  # not falling: none


def test_radio_figures_and_the_companions_radio_loss(feed):
    m = TelemetryModel()
    m.update(feed.make("radio_status", 150, 160, 90, 40, 40, 17, 0), 0.0)
    assert (m.radio.rssi, m.radio.remrssi, m.radio.rxerrors, m.radio.txbuf) == (150, 160, 17, 90)
    m.update(feed.make("named_value_float", 0, RADIO_LOSS.encode(), 19.5), 0.1)
    assert m.radio_loss_pct == pytest.approx(19.5)


def test_take_off_landing_and_crash_from_the_altitude():
    ev = FlightEvents()
    assert ev.update(0.0, 0.0, 0.0) is None
    assert ev.update(0.1, 0.6, 1.0).kind == "takeoff"
    assert ev.update(1.0, 0.25, -0.4) is None
    landed = ev.update(1.1, 0.1, -0.3)
    assert landed.kind == "landing" and landed.speed == pytest.approx(0.4)
    ev.update(2.0, 3.0, 1.0)
    ev.update(2.5, 1.0, -5.2)
    crash = ev.update(2.6, 0.0, 0.0)  # the report after the impact: the descent before it
    assert crash.kind == "crash" and crash.speed == pytest.approx(5.2)
    assert "CRASH" in crash.text


def test_a_crash_is_logged_and_kept(feed):
    m = TelemetryModel()
    for k, (z, vz) in enumerate([(0, 0), (-2.0, 0), (-1.0, 5.2), (0.0, 0.0)]):
        m.update(feed.make("local_position_ned", 0, 0, 0, z, 0, 0, vz), 0.1 * k)
    assert [e.kind for e in m.events] == ["takeoff", "crash"]
    assert m.log[0].text.startswith("CRASH") and m.log[0].severity == 2


def test_what_changed_while_the_link_was_down_is_said(feed):
    m = TelemetryModel(lost_after_s=1.0)
    m.update(feed.make("heartbeat", 2, 12, 128 | 1, 2, 4), 0.0)  # armed ALT_HOLD
    m.update(feed.make("heartbeat", 2, 12, 1, 2, 4), 12.0)  # 12 s later: disarmed
    assert m.log[0].text == "disarmed while the link was down (12 s; was ARMED ALT_HOLD)"
    assert m.last_reason is m.log[0]


def test_the_last_failsafe_text_is_kept_as_the_reason(feed):
    m = TelemetryModel()
    m.update(feed.make("statustext", 2, b"GCS link lost: level, hold altitude"), 0.0)
    m.update(feed.make("statustext", 6, b"estimator ok"), 1.0)
    assert m.last_reason.text == "GCS link lost: level, hold altitude"
    m.update(feed.make("statustext", 6, b"Landed: disarmed"), 2.0)
    assert m.last_reason.text == "Landed: disarmed"


def test_landed_state_and_system_status(feed):
    m = TelemetryModel()
    m.update(feed.make("extended_sys_state", 0, 2), 0.0)
    assert m.landed_text == "in air"
    m.update(feed.make("heartbeat", 2, 12, 128 | 1, 2, 5), 0.0)
    assert m.state_word == "CRITICAL"


def test_re_arming_clears_the_last_disarms_reason(feed):
    """The reason the vehicle last disarmed is the news until it is armed again."""
    m = TelemetryModel()
    m.update(feed.make("heartbeat", 2, 12, 1, 2, 4), 0.0)  # disarmed
    m.update(feed.make("statustext", 2, b"Crash: disarmed"), 0.5)
    assert m.last_reason.text == "Crash: disarmed"
    m.update(feed.make("heartbeat", 2, 12, 128 | 1, 2, 4), 1.0)  # armed
    assert m.last_reason is None
    m.update(feed.make("statustext", 2, b"GCS link lost: level, hold altitude"), 2.0)
    assert m.last_reason.text.startswith("GCS link lost")  # one while armed is kept


def test_the_altitude_target_shows_only_in_a_mode_that_holds_one_and_heading_is_0_to_359(feed):
    from gcs.widgets import attitude_figures
    from mavhil.contract import CUSTOM_MODE, Mode
    m = TelemetryModel()
    m.update(feed.make("heartbeat", 2, 12, 128 | 1, CUSTOM_MODE[Mode.ALT_HOLD], 4), 0.0)
    m.update(feed.make("named_value_float", 0, b"alt_sp", 1.5), 0.0)
    m.update(feed.make("attitude", 0, 0.0, 0.0, math.radians(359.7), 0, 0, 0), 0.0)
    rows = {label.strip(): value for label, value, _ in attitude_figures(m, 0.0)}
    assert "tgt  1.50 m" in rows["ALT"] and rows["HDG"].startswith("    0° N")
    m.update(feed.make("heartbeat", 2, 12, 128 | 1, CUSTOM_MODE[Mode.ATTITUDE], 4), 0.1)
    rows = {label.strip(): value for label, value, _ in attitude_figures(m, 0.1)}
    assert rows["ALT"].endswith("tgt — m"), rows["ALT"]
