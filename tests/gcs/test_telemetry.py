"""The telemetry model, fed real pymavlink messages with an injected clock."""

from __future__ import annotations

import math

import pytest

from gcs.telemetry import TelemetryModel
from mavhil.geometry import euler_to_quat


def test_attitude_target_position_battery_state(feed):
    m = TelemetryModel()
    m.update(feed.make("attitude", 0, 0.1, -0.2, 1.5, 0, 0, 0), 0.0)
    assert (m.roll, m.pitch, m.yaw) == pytest.approx((0.1, -0.2, 1.5), abs=1e-6)
    q = euler_to_quat(0.3, 0.05, 0.7)
    m.update(feed.make("attitude_quaternion", 0, *q, 0, 0, 0), 0.01)
    assert (m.roll, m.pitch, m.yaw) == pytest.approx((0.3, 0.05, 0.7), abs=1e-6)
    qt = euler_to_quat(-0.2, 0.1, 0.0)
    m.update(feed.make("attitude_target", 0, 0, qt, 0, 0, 0, 0.5), 0.02)
    assert (m.target_roll, m.target_pitch) == pytest.approx((-0.2, 0.1), abs=1e-6)
    # NED: altitude = -z, climb = -vz
    m.update(feed.make("local_position_ned", 0, 1, 2, -3.5, 0, 0, -0.4), 0.03)
    assert m.altitude == pytest.approx(3.5) and m.climb == pytest.approx(0.4)
    m.update(feed.make("sys_status", 0, 0, 0, 0, 11900, 1234, 77, 0, 0, 0, 0, 0, 0), 0.04)
    assert m.voltage == pytest.approx(11.9) and m.battery_pct == 77 and m.current == pytest.approx(12.34)
    cells = [4000, 4000, 4000] + [65535] * 7
    m.update(feed.make("battery_status", 0, 0, 0, 2500, cells, 500, -1, -1, 50), 0.05)
    assert m.voltage == pytest.approx(12.0) and m.battery_pct == 50
    m.update(feed.make("heartbeat", 2, 12, 128 | 1, 2, 4), 0.06)
    assert m.armed and m.mode == "ALT_HOLD"
    m.update(feed.make("heartbeat", 2, 12, 1, 6, 4), 0.07)
    assert not m.armed and m.mode == "LAND"


def test_mode_table_is_a_parameter(feed):
    m = TelemetryModel(mode_names={7: "ACRO"})
    m.update(feed.make("heartbeat", 2, 12, 0, 7, 4), 0.0)
    assert m.mode == "ACRO"


def test_motors_from_servo_raw_and_actuator_status(feed):
    m = TelemetryModel()
    m.update(feed.make("servo_output_raw", 0, 0, 1000, 1500, 2000, 1250, 0, 0, 0, 0), 0.0)
    assert m.motors == pytest.approx([0.0, 0.5, 1.0, 0.25])
    m.update(feed.make("actuator_output_status", 0, 3, [0.1, 0.2, 0.3] + [0.0] * 29), 0.1)
    assert m.motors == pytest.approx([0.1, 0.2, 0.3], abs=1e-6)


def test_log_newest_first_and_bounded(feed):
    m = TelemetryModel(log_size=3)
    for i in range(5):
        m.update(feed.make("statustext", 4, f"line {i}".encode()), float(i))
    m.update(feed.make("command_ack", 400, 4), 6.0)
    assert [e.text for e in m.log] == ["ACK ARM_DISARM: FAILED", "line 4", "line 3"]
    assert m.acked(400) == 4 and m.acked(400, since=7.0) is None


def test_named_value_float(feed):
    m = TelemetryModel()
    m.update(feed.make("named_value_float", 0, b"loop_ms", 3.2), 0.0)
    assert m.values["loop_ms"] == pytest.approx(3.2)


def test_params_echo_accepted_and_refused(feed):
    m = TelemetryModel()
    m.update(feed.make("param_value", b"ATT_KP", 4.5, 9, 2, 0), 0.0)
    m.update(feed.make("param_value", b"ATT_KD", 0.2, 9, 2, 1), 0.0)
    assert [p.name for p in m.sorted_params()] == ["ATT_KP", "ATT_KD"]
    m.note_param_set("ATT_KP", 5.0)
    assert m.params["ATT_KP"].requested == 5.0
    m.update(feed.make("param_value", b"ATT_KP", 5.0, 9, 2, 0), 1.0)
    p = m.params["ATT_KP"]
    assert p.value == 5.0 and p.accepted and not p.refused and p.requested is None
    m.note_param_set("ATT_KD", 99.0)
    m.update(feed.make("param_value", b"ATT_KD", 0.2, 9, 2, 1), 2.0)
    p = m.params["ATT_KD"]
    assert p.refused and not p.accepted and p.refused_value == 99.0 and p.value == pytest.approx(0.2)


def test_loss_from_sequence_gaps_rates_and_bytes(feed):
    m = TelemetryModel(stats_window_s=2.0)
    t = 0.0
    n_sent = n_drop = 0
    size = len(feed.make("attitude", 0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1).get_msgbuf())
    m = TelemetryModel(stats_window_s=2.0)
    for i in range(100):  # 50 Hz for 2 s, every 5th dropped: 20 % loss
        t = i * 0.02
        if i % 5 == 4:
            feed.drop("attitude", 0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1)
            n_drop += 1
        else:
            m.update(feed.make("attitude", 0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1), t)
            n_sent += 1
    h = m.link(t)
    # the first message has no predecessor; the last one dropped is not yet seen as a gap
    assert h.loss_pct == pytest.approx(100 * 19 / (19 + 80), abs=0.5)
    assert h.rates_hz["ATTITUDE"] == pytest.approx(80 / 1.98, rel=0.02)
    assert h.bytes_per_s == pytest.approx(80 * size / 1.98, rel=0.02)
    assert h.level == "amber"


def test_sequence_wraps_without_loss(feed):
    m = TelemetryModel()
    for i in range(600):
        m.update(feed.make("attitude", 0, 0, 0, 0, 0, 0, 0), i * 0.001)
    assert m.link(0.6).loss_pct == 0.0


def test_rtt_from_timesync_answer(feed):
    m = TelemetryModel()
    m.update(feed.make("timesync", 123, int(10.000 * 1e9)), 10.042)
    assert m.rtt_s == pytest.approx(0.042, abs=1e-6)
    # a request from the vehicle (tc1 = 0) is not an answer
    m.update(feed.make("timesync", 0, int(5e9)), 10.1)
    assert m.rtt_s == pytest.approx(0.042, abs=1e-6)


def test_link_levels_and_lost_after_one_second(feed):
    m = TelemetryModel()
    assert m.link(0.0).lost  # never heard anything
    for i in range(50):
        m.update(feed.make("heartbeat", 2, 12, 0, 1, 4), i * 0.02)
    t = 49 * 0.02
    assert m.link(t).level == "ok" and not m.link(t).lost
    assert m.link(t + 0.5).level == "amber"
    assert not m.link(t + 0.99).lost
    h = m.link(t + 1.01)
    assert h.lost and h.level == "red"
    m.update(feed.make("timesync", 1, int((t + 1.0) * 1e9)), t + 1.6)  # 0.6 s RTT
    assert m.link(t + 1.6).level == "red"


def test_plot_ring_buffers_keep_the_window(feed):
    m = TelemetryModel(plot_window_s=30.0)
    for i in range(50 * 40):  # 40 s at 50 Hz
        m.update(feed.make("attitude", 0, math.sin(i * 0.01), 0, 0, 0, 0, 0), i * 0.02)
    ring = m.plots["roll"]
    assert ring[-1][0] - ring[0][0] <= 30.0 + 1e-9
    assert ring[-1][0] - ring[0][0] > 29.0


def test_revisions_bump_only_changed_sections(feed):
    m = TelemetryModel()
    before = dict(m.rev)
    m.update(feed.make("local_position_ned", 0, 0, 0, -1, 0, 0, 0), 0.0)
    changed = {k for k in m.rev if m.rev[k] != before[k]}
    assert changed == {"position", "plots", "link"}


def test_other_systems_do_not_change_the_vehicle_state():
    from gcs_helpers import Feed

    m = TelemetryModel()
    other = Feed(sysid=42)
    m.update(other.make("heartbeat", 2, 12, 128, 1, 4), 0.0)
    assert not m.armed and m.stats.total == 1
