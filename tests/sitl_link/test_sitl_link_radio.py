"""The emulated radio seen from an independent pymavlink peer: loss rates, the 57600-baud
limit with the IMU kept at 50 Hz, and a serial link over a pty pair (lockstep: deterministic
under the seed)."""

from __future__ import annotations

import math

import pytest

from sitl_link_peer import Hover, PtyPeer, UdpPeer, of_type, serve_frames
from sitl_thread import sitl_running

FRAME_US = 20000


def _imu_times(got) -> list[int]:
    return [m.time_usec for m in of_type(got, "HIGHRES_IMU")]


def _record_deliveries(sitl, log: list) -> None:
    """Wrap the endpoint so every up-link delivery's plant time and size is logged."""
    ep = sitl.endpoint
    inner = ep.advance_to

    def advance_to(t_end, stop_at_frame=False):
        out = inner(t_end, stop_at_frame)
        log.extend((d.t, len(d.data)) for d in out)
        return out
    ep.advance_to = advance_to


@pytest.mark.parametrize("loss,seed", [(0.2, 3), (0.05, 11)])
def test_independent_up_loss_matches_configuration(loss, seed):
    peer = UdpPeer()
    try:
        argv = ["--link", peer.address, "--clock", "lockstep", "--duration-s", "10",
                "--up-loss", str(loss), "--seed", str(seed), "--quiet"]
        with sitl_running(argv) as run:
            got = serve_frames(peer, run, Hover(peer), max_frames=1000)
            run.wait(10.0)
        times = _imu_times(got)
        sent = 500
        received = len(times)
        assert len(set(times)) == received  # no duplicates
        # binomial: lost ~ B(500, loss); 4 sigma
        lost = sent - received
        sigma = math.sqrt(sent * loss * (1 - loss))
        assert abs(lost - sent * loss) < 4 * sigma
        # the peer's count agrees with the gaps it sees in time_usec and with the radio's own
        gaps = sum((b - a) // FRAME_US - 1 for a, b in zip(times, times[1:]))
        assert gaps == lost - times[0] // FRAME_US - (sent - 1 - times[-1] // FRAME_US)
        assert run.sitl.endpoint.radio.up.stats.lost_random == lost
        assert run.stats.lockstep_timeouts == 0
    finally:
        peer.close()


def test_down_loss_matches_configuration():
    peer = UdpPeer()
    loss = 0.25
    try:
        argv = ["--link", peer.address, "--clock", "lockstep", "--duration-s", "10",
                "--down-loss", str(loss), "--seed", "5", "--quiet"]
        with sitl_running(argv) as run:
            hover = Hover(peer)
            serve_frames(peer, run, hover, max_frames=1000)
            run.wait(10.0)
        answered = len(hover.answered)
        applied = run.sitl.endpoint.stats.commands_applied
        assert answered == 500  # nothing lost upwards
        lost = answered - applied
        sigma = math.sqrt(answered * loss * (1 - loss))
        assert abs(lost - answered * loss) < 4 * sigma
        assert run.sitl.endpoint.radio.down.stats.lost_random == lost
    finally:
        peer.close()


def test_bursty_loss_matches_its_rate_and_outage_length():
    """Gilbert–Elliott: long-run loss 0.2, mean outage 100 ms. Per 20 ms frame the chain
    leaves the bad state with p = (1 − loss)(1 − e^(−T / (burst (1 − loss)))) = 0.177, so runs
    of lost frames average 1/p ≈ 5.6 frames. Over 3000 frames the loss fraction spreads with a
    standard deviation of 0.023 (the channel alone, 200 seeds), so ±0.075 is 3.3 sigma."""
    peer = UdpPeer()
    try:
        argv = ["--link", peer.address, "--clock", "lockstep", "--duration-s", "60",
                "--up-loss", "0.2", "--up-burst-ms", "100", "--seed", "2", "--quiet"]
        with sitl_running(argv) as run:
            got = serve_frames(peer, run, Hover(peer), max_frames=6000)
            run.wait(10.0)
        times = set(_imu_times(got))
        lost = [k * FRAME_US not in times for k in range(3000)]
        fraction = sum(lost) / len(lost)
        runs, n = [], 0
        for x in lost:
            if x:
                n += 1
            elif n:
                runs.append(n)
                n = 0
        mean_run = sum(runs) / len(runs)
        p_bg = 0.8 * (1 - math.exp(-0.02 / (0.1 * 0.8)))
        assert abs(fraction - 0.2) < 0.075
        assert 0.6 / p_bg < mean_run < 1.6 / p_bg
        assert run.sitl.endpoint.radio.up.stats.lost_burst == sum(lost)
    finally:
        peer.close()


STEP = 1e-3  # s, the physics step: the plant hands over deliveries at step boundaries


def _check_baud_limit(deliveries, got_bytes: list[int], baud: int) -> None:
    """The peer got exactly what the radio delivered, and the radio never delivered faster than
    baud/10 B/s: the bytes of packets i+1..j took at least 10 Σn / baud after packet i (the
    receiving UART), up to one physics step of rounding, so no window of 1 s holds more than
    baud/10 bytes besides its first packet."""
    assert [n for _, n in deliveries] == got_bytes
    rate = baud / 10.0
    times = [t for t, _ in deliveries]
    for (t0, _), (t1, n1) in zip(deliveries, deliveries[1:]):
        assert t1 - t0 >= n1 / rate - STEP
    j = 0
    window = 0
    for t, n in deliveries:  # the packets of (t − 1 s, t], the oldest one left out
        window += n
        while times[j] < t - 1.0 - 1e-9:
            window -= deliveries[j][1]
            j += 1
        assert window - deliveries[j][1] <= rate * (t - times[j] + STEP)
        assert window - deliveries[j][1] <= rate * (1.0 + STEP)
    span = times[-1] - times[0]
    assert sum(got_bytes[1:]) <= rate * (span + STEP)


def test_57600_baud_never_exceeds_5760_bytes_per_s_and_keeps_the_imu_rate():
    peer = UdpPeer()
    deliveries: list = []
    try:
        argv = ["--link", peer.address, "--clock", "lockstep", "--duration-s", "10",
                "--baud", "57600", "--quiet"]
        with sitl_running(argv, setup=lambda s: _record_deliveries(s, deliveries)) as run:
            got = serve_frames(peer, run, Hover(peer), max_frames=1000)
            run.wait(10.0)
        _check_baud_limit(deliveries, [len(d) for d, _ in got], 57600)
        # HIGHRES_IMU every frame, first in its datagram
        times = _imu_times(got)
        assert len(times) >= 499  # the last frame may still be in the air at the end
        assert times[0] == 0 and all(b - a == FRAME_US for a, b in zip(times, times[1:]))
        # the rest was decimated: ATTITUDE_QUATERNION could not go every frame
        sched = run.sitl.endpoint.scheduler.stats
        assert sched["HIGHRES_IMU"].deferred == 0
        assert sched["ATTITUDE_QUATERNION"].deferred > 0
        att = of_type(got, "ATTITUDE_QUATERNION")
        assert 100 < len(att) < 490
        # the peer measured a byte rate at or under the radio's
        total = sum(len(d) for d, _ in got)
        assert total / 10.0 <= 5760
        assert of_type(got, "HEARTBEAT")  # low-rate streams still get through
        status = of_type(got, "RADIO_STATUS")
        assert status and all(0 <= s.txbuf <= 100 for s in status)
        assert run.stats.lockstep_timeouts == 0
    finally:
        peer.close()


def test_serial_link_over_a_pty_pair_with_the_baud_limiter():
    pty = PtyPeer()
    deliveries: list = []
    try:
        argv = ["--link", f"{pty.device},57600", "--clock", "lockstep", "--duration-s", "2",
                "--baud", "57600", "--quiet"]

        def setup(sitl):
            pty.release_slave()  # the plant holds its own descriptor now
            _record_deliveries(sitl, deliveries)
        with sitl_running(argv, setup=setup) as run:
            hover = Hover(pty)
            got = []
            for _ in range(5000):  # a byte stream: frames may come in pieces
                if not run.alive:
                    break
                for data, msgs in pty.recv(0.2):
                    got.append((data, msgs))
                    for m in msgs:
                        if m.get_type() == "HIGHRES_IMU":
                            hover(m, msgs)
            run.wait(10.0)
            got.extend(pty.recv(0.0))
        times = _imu_times(got)
        assert len(times) >= 99
        assert times[0] == 0 and all(b - a == FRAME_US for a, b in zip(times, times[1:]))
        assert run.sitl.endpoint.stats.commands_applied >= 95
        assert run.stats.lockstep_timeouts == 0
        total = sum(len(d) for d, _ in got)
        assert total == sum(n for _, n in deliveries)
        rate = 5760.0
        for (t0, _), (t1, n1) in zip(deliveries, deliveries[1:]):
            assert t1 - t0 >= n1 / rate - STEP
        assert total - deliveries[0][1] <= rate * (deliveries[-1][0] - deliveries[0][0] + STEP)
        plant_link = run.sitl.links[0]
        assert plant_link.stats.crc_errors == 0 and plant_link.stats.packets_in >= 95
    finally:
        pty.close()
