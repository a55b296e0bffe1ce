"""Links over real loopback UDP and TCP, and serial over a pty pair; every one closed."""

import os
import select

import pytest

from mavhil.errors import LinkError
from mavhil.link import Codec, Signing, mavlink2, open_link


def heartbeat(link):
    link.mav.heartbeat_send(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0, 0)


def att(link, k):
    link.send(link.mav.attitude_quaternion_encode(k, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))


@pytest.fixture
def udp_pair(closing):
    server = open_link("udpin:127.0.0.1:0", source_system=1, source_component=191,
                       timesync_period_s=None)
    closing(server)
    client = open_link(f"udpout:127.0.0.1:{server.local_address[1]}", source_system=1,
                       source_component=1, timesync_period_s=None)
    closing(client)
    return server, client


def test_udp_both_ways(udp_pair, recv_until):
    server, client = udp_pair
    assert not server.connected
    heartbeat(server)                                    # no peer yet: dropped, counted
    assert server.stats.tx_dropped == 1
    for k in range(10):
        att(client, k)
    got = recv_until(server, 10)
    assert [m.time_boot_ms for m in got] == list(range(10))
    assert server.connected and server.peer_address == client.local_address
    heartbeat(server)
    back = recv_until(client, 1)
    assert back[0].get_type() == "HEARTBEAT" and back[0].get_srcComponent() == 191
    assert client.stats.packets_out == 10 and server.stats.packets_in == 10
    assert client.stats.bytes_out == server.stats.bytes_in


def test_recv_is_nonblocking_and_bounded(udp_pair, closing):
    server, client = udp_pair
    assert server.recv() == []
    for k in range(200):
        att(client, k)
    r, _, _ = select.select([server.fileno()], [], [], 1.0)
    assert r
    first = server.recv()
    assert 0 < len(first) <= 64                          # max_reads datagrams per call
    rest = []
    for _ in range(20):
        got = server.recv(timeout=0.2)
        if not got and len(first) + len(rest) == 200:
            break
        rest += got
    assert len(first) + len(rest) == 200


def test_sent_bytes_are_mavlink2(udp_pair, recv_until):
    import socket
    server, _ = udp_pair
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        raw.bind(("127.0.0.1", 0))
        raw.settimeout(2.0)
        codec = Codec(1, 1)
        raw.sendto(codec.encode(codec.mav.heartbeat_encode(2, 0, 0, 0, 0)), server.local_address)
        assert len(recv_until(server, 1)) == 1
        heartbeat(server)
        data, _ = raw.recvfrom(1024)
        assert data[0] == 0xFD
    finally:
        raw.close()


def test_timesync_between_two_links(closing, FakeClock):
    """a (udpout) initiates once a second; b (udpin) answers inside its recv. Both fake clocks
    run at the same rate, b's 990 s ahead; the reply "takes" 50 ms (zero uplink delay)."""
    clock_a, clock_b = FakeClock(10.0), FakeClock(1000.0)
    b = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1, clock=clock_b,
                  timesync_period_s=None)
    closing(b)
    a = open_link(f"udpout:127.0.0.1:{b.local_address[1]}", source_system=1, source_component=191,
                  clock=clock_a, timesync_period_s=1.0)
    closing(a)
    for k in range(5):
        assert a.recv() == []                                     # due: a sends a request
        assert a.timesync.requests_sent == k + 1
        for _ in range(40):
            b.recv(timeout=0.2)
            if b.timesync.requests_answered > k:
                break
        clock_a.t += 0.05
        clock_b.t += 0.05
        for _ in range(40):
            a.recv(timeout=0.2)
            if a.stats.timesync_samples > k:
                break
        clock_a.t += 0.95
        clock_b.t += 0.95
    s = a.stats
    assert s.timesync_samples == 5 and b.stats.timesync_samples == 0
    assert s.rtt_s == pytest.approx(0.05, abs=1e-6) and s.rtt_min_s == pytest.approx(0.05, abs=1e-6)
    assert s.clock_offset_s == pytest.approx(990.0 - 0.025, abs=1e-6)
    assert abs(s.clock_offset_s - 990.0) <= a.timesync.estimator.offset_bound_s + 1e-9


def test_signed_udp_link_rejects_unsigned(closing, recv_until):
    key = Signing.from_passphrase("field day")
    server = open_link("udpin:127.0.0.1:0", source_system=1, source_component=191, signing=key,
                       timesync_period_s=None)
    closing(server)
    good = open_link(f"udpout:127.0.0.1:{server.local_address[1]}", source_system=1,
                     source_component=1, signing=Signing.from_passphrase("field day"),
                     timesync_period_s=None)
    closing(good)
    bad = open_link(f"udpout:127.0.0.1:{server.local_address[1]}", source_system=1,
                    source_component=2, timesync_period_s=None)
    closing(bad)
    for k in range(3):
        att(bad, k)
    att(good, 99)
    got = recv_until(server, 1)
    assert [m.time_boot_ms for m in got] == [99]
    for _ in range(10):
        if server.stats.unsigned_rejected == 3:
            break
        server.recv(timeout=0.1)
    assert server.stats.unsigned_rejected == 3
    assert server.peer_address == good.local_address           # rejected datagrams don't steer replies


def test_tcp_both_ways_and_disconnect(closing, recv_until):
    server = open_link("tcpin:127.0.0.1:0", source_system=1, source_component=191,
                       timesync_period_s=None)
    closing(server)
    client = open_link(f"tcp:127.0.0.1:{server.local_address[1]}", source_system=1,
                       source_component=1, timesync_period_s=None)
    closing(client)
    for k in range(20):
        att(client, k)
    got = recv_until(server, 20)
    assert [m.time_boot_ms for m in got] == list(range(20))
    assert server.connected
    heartbeat(server)
    assert recv_until(client, 1)[0].get_type() == "HEARTBEAT"
    client.close()
    for _ in range(20):
        server.recv(timeout=0.1)
        if not server.connected:
            break
    assert not server.connected
    heartbeat(server)
    assert server.stats.tx_dropped == 1
    again = open_link(f"tcp:127.0.0.1:{server.local_address[1]}", source_system=1,
                      source_component=1, timesync_period_s=None)  # a new client is served
    closing(again)
    att(again, 7)
    assert [m.time_boot_ms for m in recv_until(server, 1)] == [7]


def test_serial_over_a_pty_pair(closing):
    master, slave = os.openpty()
    closing(type("Fd", (), {"close": lambda self: os.close(master)})())
    slave_path = os.ttyname(slave)
    try:
        link = open_link(f"{slave_path},57600", source_system=1, source_component=1,
                         timesync_period_s=None)
    finally:
        os.close(slave)                          # pyserial holds its own descriptor
    closing(link)
    assert link.parsed.baud == 57600 and link.local_address is None
    peer = Codec(1, 191)
    os.write(master, b"".join(peer.encode(peer.mav.attitude_quaternion_encode(k, 1, 0, 0, 0, 0, 0, 0))
                              for k in range(5)))
    got = []
    for _ in range(20):
        got += link.recv(timeout=0.2)
        if len(got) == 5:
            break
    assert [m.time_boot_ms for m in got] == list(range(5))
    heartbeat(link)
    data = b""
    for _ in range(20):
        r, _, _ = select.select([master], [], [], 0.2)
        if r:
            data += os.read(master, 4096)
        msgs = peer.decode(data) if data else []
        if msgs:
            break
        data = b""
    assert msgs[0].get_type() == "HEARTBEAT" and peer.stats.crc_errors == 0


def test_closed_link_refuses_use(udp_pair):
    server, _ = udp_pair
    server.close()
    server.close()                               # idempotent
    with pytest.raises(LinkError, match="closed"):
        server.recv()
    with pytest.raises(LinkError, match="closed"):
        heartbeat(server)


def test_context_manager_closes():
    with open_link("udpin:127.0.0.1:0", source_system=1, source_component=1) as link:
        fd = link.fileno()
        assert fd >= 0
    assert link.closed


def test_send_many_is_one_datagram(udp_pair, recv_until):
    server, client = udp_pair
    client.send_many([client.mav.attitude_quaternion_encode(k, 1, 0, 0, 0, 0, 0, 0) for k in range(4)])
    got = recv_until(server, 4)
    assert [m.time_boot_ms for m in got] == [0, 1, 2, 3]
    assert [m.get_seq() for m in got] == [0, 1, 2, 3]
    assert client.stats.packets_out == 4 and server.stats.bytes_in == client.stats.bytes_out
