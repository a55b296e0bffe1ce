"""MAVLink 2 signing: what is accepted, what is refused and counted, and pymavlink's two flaws."""

import hashlib
import os
import stat

import pytest

from mavhil.errors import ConfigError
from mavhil.link import Codec, Signing, key_from_passphrase, load_key_file, mavlink2
from mavhil.link.signing import SIGNING_EPOCH_UNIX, signature_timestamp, verify_signature

KEY = key_from_passphrase("correct horse battery staple")
OTHER = key_from_passphrase("wrong")
NOW = 1_750_000_000.0          # a fixed wall clock (Unix s) for deterministic timestamps


def signing(key=KEY, t=NOW, **kw):
    return Signing(key=key, wall_clock=lambda: t, **kw)


def hb(c):
    return c.encode(c.mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_GENERIC,
                                           0, 0, 0))


def radio_status(c):
    return c.encode(c.mav.radio_status_encode(200, 190, 50, 40, 30, 0, 0))


def with_timestamp(pkt, ts):
    """The same packet with its signing timestamp rewritten (signature left as it was)."""
    b = bytearray(pkt)
    b[-12:-6] = ts.to_bytes(6, "little")
    return bytes(b)


@pytest.fixture
def pair():
    return Codec(1, 1, signing()), Codec(2, 191, signing())


def test_key_from_passphrase_is_sha256():
    assert KEY == hashlib.sha256(b"correct horse battery staple").digest() and len(KEY) == 32


def test_key_file_created_0600_and_read_back(tmp_path):
    path = tmp_path / "vehicle.key"
    k1 = load_key_file(path)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert len(k1) == 32 and load_key_file(path) == k1
    assert Signing.from_key_file(path).key == k1


def test_key_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_key_file(tmp_path / "missing.key", create=False)
    bad = tmp_path / "bad.key"
    bad.write_text("not a key\n")
    os.chmod(bad, 0o600)
    with pytest.raises(ConfigError, match="bad.key"):
        load_key_file(bad)


def test_outgoing_is_signed_mavlink2(pair):
    tx, _ = pair
    pkt = hb(tx)
    assert pkt[0] == 0xFD and pkt[2] & mavlink2.MAVLINK_IFLAG_SIGNED
    assert verify_signature(KEY, pkt) and not verify_signature(OTHER, pkt)
    assert signature_timestamp(pkt) >= int((NOW - SIGNING_EPOCH_UNIX) * 1e5)


def test_good_packets_accepted_and_marked_signed(pair):
    tx, rx = pair
    msgs = rx.decode(hb(tx) + hb(tx))
    assert len(msgs) == 2 and all(m.get_signed() for m in msgs)
    assert rx.stats.signature_errors == 0


def test_unsigned_rejected_and_counted(pair):
    _, rx = pair
    plain = Codec(1, 1)
    assert rx.decode(hb(plain)) == []
    assert rx.stats.unsigned_rejected == 1 and rx.stats.packets_in == 0


def test_wrong_key_rejected_and_counted(pair):
    _, rx = pair
    intruder = Codec(1, 1, signing(OTHER))
    assert rx.decode(hb(intruder)) == []
    assert rx.stats.bad_signatures == 1


def test_replayed_packets_rejected(pair):
    tx, rx = pair
    p1, p2 = hb(tx), hb(tx)
    assert len(rx.decode(p1 + p2)) == 2
    assert rx.decode(p2) == [] and rx.decode(p1) == []      # the same again, and an older one
    assert rx.stats.replayed == 2
    assert len(rx.decode(hb(tx))) == 1                      # the real stream goes on


def test_forged_far_future_timestamp_does_not_lock_out_the_peer(pair):
    tx, rx = pair
    assert len(rx.decode(hb(tx))) == 1
    far = signature_timestamp(hb(tx)) + 10**12               # ~4 months ahead
    forged = with_timestamp(hb(tx), far)                    # old signature: no longer valid
    self_signed = hb(Codec(1, 1, signing(OTHER, t=NOW + 1e7)))   # attacker's own key, far ahead
    assert rx.decode(forged + self_signed) == []
    assert rx.stats.bad_signatures == 2
    later = [hb(tx) for _ in range(3)]
    assert len(rx.decode(b"".join(later))) == 3              # the real peer is still heard
    assert rx.mav.signing.timestamp < far                   # and our own clock was not dragged


def test_pymavlink_alone_is_locked_out_by_a_forged_timestamp():
    """Documents flaw (a): why the codec checks signatures itself."""
    tx = Codec(1, 1, signing())
    parser = mavlink2.MAVLink(None, 2, 191)
    parser.robust_parsing = True
    parser.signing.secret_key = KEY
    first = parser.parse_buffer(hb(tx))
    assert first[0].get_type() == "HEARTBEAT"
    parser.parse_buffer(with_timestamp(hb(tx), signature_timestamp(hb(tx)) + 10**12))
    after = parser.parse_buffer(hb(tx))
    if after and after[0].get_type() == "HEARTBEAT":
        pytest.skip("this pymavlink no longer records a timestamp before checking the signature")
    assert after[0].get_type() == "BAD_DATA"


def test_allow_list_admits_unsigned_radio_status_but_not_badly_signed(pair):
    _, rx = pair
    sik = Codec(1, 68)                                        # a SiK radio injects RADIO_STATUS
    got = rx.decode(radio_status(sik))
    assert [m.get_type() for m in got] == ["RADIO_STATUS"] and not got[0].get_signed()
    assert rx.stats.unsigned_allowed == 1
    assert rx.decode(radio_status(Codec(1, 68, signing(OTHER)))) == []
    assert rx.stats.bad_signatures == 1
    assert rx.decode(hb(sik)) == []                           # only the listed ids
    assert rx.stats.unsigned_rejected == 1


def test_pymavlink_callback_admits_badly_signed_packets():
    """Documents flaw (b): pymavlink asks allow_unsigned_callback for bad signatures too."""
    parser = mavlink2.MAVLink(None, 2, 191)
    parser.robust_parsing = True
    parser.signing.secret_key = KEY
    parser.signing.allow_unsigned_callback = lambda mav, msgid: msgid == mavlink2.MAVLINK_MSG_ID_RADIO_STATUS
    got = parser.parse_buffer(radio_status(Codec(1, 68, signing(OTHER))))
    if got and got[0].get_type() == "BAD_DATA":
        pytest.skip("this pymavlink no longer admits badly signed packets through the callback")
    assert got[0].get_type() == "RADIO_STATUS"


def test_allow_list_is_configurable():
    rx = Codec(2, 191, signing(allow_unsigned=frozenset()))
    assert rx.decode(radio_status(Codec(1, 68))) == [] and rx.stats.unsigned_rejected == 1


def test_new_stream_more_than_a_minute_behind_is_refused():
    rx = Codec(2, 191, signing(t=NOW))
    stale = Codec(1, 1, signing(t=NOW - 120.0))
    recent = Codec(1, 2, signing(t=NOW - 30.0))
    assert rx.decode(hb(stale)) == [] and rx.stats.stale_streams == 1
    assert len(rx.decode(hb(recent))) == 1


def test_streams_are_per_sender_and_link_id():
    rx = Codec(2, 191, signing(t=NOW))
    a = Codec(1, 1, signing(t=NOW + 5.0))
    b = Codec(1, 2, signing(t=NOW))                          # older timestamps, other component
    c = Codec(1, 1, signing(t=NOW, link_id=3))               # same ids, another link id
    assert len(rx.decode(hb(a) + hb(b) + hb(c))) == 3
    assert {k[0] for k in rx.stream_timestamps} == {0, 3}


def test_our_timestamp_follows_the_newest_accepted(pair):
    tx = Codec(1, 1, signing(t=NOW + 20.0))
    rx = Codec(2, 191, signing(t=NOW))
    pkt = hb(tx)
    rx.decode(pkt)
    assert rx.mav.signing.timestamp >= signature_timestamp(pkt)
    out = hb(rx)
    assert signature_timestamp(out) >= signature_timestamp(pkt)


def test_peek_checks_signatures_without_advancing_the_stream(pair):
    tx, rx = pair
    pkt = hb(tx)
    assert [m.get_type() for m in rx.peek(pkt)] == ["HEARTBEAT"]
    assert rx.peek(pkt)  # looked at twice: still new, nothing recorded
    assert rx.stream_timestamps == {} and rx.stats.replayed == 0
    assert [m.get_type() for m in rx.decode(pkt)] == ["HEARTBEAT"]
    assert rx.peek(pkt) == []  # now a replay, refused by the look as by decode
    assert rx.decode(pkt) == [] and rx.stats.replayed == 1
    forged = Codec(1, 1, signing(OTHER))
    assert rx.peek(hb(forged)) == [] and rx.stats.bad_signatures == 0
