"""MAVLink 2 signing on the plant's endpoint, against setpoints packed and signed by pymavlink
itself: unsigned, wrongly signed and replayed setpoints are refused and counted, a forged
far-future timestamp does not lock the real companion out, and in lockstep only an authentic
setpoint releases a frame."""

from __future__ import annotations

import hashlib
import os

import pytest

from mavhil.link import Signing
from peer_codec import PeerCodec
from sitl_link_peer import (UdpPeer, actuators, hover_u, lockstep_frame, of_type,
                            pure_endpoint, serve_frames)
from sitl_thread import sitl_running

KEY = hashlib.sha256(b"mavhil plant endpoint test").digest()
WRONG = hashlib.sha256(b"not the key").digest()
U = hover_u()


def _setup(**kw):
    ep = pure_endpoint(signing=Signing(KEY), **kw)
    return ep, PeerCodec(key=KEY)


def _apply(ep, peer: PeerCodec, packet_for):
    """Run one lockstep frame answering its IMU with ``packet_for(imu) -> bytes``."""
    def answer(msgs):
        imu = [m for m in msgs if m.get_type() == "HIGHRES_IMU"]
        return packet_for(imu[0]) if imu else None
    return lockstep_frame(ep, peer, answer)


def test_plant_signs_and_applies_genuine_setpoints():
    ep, peer = _setup()
    for _ in range(5):
        got = _apply(ep, peer, lambda m: peer.pack(actuators(peer, m.time_usec, [U] * 4)))
    # pymavlink with the key accepted the plant's frames (they are signed), one without does not
    assert of_type([(b"", got)], "HIGHRES_IMU")
    assert ep.stats.commands_applied == 5
    raw = ep.codec.encode(ep.codec.mav.heartbeat_encode(2, 0, 0, 0, 4))
    assert PeerCodec(key=KEY).parse(raw) and not PeerCodec(key=WRONG).parse(raw)


def test_unsigned_setpoint_is_refused_and_counted():
    ep, peer = _setup()
    plain = PeerCodec()  # same ids, no key
    before = ep.plant.command
    for _ in range(3):
        _apply(ep, peer, lambda m: plain.pack(actuators(plain, m.time_usec, [U] * 4)))
    assert ep.stats.commands_applied == 0
    assert ep.codec.stats.unsigned_rejected == 3
    assert ep.stats.decode_errors == 3
    assert ep.plant.command == before and not ep.plant.command.armed


def test_wrongly_signed_setpoint_is_refused_and_counted():
    ep, peer = _setup()
    liar = PeerCodec(key=WRONG)
    for _ in range(3):
        _apply(ep, peer, lambda m: liar.pack(actuators(liar, m.time_usec, [U] * 4)))
    assert ep.stats.commands_applied == 0
    assert ep.codec.stats.bad_signatures == 3
    # a wrongly signed RADIO_STATUS (allow-listed only when unsigned) is refused too
    forged_status = liar.pack(liar.mav.radio_status_encode(1, 2, 3, 4, 5, 6, 7))
    ep.receive(forged_status, ep.t)
    ep.advance_to(ep.t + 0.002)
    assert ep.codec.stats.bad_signatures == 4 and ep.codec.stats.unsigned_allowed == 0


def test_replayed_setpoint_is_refused():
    ep, peer = _setup()
    captured = []

    def genuine(m):
        data = peer.pack(actuators(peer, m.time_usec, [U] * 4))
        captured.append(data)
        return data
    for _ in range(3):
        _apply(ep, peer, genuine)
    assert ep.stats.commands_applied == 3
    # an attacker replays the companion's recorded packets, in order and the newest again
    for _ in range(2):
        _apply(ep, peer, lambda m: b"".join(captured))
    assert ep.stats.commands_applied == 3
    assert ep.codec.stats.replayed == 6
    assert ep.plant.command.motors == pytest.approx((U,) * 4, abs=1e-6)  # float32 on the wire


def test_forged_far_future_timestamp_does_not_lock_the_companion_out():
    ep, peer = _setup()
    _apply(ep, peer, lambda m: peer.pack(actuators(peer, m.time_usec, [U] * 4)))
    # same link id, sysid and compid as the companion, a timestamp a year ahead, a wrong key
    forger = PeerCodec(key=WRONG)
    forger.mav.signing.timestamp = peer.mav.signing.timestamp + 365 * 86400 * 100_000
    forged = forger.pack(actuators(forger, 0, [0.0] * 4, armed=False))
    ep.receive(forged, ep.t)
    ep.advance_to(ep.t + 0.001)
    assert ep.codec.stats.bad_signatures == 1
    for _ in range(5):
        _apply(ep, peer, lambda m: peer.pack(actuators(peer, m.time_usec, [U] * 4)))
    assert ep.stats.commands_applied == 6
    assert ep.codec.stats.replayed == 0
    assert ep.plant.command.armed
    assert ep.plant.command.motors == pytest.approx((U,) * 4, abs=1e-6)


def test_lockstep_over_udp_only_an_authentic_setpoint_releases_a_frame(tmp_path):
    key_file = tmp_path / "vehicle.key"
    fd = os.open(key_file, os.O_WRONLY | os.O_CREAT, 0o600)
    os.write(fd, KEY.hex().encode() + b"\n")
    os.close(fd)
    for key, expect_applied in ((KEY, True), (None, False)):
        peer = UdpPeer(key=key)
        try:
            argv = ["--link", peer.address, "--clock", "lockstep", "--duration-s", "0.4",
                    "--signing-key", str(key_file), "--lockstep-timeout-s", "0.05", "--quiet"]
            with sitl_running(argv) as run:
                got = serve_frames(peer, run, lambda m, msgs: peer.send(
                    actuators(peer.codec, m.time_usec, [U] * 4)), max_frames=100)
                run.wait(10.0)
            ep = run.sitl.endpoint.stats
            if expect_applied:
                # the plant's frames carried signatures pymavlink verified with the key
                assert len(of_type(got, "HIGHRES_IMU")) == 20
                assert ep.commands_applied == 20 and run.stats.lockstep_timeouts == 0
            else:
                # pymavlink without a key reads signed frames and answers unsigned: the plant
                # refuses every answer and waits out every frame (before the fix, the server's
                # look-ahead took an unsigned answer as the frame's setpoint)
                assert len(of_type(got, "HIGHRES_IMU")) == 20
                assert ep.commands_applied == 0
                assert run.stats.lockstep_timeouts == 20
                assert run.sitl.links[0].stats.unsigned_rejected == 20
        finally:
            peer.close()


def test_the_plants_oneshots_are_not_refused_as_replays_on_a_signed_link():
    """STATUSTEXT and TIMESYNC answers wait for the next frame and go after its IMU: encoded
    when queued, their signing timestamps were older than the IMU's before them, and the
    companion refused every one as a replay (its TIMESYNC never answered on a signed link)."""
    from mavhil.link import Codec

    ep = pure_endpoint(signing=Signing(KEY))
    companion = Codec(1, 191, Signing(KEY))
    got = []
    for k in range(10):
        ep.say(6, f"note {k}")
        ep.frame()
        t_next = (round(ep.t / ep.frame_period) + 1) * ep.frame_period
        for _ in range(1000):  # bounded: each pass delivers a frame or reaches t_next
            if ep.t >= t_next - 1e-9:
                break
            for d in ep.advance_to(t_next, stop_at_frame=True):
                got += companion.decode(d.data)
                ep.receive(companion.encode(companion.mav.timesync_encode(0, 1000 + k)), ep.t)
    kinds = [m.get_type() for m in got]
    assert companion.stats.replayed == 0 and companion.stats.signature_errors == 0
    assert kinds.count("STATUSTEXT") >= 9 and kinds.count("TIMESYNC") >= 9
    assert kinds.count("HIGHRES_IMU") == 10
