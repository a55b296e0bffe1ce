"""A datagram is parsed on its own: a truncated one never swallows the next one's packets."""

from __future__ import annotations

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from pymavlink.dialects.v20 import common as mavlink2

from mavhil.link import Codec


def _imu(mav, usec: int) -> bytes:
    return mavlink2.MAVLink_highres_imu_message(usec, *([1.0] * 13), 1, 1).pack(mav)


def test_a_truncated_datagram_does_not_swallow_the_next_ones_first_packet():
    sender = mavlink2.MAVLink(None, 1, 1)
    truncated = _imu(sender, 1)[:20]  # its length byte promises more than it holds
    whole = _imu(sender, 2)
    codec = Codec(1, 191, datagrams=True)
    assert codec.decode(truncated) == []
    got = codec.decode(whole)
    assert [m.time_usec for m in got] == [2]
    assert codec.stats.parse_errors == 1


def test_on_a_byte_stream_a_packet_split_across_reads_is_joined():
    whole = _imu(mavlink2.MAVLink(None, 1, 1), 7)
    codec = Codec(1, 191)  # a stream (TCP, serial)
    assert codec.decode(whole[:20]) == []
    assert [m.time_usec for m in codec.decode(whole[20:])] == [7]


def test_udp_links_parse_datagrams_and_streams_do_not():
    from mavhil.link import open_link
    link = open_link("udpin:127.0.0.1:0", source_system=1, source_component=191)
    try:
        assert link.codec.datagrams
    finally:
        link.close()


def test_a_value_a_field_cannot_hold_is_counted_and_dropped_never_raised():
    codec = Codec(1, 1)
    msg = mavlink2.MAVLink_sys_status_message(0, 0, 0, 0, 70000, 0, 0, 0, 0, 0, 0, 0, 0)
    assert codec.encode(msg) == b""  # voltage_battery is a uint16
    assert codec.stats.encode_errors == 1 and "SYS_STATUS" in codec.stats.last_encode_error
    assert codec.stats.packets_out == 0


def test_a_pressure_no_vehicle_reads_is_no_barometer_sample():
    from mavhil import wire
    mav = mavlink2.MAVLink(None, 1, 1)
    for hpa, ok in ((1013.25, True), (-1e9, False), (0.0, False), (float("nan"), False),
                    (1e9, False)):
        msg = mavlink2.MAVLink_highres_imu_message(1, 0, 0, -9.8, 0, 0, 0, 0.2, 0, 0.4, hpa,
                                                   0, 0, 20.0, 0b1111111111111)
        _, baro = wire.decode_highres_imu(msg)
        assert (baro is not None) == ok, hpa
