"""tlog recording: MAVProxy's format, both directions, read back by mavutil."""

import struct

import pytest
from pymavlink import mavutil

from mavhil.link import Codec, Signing, TlogWriter, mavlink2, open_link


def read_tlog(path):
    conn = mavutil.mavlink_connection(str(path))
    try:
        out = []
        for _ in range(10_000):
            m = conn.recv_match()
            if m is None:
                break
            out.append(m)
        return out
    finally:
        conn.close()


def test_codec_tlog_round_trip_both_directions(tmp_path):
    path = tmp_path / "flight.tlog"
    t = [1_700_000_000.0]
    with TlogWriter(path, clock=lambda: t[0]) as log:
        plant = Codec(1, 1)
        companion = Codec(1, 191, tlog=log)
        for k in range(5):
            t[0] += 0.02
            rx = companion.decode(plant.encode(plant.mav.highres_imu_encode(
                k * 20000, 0, 0, -9.81, 0, 0, 0, 0, 0, 0, 1013.0, 0, 0, 20.0, 0x1FFF)))
            assert len(rx) == 1
            companion.encode(companion.mav.hil_actuator_controls_encode(
                k * 20000, [0.5] * 4 + [0.0] * 12, 0, 1))
    data = path.read_bytes()
    (first_us,) = struct.unpack(">Q", data[:8])
    assert first_us == int(1_700_000_000.02 * 1e6) and data[8] == 0xFD
    msgs = read_tlog(path)
    assert [m.get_type() for m in msgs] == ["HIGHRES_IMU", "HIL_ACTUATOR_CONTROLS"] * 5
    assert [m.time_usec for m in msgs[::2]] == [k * 20000 for k in range(5)]
    assert [m.get_srcComponent() for m in msgs[:2]] == [1, 191]
    assert msgs[0]._timestamp == pytest.approx(1_700_000_000.02, abs=1e-6)


def test_link_tlog_with_signing_flushed_per_recv(tmp_path, closing, recv_until):
    path = tmp_path / "link.tlog"
    sig = Signing.from_passphrase("tlog")
    a = open_link("udpin:127.0.0.1:0", source_system=1, source_component=191, signing=sig,
                  tlog=path, timesync_period_s=None)
    closing(a)
    b = open_link(f"udpout:127.0.0.1:{a.local_address[1]}", source_system=1, source_component=1,
                  signing=Signing.from_passphrase("tlog"), timesync_period_s=None)
    closing(b)
    for k in range(3):
        b.mav.attitude_quaternion_send(k, 1, 0, 0, 0, 0, 0, 0)
    assert len(recv_until(a, 3)) == 3
    a.mav.heartbeat_send(mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    a.recv()                                 # the frame's recv flushes what was sent before it
    msgs = read_tlog(path)                   # readable while the link is still open
    assert [m.get_type() for m in msgs] == ["ATTITUDE_QUATERNION"] * 3 + ["HEARTBEAT"]
    a.close()
    assert len(read_tlog(path)) == 4
