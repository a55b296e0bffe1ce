"""The telemetry model, fed real pymavlink messages with an injected clock."""

from __future__ import annotations

import math

import pytest

from gcs.telemetry import LinkReport, TelemetryModel
from mavhil import wire
from mavhil.link import Codec, LinkStats, Signing, key_from_passphrase
from mavhil.geometry import euler_to_quat

KEY = key_from_passphrase("console signing")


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
    m.update(feed.make("heartbeat", 2, 12, 1, 9, 4), 0.07)  # LAND: ArduCopter 9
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


def test_a_long_statustext_is_logged_whole_once_its_last_chunk_comes(feed):
    m = TelemetryModel()
    text = "Rate refused: GPS_RAW_INT at 50 Hz needs 21000 B/s of the link, over its 20000 " \
           "B/s budget"
    chunks = [feed.rx.parse_buffer(bytes(c.pack(feed.tx)))[0]
              for c in wire.statustext(feed.tx, 4, text, chunk_id=9)]
    assert len(chunks) == 2
    m.update(chunks[0], 1.0)
    assert not m.log
    m.update(chunks[1], 1.01)
    assert [(e.severity, e.text) for e in m.log] == [(4, text)]


def test_named_value_float(feed):
    m = TelemetryModel()
    m.update(feed.make("named_value_float", 0, b"loop_ms", 3.2), 0.0)
    assert m.values["loop_ms"] == pytest.approx(3.2)


def test_the_latency_source_from_named_value_int(feed):
    m = TelemetryModel()
    assert m.latency_source is None
    rev = m.rev["values"]
    m.update(feed.make("named_value_float", 0, b"lat_ms", 40.0), 0.0)
    m.update(feed.make("named_value_int", 0, b"lat_src", 3), 0.0)
    assert m.values["lat_ms"] == 40.0 and m.latency_source == "link"
    assert m.rev["values"] == rev + 2
    for code, name in enumerate(("none", "param", "plant", "link")):
        m.update(feed.make("named_value_int", 0, b"lat_src", code), 0.0)
        assert m.latency_source == name
    m.update(feed.make("named_value_int", 0, b"lat_src", 9), 0.0)  # a code from the future
    assert m.latency_source == "#9"
    m.update(feed.make("named_value_int", 0, b"other", 1), 0.0)
    assert m.latency_source == "#9"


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


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_loss_rates_and_bytes_from_the_link_layer_over_the_window():
    """A vehicle codec encodes 50 Hz ATTITUDE, every 5th packet lost on the way; the console's
    codec (socket-free mavhil.link.Codec) decodes the rest; 5 Hz reports of its LinkStats
    feed the model. After a 20 % loss burst and then a clean 2.5 s, the window forgets it."""
    clock = _Clock()
    tx = Codec(1, 1)
    rx = Codec(255, 190, stats=LinkStats(clock=clock, window_s=2.0), clock=clock)
    m = TelemetryModel(stats_window_s=2.0)
    size = len(tx.encode(tx.mav.attitude_encode(0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1)))
    for i in range(1, 201):  # 4 s at 50 Hz, lossy for the first 1.5 s
        clock.t = i * 0.02
        buf = tx.encode(tx.mav.attitude_encode(i, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1))
        if not (i % 5 == 0 and i <= 75):
            for msg in rx.decode(buf):
                m.update(msg, clock.t)
        if i % 10 == 0:
            m.update_link(LinkReport.from_stats(rx.stats), clock.t)
        if i == 100:  # t = 2 s: the window's base is the report at 0.2 s (8 in, 1 gap seen)
            h = m.link(clock.t)  # since then: 85 − 8 received, 15 − 1 gaps
            assert h.loss_pct == pytest.approx(100 * 14 / (14 + 77))
            assert h.level == "amber"
    h = m.link(clock.t)
    assert h.loss_pct == 0.0 and h.level == "ok"
    assert h.rates_hz["ATTITUDE"] == pytest.approx(50.0, rel=0.02)
    assert h.bytes_per_s == pytest.approx(50 * size, rel=0.02)
    assert h.received == 200 - 15 and h.rtt_s is None


def test_rtt_from_the_link_report():
    m = TelemetryModel()
    stats = LinkStats(clock=lambda: 0.0)
    assert LinkReport.from_stats(stats).rtt_s is None  # no TIMESYNC answer yet
    stats.rtt_s, stats.rtt_min_s, stats.timesync_samples = 0.042, 0.040, 3
    m.update_link(LinkReport.from_stats(stats, signing=True), 10.0)
    assert m.rtt_s == pytest.approx(0.042) and m.link(10.0).rtt_s == pytest.approx(0.042)
    assert m.report.signing and m.report.rtt_min_s == pytest.approx(0.040)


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
    m.update(feed.make("heartbeat", 2, 12, 0, 1, 4), t + 1.6)
    assert m.link(t + 1.6).level == "ok"
    m.update_link(LinkReport(rtt_s=0.6), t + 1.6)  # 0.6 s RTT
    assert m.link(t + 1.6).level == "red"
    m.update_link(LinkReport(rtt_s=0.2), t + 1.6)
    assert m.link(t + 1.6).level == "amber"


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
    assert changed == {"position", "plots"}


def test_other_systems_do_not_change_the_vehicle_state():
    from gcs_helpers import Feed

    m = TelemetryModel()
    other = Feed(sysid=42)
    m.update(other.make("heartbeat", 2, 12, 128, 1, 4), 0.0)
    assert not m.armed and m.received == 1


def test_each_links_signing_signed_unsigned_or_rejected(feed):
    """The link panel's words for the GCS link (this console's, plus what the companion's GCS
    links refused) and for the vehicle link (as the companion says: sign_veh)."""
    m = TelemetryModel()
    m.update(feed.make("heartbeat", 2, 12, 0, 1, 4), 0.0)
    h = m.link(0.0)
    assert (h.gcs_signing, h.vehicle_signing) == ("unsigned", None)  # not said yet
    m.update(feed.make("named_value_int", 0, b"sign_veh", -1), 0.1)
    m.update(feed.make("named_value_int", 0, b"sign_gcs", -1), 0.1)
    assert (m.link(0.1).gcs_signing, m.link(0.1).vehicle_signing) == ("unsigned", "unsigned")
    signed = Codec(1, 1, Signing(KEY))
    rx = Codec(255, 190, Signing(KEY))
    for msg in rx.decode(signed.encode(signed.mav.named_value_int_encode(0, b"sign_veh", 0))
                         + signed.encode(signed.mav.named_value_int_encode(0, b"sign_gcs", 0))):
        m.update(msg, 0.2)
    assert (m.link(0.2).gcs_signing, m.link(0.2).vehicle_signing) == ("signed", "signed")
    m.update_link(LinkReport(signature_errors=2, signing=True), 0.3)  # this console refused 2
    for msg in rx.decode(signed.encode(signed.mav.named_value_int_encode(0, b"sign_gcs", 3))
                         + signed.encode(signed.mav.named_value_int_encode(0, b"sign_veh", 4))):
        m.update(msg, 0.4)
    h = m.link(0.4)
    assert (h.gcs_signing, h.vehicle_signing) == ("signing rejected 5", "signing rejected 4")
