"""`mavhil sitl` against an independent pymavlink peer on UDP: the 50 Hz sensor stream, hover
against the truth stream, and the loop latency the plant and the peer measure."""

from __future__ import annotations

import math
import time

import pytest

from sitl_link_peer import Hover, TruthSocket, UdpPeer, of_type, pure_endpoint, serve_frames
from sitl_thread import sitl_running

def _airborne(sitl, altitude: float = 10.0) -> None:
    sitl.endpoint.plant.set_state(p_w=(0.0, 0.0, -altitude))


class _HoverTimesync(Hover):
    """Hover, plus a TIMESYNC request on the answers numbered in ``at``, with ts1 = the sample
    time (ns) of the frame being answered."""

    def __init__(self, peer, at=()):
        super().__init__(peer)
        self.at = set(at)

    def command(self, m, msgs):
        out = super().command(m, msgs)
        if len(self.answered) - 1 in self.at:
            out.append(self.peer.codec.mav.timesync_encode(0, m.time_usec * 1000))
        return out


def test_lockstep_stream_is_50hz_and_time_steps_20000_us():
    peer = UdpPeer()
    try:
        with sitl_running(["--link", peer.address, "--clock", "lockstep", "--duration-s", "2",
                           "--quiet"]) as run:
            got = serve_frames(peer, run, Hover(peer), max_frames=200)
            run.wait(10.0)
        imu = of_type(got, "HIGHRES_IMU")
        times = [m.time_usec for m in imu]
        assert len(times) == 100  # 2 s of plant time at 50 Hz
        assert times[0] == 0
        assert all(b - a == 20000 for a, b in zip(times, times[1:]))
        # every frame is one datagram that starts with its HIGHRES_IMU
        assert all(msgs and msgs[0].get_type() == "HIGHRES_IMU" for _, msgs in got
                   if any(m.get_type() == "HIGHRES_IMU" for m in msgs))
        f = imu[10].fields_updated
        assert f & 0b111 == 0b111 and f & (0b111 << 3) and f & (0b111 << 6)  # acc, gyro, mag
        assert f & (1 << 9)  # abs pressure
        # the on-board AHRS reports from its first update on: every frame after the first,
        # stamped with the frame's time
        pairs = [(msgs[0].time_usec, m.time_boot_ms) for _, msgs in got for m in msgs
                 if m.get_type() == "ATTITUDE_QUATERNION"]
        assert len(pairs) >= 99 and all(t == ms * 1000 for t, ms in pairs)
        beats = of_type(got, "HEARTBEAT")
        assert len(beats) == 2 and beats[0].type == 2  # 1 Hz, MAV_TYPE_QUADROTOR
        assert {"DISTANCE_SENSOR", "BATTERY_STATUS", "RAW_RPM", "RADIO_STATUS"} <= \
            {m.get_type() for _, msgs in got for m in msgs}
        assert run.stats.lockstep_timeouts == 0
    finally:
        peer.close()


@pytest.mark.parametrize("up_ms,down_ms", [(20, 20), (30, 10), (0, 0), (7, 5)])
def test_lockstep_loop_latency_is_exact_for_plant_and_peer(up_ms, down_ms):
    peer = UdpPeer()
    try:
        argv = ["--link", peer.address, "--clock", "lockstep", "--duration-s", "3",
                "--up-latency-ms", str(up_ms), "--down-latency-ms", str(down_ms), "--quiet"]
        with sitl_running(argv, setup=_airborne) as run:
            got = serve_frames(peer, run, _HoverTimesync(peer, at=(20, 60, 100)),
                               max_frames=200)
            run.wait(10.0)
        loop = (up_ms + down_ms) * 1e-3
        ep = run.sitl.endpoint.stats
        # the plant: every setpoint applied exactly up + down after the sample it answers
        assert ep.commands_applied >= 140
        assert ep.latencies and all(abs(x - loop) < 1e-9 for x in ep.latencies)
        # the peer: TIMESYNC tc1 is the plant time its request was delivered; ts1 the sample
        # time of the frame it answered, so tc1 − ts1 is the loop latency
        replies = [m for m in of_type(got, "TIMESYNC") if m.tc1 != 0]
        assert len(replies) == 3
        for m in replies:
            assert abs((m.tc1 - m.ts1) - loop * 1e9) < 1e3
        # and the plant's own report, NAMED_VALUE_FLOAT loop_ms
        reports = [m.value for m in of_type(got, "NAMED_VALUE_FLOAT") if m.name == "loop_ms"]
        assert reports and all(v == pytest.approx((up_ms + down_ms), abs=1e-6)
                               for v in reports[1:])
    finally:
        peer.close()


def test_without_the_latency_report_the_plant_still_stamps_timesync():
    # --no-latency-report: a vehicle that, like a real one, does not say its loop latency;
    # its TIMESYNC answers still measure it (what the companion's "link" source uses)
    peer = UdpPeer()
    try:
        argv = ["--link", peer.address, "--clock", "lockstep", "--duration-s", "2",
                "--latency-ms", "20", "--no-latency-report", "--quiet"]
        with sitl_running(argv, setup=_airborne) as run:
            got = serve_frames(peer, run, _HoverTimesync(peer, at=(20, 60)), max_frames=200)
            run.wait(10.0)
        assert not run.sitl.endpoint.config.report_latency
        assert not of_type(got, "NAMED_VALUE_FLOAT")
        replies = [m for m in of_type(got, "TIMESYNC") if m.tc1 != 0]
        assert len(replies) == 2 and all(abs((m.tc1 - m.ts1) - 40e6) < 1e3 for m in replies)
        assert {"HIGHRES_IMU", "HEARTBEAT", "RADIO_STATUS"} <= \
            {m.get_type() for _, msgs in got for m in msgs}
    finally:
        peer.close()


def test_the_plants_sequence_numbers_stay_in_order_with_timesync_answers():
    """A TIMESYNC answer goes after the frame's streams in its datagram, and is encoded then:
    the plant's sequence never steps back (a receiver would count the frame's packets as
    lost: a clean radio read 0.6 % loss)."""
    peer = UdpPeer()
    try:
        argv = ["--link", peer.address, "--clock", "lockstep", "--duration-s", "2", "--quiet"]
        with sitl_running(argv, setup=_airborne) as run:
            got = serve_frames(peer, run, _HoverTimesync(peer, at=range(5, 90, 7)),
                               max_frames=200)
            run.wait(10.0)
        seqs = [m.get_seq() for _, msgs in got for m in msgs
                if (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)]
        assert len([m for m in of_type(got, "TIMESYNC") if m.tc1 != 0]) >= 10
        assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:]))
    finally:
        peer.close()


def test_hover_commands_keep_the_truth_stream_level():
    peer, truth = UdpPeer(), TruthSocket()
    try:
        argv = ["--link", peer.address, "--clock", "lockstep", "--duration-s", "4",
                "--latency-ms", "20", "--truth", truth.address, "--quiet"]
        states = []
        with sitl_running(argv, setup=_airborne) as run:
            hover = Hover(peer)

            def answer_and_watch(m, msgs):
                hover(m, msgs)
                states.extend(truth.drain())
            serve_frames(peer, run, answer_and_watch, max_frames=400)
            run.wait(10.0)
        states.extend(truth.drain())
        hsq = [m for m in states if m.get_type() == "HIL_STATE_QUATERNION"]
        assert len(hsq) == 200  # one per frame
        alt0 = hsq[0].alt
        for m in hsq:
            w, x, y, z = m.attitude_quaternion
            tilt = 2.0 * math.asin(min(1.0, math.hypot(x, y)))
            assert tilt < math.radians(0.5)
            assert abs(m.rollspeed) < 0.01 and abs(m.pitchspeed) < 0.01
            assert abs(m.vx) <= 1 and abs(m.vy) <= 1  # cm/s
        # the motors idle until the first command lands (40 ms), then hover holds the vertical
        # speed that start-up left (drag slowly takes it away): no vertical acceleration
        vz = [m.vz for m in hsq[50:]]  # cm/s, from 1 s on
        assert max(abs(v) for v in vz) < 150 and max(vz) - min(vz) < 30
        assert abs(hsq[-1].alt - alt0) < 5000  # mm over 4 s
        local = [m for m in states if m.get_type() == "LOCAL_POSITION_NED"]
        assert local and abs(local[-1].z - (alt0 - hsq[-1].alt) * 1e-3 + 10.0) < 0.05
        assert run.sitl.endpoint.plant.events == []  # no touchdown, no crash
    finally:
        peer.close()
        truth.close()


def test_realtime_latency_is_never_under_the_radios_for_plant_and_peer():
    """Real time: the plant's measured loop latency and the peer's own measurement, from
    TIMESYNC: tc1 is the plant time the request was delivered, and the reply rides in the frame
    sampled at t_j (its HIGHRES_IMU), so RTT − (t_j − tc1) = up + down latency.

    Asserted is what does not depend on the machine: both measure, and neither is ever under
    the radio's latency (a setpoint cannot arrive before the radio delivers it). How much the
    clock adds on top (scheduling, this peer's Python) is a wall-clock figure, the bench's
    (bench/closed_loop.py ``added_latency_ms_*``); that the latency is the radio's exactly is
    asserted in lockstep (test_lockstep_loop_latency_is_exact_for_plant_and_peer)."""
    peer = UdpPeer()
    up_ms, down_ms = 15, 10
    try:
        argv = ["--link", peer.address, "--clock", "realtime", "--duration-s", "1.5",
                "--up-latency-ms", str(up_ms), "--down-latency-ms", str(down_ms), "--quiet"]
        pending: dict[int, float] = {}
        samples: list[float] = []
        with sitl_running(argv, setup=_airborne) as run:
            hover = Hover(peer)

            def answer(m, got):
                msgs = hover.command(m, got)
                if m.time_usec % 100_000 == 0:
                    ts1 = m.time_usec * 1000
                    msgs.append(peer.codec.mav.timesync_encode(0, ts1))
                    pending[ts1] = time.monotonic()
                peer.send_bytes(b"".join(peer.codec.pack(x) for x in msgs))

            for _ in range(2000):
                if not run.alive:
                    break
                for data, msgs in peer.recv(0.1):
                    now = time.monotonic()
                    imu = [m for m in msgs if m.get_type() == "HIGHRES_IMU"]
                    for m in msgs:
                        if m.get_type() == "TIMESYNC" and m.tc1 and m.ts1 in pending and imu:
                            rtt = now - pending.pop(m.ts1)
                            waited = imu[0].time_usec * 1e-6 - m.tc1 * 1e-9
                            samples.append(rtt - waited)
                    for m in imu:
                        answer(m, msgs)
            run.wait(10.0)
        loop = (up_ms + down_ms) * 1e-3
        lat = run.sitl.endpoint.stats.latencies
        assert lat and min(lat) >= loop - 1e-9, sorted(lat)[:5]
        # the peer's clock and the plant's tc1 (µs resolution): the same bound, both sides
        assert samples and min(samples) >= loop - 1e-3, sorted(samples)[:5]
    finally:
        peer.close()


def test_realtime_physics_catches_up_with_the_wall_clock_but_never_passes_it():
    """Between frames the real-time clock runs the physics to the last whole step before the
    wall clock's plant time (SitlServer._catch_up), so at the frame little is left to do."""
    from types import SimpleNamespace

    from sitl.server import SitlServer
    ep = pure_endpoint(altitude=10.0)
    sent = []
    link = SimpleNamespace(codec=SimpleNamespace(signing=None, datagrams=True),
                           transport=SimpleNamespace(kind="udpout"), send_bytes=sent.append)
    server = SitlServer(ep, link, clock="realtime")
    for wall, expected in ((0.0125, 0.012), (0.0125, 0.012), (0.0139999, 0.013),
                           (0.014, 0.014), (0.0005, 0.014)):
        server._catch_up(wall)
        assert ep.t == pytest.approx(expected, abs=1e-12)
    assert sent == []  # nothing was due on the up link


def test_realtime_waits_poll_around_a_delivery_and_for_its_answer(monkeypatch):
    """``--spin-ms``: the plant polls spin_s either side of the up link's next delivery, and
    after one went out until the companion's answer is read (at most ANSWER_SPINS × spin_s)."""
    from types import SimpleNamespace

    import sitl.server
    from sitl.server import ANSWER_SPINS, SitlServer
    ep = pure_endpoint(altitude=10.0)
    chunks: list = []
    transport = SimpleNamespace(kind="udpout", read=lambda: [chunks.pop()] if chunks else [],
                                fileno=lambda: -1)
    link = SimpleNamespace(codec=SimpleNamespace(signing=None, datagrams=True), transport=transport,
                           send_bytes=lambda data: None)
    server = SitlServer(ep, link, clock="realtime", spin_s=1e-3)
    server._t0_wall = 50.0
    assert server._spin_window(None) == (None, None)
    lo, hi = server._spin_window(0.5)
    assert (lo, hi) == (pytest.approx(50.499), pytest.approx(50.501))
    wall = SimpleNamespace(monotonic=lambda: 60.0)  # the server's wall clock, held still
    monkeypatch.setattr(sitl.server, "time", wall)
    server._answer_until = 60.0 + ANSWER_SPINS * 1e-3  # a delivery just went out
    assert server._spin_window(0.5) == (60.0, server._answer_until)  # from now to its end
    monkeypatch.undo()
    chunks.append(b"\xfd")  # something from the companion: the answer is in
    server._read(wait=0.0, now=0.0)
    assert server._answer_until is None
    assert server._spin_window(0.5) == (pytest.approx(50.499), pytest.approx(50.501))
    server.spin_s = 0.0
    assert server._spin_window(0.5) == (None, None)


def test_realtime_keeps_the_table_of_frames_sent_bounded():
    """The up link's deliveries in real time go through the endpoint's frame table as in
    lockstep (PlantEndpoint.deliver_up): before, real time took the channel's bytes directly,
    the table kept every frame sent (+0.9 MB a minute in the soak) and no frame was ever
    anchored. 10 s of plant time at 20× real time, the frames sent to a socket nobody reads."""
    import socket

    from mavhil.link import open_link
    from sitl.server import SitlServer
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    link = open_link(f"udpout:127.0.0.1:{sink.getsockname()[1]}", source_system=1,
                     source_component=1)
    try:
        ep = pure_endpoint(altitude=10.0)
        SitlServer(ep, link, clock="realtime", speed=20.0, duration_s=10.0).run()
        assert ep.stats.frames >= 450
        assert len(ep._frame_usec) <= 65
        assert ep._seen_usec >= int(9.0e6)  # the newest frames delivered were anchored
    finally:
        link.close()
        sink.close()
