"""Codec: MAVLink 2 on the wire, round trips, CRC errors counted, resynchronisation, loss."""

import random

import pytest

from mavhil.link import Codec, LinkStats, mavlink2


def imu(mav, t_us=20000):
    return mav.highres_imu_encode(t_us, 0.1, -0.2, -9.81, 0.01, 0.02, -0.03, 0.2, 0.0, 0.4,
                                  1013.25, 0.0, 0.0, 25.0, 0x1FFF)


def att(mav, t_ms=20):
    return mav.attitude_quaternion_encode(t_ms, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3)


def test_wire_is_mavlink2_with_our_ids_and_sequence():
    c = Codec(1, 1)
    bufs = [c.encode(imu(c.mav)) for _ in range(300)]
    assert all(b[0] == 0xFD for b in bufs)
    assert all(b[5] == 1 and b[6] == 1 for b in bufs)            # sysid, compid
    assert [b[4] for b in bufs[:3]] == [0, 1, 2]
    assert bufs[256][4] == 0                                     # sequence wraps at 256
    assert c.stats.packets_out == 300 and c.stats.bytes_out == sum(map(len, bufs))


def test_send_helpers_go_through_the_codec():
    c = Codec(1, 1)
    c.mav.heartbeat_send(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0, 0)
    c.mav.heartbeat_send(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0, 0)
    data = c.take_pending()
    assert data[0] == 0xFD and c.take_pending() == b""
    msgs = Codec(2, 191).decode(data)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "HEARTBEAT"]
    assert [m.get_seq() for m in msgs] == [0, 1]
    assert c.stats.packets_out == 2


def test_round_trip_fields():
    a, b = Codec(1, 1), Codec(2, 191)
    msgs = b.decode(a.encode(imu(a.mav, 123456)) + a.encode(att(a.mav)))
    assert [m.get_type() for m in msgs] == ["HIGHRES_IMU", "ATTITUDE_QUATERNION"]
    m = msgs[0]
    assert m.time_usec == 123456 and m.fields_updated == 0x1FFF
    assert m.zacc == pytest.approx(-9.81, rel=1e-6)
    assert (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)
    assert b.stats.packets_in == 2 and b.stats.crc_errors == 0


def test_stream_split_at_every_byte():
    a, b = Codec(1, 1), Codec(2, 191)
    data = b"".join(a.encode(imu(a.mav, i)) for i in range(5))
    got = []
    for i in range(len(data)):
        got += b.decode(data[i:i + 1])
    assert [m.time_usec for m in got] == list(range(5))


def test_corrupted_byte_costs_one_packet_and_is_counted():
    a, b = Codec(1, 1), Codec(2, 191)
    pkts = [a.encode(imu(a.mav, i)) for i in range(4)]
    bad = bytearray(pkts[1])
    bad[20] ^= 0x40                                              # a payload byte
    msgs = b.decode(pkts[0] + bytes(bad) + pkts[2] + pkts[3])
    assert [m.time_usec for m in msgs] == [0, 2, 3]
    assert b.stats.crc_errors == 1
    assert b.stats.senders[(1, 1)].lost == 1                     # the sequence gap shows it too


def test_corrupted_length_byte_resynchronises():
    a, b = Codec(1, 1), Codec(2, 191)
    pkts = [a.encode(att(a.mav, i)) for i in range(4)]
    bad = bytearray(pkts[0])
    bad[1] = 200                                                 # claims a longer payload
    msgs = b.decode(bytes(bad) + b"".join(pkts[1:]))
    got = [m.time_boot_ms for m in msgs]
    # the packet whose length was corrupted is lost; those behind it, swallowed by the bogus
    # length, are recovered by resynchronising (or wait for more bytes if fewer than 200 came)
    msgs += b.decode(b"".join(a.encode(att(a.mav, i)) for i in range(10, 14)))
    got = [m.time_boot_ms for m in msgs]
    assert got[-4:] == [10, 11, 12, 13]
    assert set(got) >= {1, 2, 3}
    assert b.stats.crc_errors + b.stats.parse_errors >= 1


def test_random_corruption_never_raises_and_only_valid_messages_pass():
    rng = random.Random(7)
    a, b = Codec(1, 1), Codec(2, 191)
    sent = 0
    accepted = []
    for frame in range(300):
        data = bytearray(a.encode(imu(a.mav, frame)) + a.encode(att(a.mav, frame)))
        sent += 2
        for _ in range(rng.randrange(3)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        if rng.random() < 0.1:
            data = data[:rng.randrange(len(data))]
        accepted += b.decode(bytes(data))
    assert 0 < len(accepted) < sent
    assert b.stats.crc_errors > 0
    for m in accepted:
        if m.get_type() == "HIGHRES_IMU":
            assert m.fields_updated == 0x1FFF and m.xacc == pytest.approx(0.1, rel=1e-6)


def test_junk_between_packets_is_counted():
    a, b = Codec(1, 1), Codec(2, 191)
    msgs = b.decode(b"\x00\x01hello" + a.encode(att(a.mav)))
    assert len(msgs) == 1 and b.stats.junk_bytes == 7


def test_loss_per_sender_from_sequence_gaps():
    a, a2, b = Codec(1, 1), Codec(1, 2), Codec(2, 191)
    for i in range(100):
        p = a.encode(att(a.mav, i))
        q = a2.encode(att(a2.mav, i))
        if i % 10 != 5:
            b.decode(p)
        b.decode(q)
    s1, s2 = b.stats.senders[(1, 1)], b.stats.senders[(1, 2)]
    assert (s1.received, s1.lost) == (90, 10)
    assert (s2.received, s2.lost) == (100, 0)
    assert s1.loss_fraction == pytest.approx(0.1)
    assert b.stats.lost == 10


def test_rate_per_type_with_injected_clock(FakeClock):
    clock = FakeClock(0.0)
    a = Codec(1, 1)
    b = Codec(2, 191, clock=clock)
    for k in range(200):                          # 4 s: IMU at 50 Hz, attitude at 25 Hz
        clock.t = k * 0.02
        b.decode(a.encode(imu(a.mav, k)))
        if k % 2 == 0:
            b.decode(a.encode(att(a.mav, k)))
    clock.t = 199 * 0.02
    assert b.stats.rx_rate("HIGHRES_IMU") == pytest.approx(50.0, rel=1e-9)
    assert b.stats.rx_rate("ATTITUDE_QUATERNION") == pytest.approx(25.0, rel=0.03)
    clock.t += 5.0                                # stream stopped: rate decays to zero
    assert b.stats.rx_rate("HIGHRES_IMU") == 0.0


def test_stats_can_be_reduced_to_totals():
    a = Codec(1, 1)
    b = Codec(2, 191, stats=LinkStats(clock=lambda: 0.0, detailed=False))
    b.decode(a.encode(att(a.mav)) + b"\x00")
    assert b.stats.packets_in == 1 and b.stats.junk_bytes == 1
    assert b.stats.senders == {} and b.stats.rx_types == {}


def test_unknown_message_ids_are_dropped_and_counted():
    a, b = Codec(1, 1), Codec(2, 191)
    pkt = bytearray(a.encode(att(a.mav)))
    pkt[7:10] = (0xABCDE).to_bytes(3, "little")  # an id the dialect lacks
    assert b.decode(bytes(pkt)) == [] and b.stats.unknown_messages == 1


def test_peek_then_decode_parses_once_and_accounts_once(monkeypatch):
    tx, rx = Codec(1, 1), Codec(0, 0)
    data = tx.encode(imu(tx.mav)) + tx.encode(att(tx.mav))
    seen = rx.peek(data)
    assert [m.get_type() for m in seen] == ["HIGHRES_IMU", "ATTITUDE_QUATERNION"]
    assert rx.stats.packets_in == 0 and rx.stats.bytes_in == 0  # a look changes nothing
    calls = []
    real = rx._parser.parse_char
    monkeypatch.setattr(rx._parser, "parse_char", lambda b: calls.append(b) or real(b))
    got = rx.decode(data)
    assert got == seen and calls == []  # the peek's parse, reused
    assert rx.stats.packets_in == 2 and rx.stats.bytes_in == len(data)
    again = rx.decode(data)  # the same bytes again (a duplicate): parsed as usual
    assert [m.get_type() for m in again] == ["HIGHRES_IMU", "ATTITUDE_QUATERNION"]
    assert calls and rx.stats.packets_in == 4


def test_peek_keeps_no_parse_of_bad_data():
    tx, rx = Codec(1, 1), Codec(0, 0)
    good = tx.encode(imu(tx.mav))
    bad = bytearray(good)
    bad[20] ^= 0xFF
    assert rx.peek(bytes(bad)) == [] and not rx._peeked
    assert rx.peek(good[:-3]) == [] and not rx._peeked  # partial: forgotten, not kept
    assert [m.get_type() for m in rx.peek(good)] == ["HIGHRES_IMU"]
    assert rx.decode(bytes(bad)) == [] and rx.stats.crc_errors == 1
    assert [m.get_type() for m in rx.decode(good)] == ["HIGHRES_IMU"]
