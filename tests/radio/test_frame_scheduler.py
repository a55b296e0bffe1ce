"""The plant's priority scheduler (sitl/scheduler.py) at 57600 baud, with real MAVLink 2 sizes."""

from __future__ import annotations

import math

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from mavhil.errors import ConfigError
from sitl.radio import Channel, ChannelConfig
from sitl.scheduler import DEFAULT_STREAMS, ONESHOT, FrameScheduler, StreamSpec

T = 0.02
RATE = 57600 / 10  # B/s


class Encoder:
    """Encodes the newest value of each stream with pymavlink, as the plant's endpoint will."""

    def __init__(self):
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.t = 0.0
        self.calls = 0

    def __call__(self, name: str) -> bytes:
        self.calls += 1
        us = int(self.t * 1e6)
        k = int(round(self.t / T))
        s = math.sin(self.t)
        m = mavlink
        if name == "HIGHRES_IMU":
            msg = m.MAVLink_highres_imu_message(us, 0.1 * s, -0.2, -9.81, 0.01, -0.02, 0.03 * s,
                                                0.21, 0.01, 0.42, 1013.25 - s, 0.0, 12.3, 25.0,
                                                0x1FFF, 0)
        elif name == "ATTITUDE_QUATERNION":
            msg = m.MAVLink_attitude_quaternion_message(us // 1000, 0.999, 0.01 * s, 0.02, 0.03,
                                                        0.1, 0.2 * s, 0.3, [0, 0, 0, 0])
        elif name == "DISTANCE_SENSOR":
            msg = m.MAVLink_distance_sensor_message(us // 1000, 20, 400, 150 + k % 7, 1, 0, 25,
                                                    255, 0, 0, [0, 0, 0, 0], 0)
        elif name == "GPS_RAW_INT":
            msg = m.MAVLink_gps_raw_int_message(us, 3, 473977000 + k, 85455000, 500000, 100, 150,
                                                10, 9000, 10)
        elif name == "BATTERY_STATUS":
            msg = m.MAVLink_battery_status_message(0, 1, 1, 2500, [12600] + [65535] * 9, -1000,
                                                   -1, -1, 80, 0, 0, [0, 0, 0, 0], 0, 0)
        elif name == "RADIO_STATUS":
            msg = m.MAVLink_radio_status_message(180, 180, 90, 40, 40, 0, 0)
        elif name == "HEARTBEAT":
            msg = m.MAVLink_heartbeat_message(2, 0, 0, 0, 4, 3)
        elif name == "RAW_RPM":
            # one RAW_RPM per motor (ESC_STATUS is not in this pymavlink's common dialect)
            return b"".join(m.MAVLink_raw_rpm_message(i, 5000.0 + k).pack(self.mav)
                            for i in range(4))
        else:
            raise KeyError(name)
        return msg.pack(self.mav)


def sizes() -> dict[str, int]:
    enc = Encoder()
    enc.t = 12.345
    return {s.name: len(enc(s.name)) for s in DEFAULT_STREAMS}


def test_imu_plus_attitude_exceed_a_57600_frame():
    s = sizes()
    # MAVLink 2: 10-byte header + 2-byte CRC + the payload with trailing zeros trimmed
    assert s["HIGHRES_IMU"] == 12 + 62          # fields_updated 0x1FFF, id 0 trimmed
    assert s["ATTITUDE_QUATERNION"] == 12 + 32  # repr_offset_q zeros trimmed
    assert s["HIGHRES_IMU"] + s["ATTITUDE_QUATERNION"] > RATE / 50 == pytest.approx(115.2)


def fly(seconds: float, bytes_per_s: float | None, streams=DEFAULT_STREAMS, channel=None):
    enc = Encoder()
    sched = FrameScheduler(streams, frame_rate=50.0, bytes_per_s=bytes_per_s)
    per_frame = []
    delivered = []
    for k in range(int(round(seconds / T))):
        t = k * T
        enc.t = t
        out = sched.plan(t, enc)
        per_frame.append(out)
        if channel is not None:
            for _, packet in out:
                channel.send(packet, t)
            while (d := channel.next_due()) is not None and d < t + T:  # exact arrival times
                delivered.extend((d, p) for p in channel.receive(d))
    return sched, per_frame, delivered


def test_57600_keeps_imu_every_frame_and_defers_the_rest():
    seconds = 60.0
    frames = int(seconds / T)
    sched, per_frame, _ = fly(seconds, RATE)
    st = sched.stats
    # IMU: every frame, first in the frame, never deferred
    assert st["HIGHRES_IMU"].sent == frames and st["HIGHRES_IMU"].deferred == 0
    assert all(out[0][0] == "HIGHRES_IMU" for out in per_frame)
    # the attitude stream cannot keep 50 Hz: decimated, and the statistics say so
    att = st["ATTITUDE_QUATERNION"]
    assert att.skipped > 0 and att.deferred > 0 and att.sent + att.skipped == att.due == frames
    assert 10.0 < att.sent / seconds < 40.0
    # the others are late (aged priority) but none starves: each gets at least half its rate,
    # and the slow ones (≤ 5 Hz) their full rate
    for spec in DEFAULT_STREAMS[2:]:
        s = st[spec.name]
        assert s.sent >= 0.45 * s.due and s.sent + s.skipped == s.due, spec.name
        if spec.rate_hz <= 5.0:
            assert s.sent >= s.due - 1, spec.name
        assert s.max_wait_frames <= 10, spec.name
    assert sum(s.deferred for s in st.values()) > 0
    # never more than the radio carries: long-run rate, and any 1 s window up to one bucket
    assert sched.bytes_sent <= RATE * seconds + sched.capacity
    per = np.array([sum(len(p) for _, p in out) for out in per_frame])
    window = np.convolve(per, np.ones(50, dtype=int), mode="valid")
    assert window.max() <= RATE + sched.capacity
    assert sched.bytes_sent / seconds == pytest.approx(RATE, rel=0.02)  # and uses the link


def test_scheduled_stream_through_a_57600_channel_neither_overflows_nor_lags():
    ch = Channel(ChannelConfig(baud=57600, queue_bytes=2048), np.random.default_rng(0))
    sched, per_frame, delivered = fly(30.0, RATE, channel=ch)
    assert ch.stats.dropped_overflow == 0
    assert ch.stats.max_queue_bytes <= sched.capacity + 1e-9
    # read the MAVLink 2 frame header (msgid at bytes 7..9) and time_usec (first payload field)
    imu_times = []
    for t, p in delivered:
        assert p[0] == mavlink.PROTOCOL_MARKER_V2
        if int.from_bytes(p[7:10], "little") == mavlink.MAVLINK_MSG_ID_HIGHRES_IMU:
            imu_times.append((t, int.from_bytes(p[10:18], "little") * 1e-6))
    assert len(imu_times) >= int(30.0 / T) - 3  # all but the last frames' IMUs, in flight
    # sample to arrival: its own serialisation (74 B: 12.8 ms) plus what was queued ahead of
    # it, at most the bucket's excess over one frame, C - rT bytes
    lag = np.array([t - ts for t, ts in imu_times])
    own = 74 / RATE
    assert lag.min() == pytest.approx(own, abs=2e-6)
    assert lag.max() <= own + (sched.capacity - RATE * T) / RATE + 2e-6
    print(f"IMU lag over a 57600 link: mean {lag.mean() * 1e3:.1f} ms, max {lag.max() * 1e3:.1f} ms")


def test_unlimited_bandwidth_sends_everything_at_its_rate():
    sched, _, _ = fly(10.0, None)
    for spec in DEFAULT_STREAMS:
        s = sched.stats[spec.name]
        assert s.deferred == s.skipped == 0 and s.sent == s.due
        expected = 500 if spec.rate_hz is None else 10.0 * spec.rate_hz
        assert s.sent == expected, spec.name


def test_deferred_message_is_encoded_when_sent_not_when_due():
    # one 100 B stream at 10 Hz behind an 80 B essential stream, 120 B a frame: the slow
    # stream waits for credit, then goes out with the value current at that frame
    streams = (StreamSpec("A", 0, None, essential=True), StreamSpec("B", 1, 10.0))
    sched = FrameScheduler(streams, frame_rate=50.0, bytes_per_s=6000.0)
    encoded_at = []

    def encode(name: str) -> bytes:
        encoded_at.append((name, frame))
        return bytes(80 if name == "A" else 100)

    sent_b = []
    for frame in range(50):
        out = sched.plan(frame * T, encode)
        assert out[0][0] == "A"
        sent_b += [frame for n, _ in out if n == "B"]
    assert sched.stats["A"].sent == 50
    assert sched.stats["B"].sent == 10 and sched.stats["B"].skipped == 0
    assert sched.stats["B"].deferred > 0
    # B falls due at frames 0, 5, 10, ...; sent at or after that, before the next one
    assert all(5 * i <= f < 5 * i + 5 for i, f in enumerate(sent_b))
    # encoded only when sent, plus once at frame 0 to learn its size
    assert [f for n, f in encoded_at if n == "B"] == [0] + sent_b


def test_pending_stream_is_replaced_not_queued():
    # the budget fits only the essential stream: B falls due each frame and is never sent
    streams = (StreamSpec("A", 0, None, essential=True), StreamSpec("B", 1, None))
    sched = FrameScheduler(streams, frame_rate=50.0, bytes_per_s=50 * 60.0, burst_frames=1.0)
    calls = []
    for k in range(20):
        sched.plan(k * T, lambda n: calls.append(n) or bytes(60 if n == "A" else 200))
    b = sched.stats["B"]
    # B (200 B) needs C = 60 + 200 B of credit, which A's 60 B a frame never leaves
    assert b.sent == 0 and b.due == 20 and b.skipped == 19 and b.deferred == 20
    assert calls.count("B") == 1  # encoded once to learn its size, then skipped unencoded
    assert sched.pending() == ["B"]


def test_oneshots_share_the_budget_and_are_counted():
    sched = FrameScheduler(DEFAULT_STREAMS, frame_rate=50.0, bytes_per_s=RATE)
    enc = Encoder()
    tsync = mavlink.MAVLink_timesync_message(0, 123).pack(enc.mav)
    got = 0
    for k in range(100):
        enc.t = k * T
        if k % 10 == 0:
            sched.push(tsync, priority=0)
        out = sched.plan(k * T, enc)
        assert out[0][0] == "HIGHRES_IMU"
        got += sum(n == ONESHOT for n, _ in out)
    assert got == 10 and sched.stats[ONESHOT].sent == 10
    assert sched.stats[ONESHOT].max_wait_frames <= 3
    for _ in range(20):
        sched.push(b"x" * 10)
    assert sched.oneshot_dropped == 4


def test_scheduler_is_deterministic():
    a = fly(5.0, RATE)[1]
    b = fly(5.0, RATE)[1]
    assert a == b


def test_bad_scheduler_settings():
    with pytest.raises(ConfigError):
        FrameScheduler([StreamSpec("A", 0), StreamSpec("A", 1)])
    with pytest.raises(ConfigError):
        FrameScheduler(DEFAULT_STREAMS, bytes_per_s=0.0)
    with pytest.raises(ConfigError):
        StreamSpec("A", 0, rate_hz=-1.0)
