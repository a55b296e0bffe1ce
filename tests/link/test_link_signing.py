"""MAVLink 2 signing: what is accepted, what is refused and counted, and pymavlink's two flaws."""

import hashlib
import os
import stat

import pytest
from pymavlink.dialects.v10 import common as mavlink1

from mavhil.errors import ConfigError
from mavhil.link import Codec, Signing, key_from_passphrase, load_key_file, mavlink2
from mavhil.link.signing import (SIGNING_EPOCH_UNIX, default_key_path, signature_timestamp,
                                 user_key, verify_signature)
from mavhil.link.stats import MAX_REFUSED_REASONS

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


def test_default_key_path_follows_xdg_config_home_then_home(tmp_path):
    xdg, home = tmp_path / "xdg", tmp_path / "home"
    assert default_key_path({"XDG_CONFIG_HOME": str(xdg), "HOME": str(home)}) == \
        xdg / "mavhil" / "signing.key"
    for unset in ({}, {"XDG_CONFIG_HOME": ""}, {"XDG_CONFIG_HOME": "relative/dir"}):
        assert default_key_path({**unset, "HOME": str(home)}) == \
            home / ".config" / "mavhil" / "signing.key"


def test_user_key_is_created_on_first_use_private_and_kept(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    path, key = user_key()
    assert path == tmp_path / "config" / "mavhil" / "signing.key"
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert stat.S_IMODE(os.stat(path.parent).st_mode) == 0o700
    assert len(key) == 32 and user_key() == (path, key)     # the same key every time after
    assert not (tmp_path / "home").exists()
    other = tmp_path / "chosen.key"
    assert user_key(other)[0] == other and stat.S_IMODE(os.stat(other).st_mode) == 0o600


def test_a_key_file_that_is_a_folder_or_unreadable_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="is a directory"):
        load_key_file(tmp_path)
    with pytest.raises(ConfigError, match="cannot create"):
        load_key_file(tmp_path / "no-such-folder" / "k.key")


def test_a_passphrase_key_written_as_hex_is_the_key_mavproxy_derives(tmp_path):
    """README: a key file MAVProxy's ``signing key PASSPHRASE`` matches: SHA-256 of the
    passphrase in hex, as ``printf %s PASSPHRASE | sha256sum | cut -c1-64`` writes it."""
    path = tmp_path / "signing.key"
    path.write_text(hashlib.sha256(b"my long passphrase").hexdigest() + "\n")
    os.chmod(path, 0o600)
    assert load_key_file(path) == key_from_passphrase("my long passphrase")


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


def test_a_peer_ahead_within_a_minute_is_heard_but_our_timestamp_stays_our_clock():
    tx = Codec(1, 1, signing(t=NOW + 20.0))                  # its clock 20 s ahead of ours
    rx = Codec(2, 191, signing(t=NOW))
    pkt = hb(tx)
    assert len(rx.decode(pkt)) == 1
    ours = signature_timestamp(hb(rx))
    assert ours < signature_timestamp(pkt)                  # not adopted (mavhil.link.signing)
    assert ours == int((NOW - SIGNING_EPOCH_UNIX) * 1e5)


TEN_YEARS_S = 10 * 365.25 * 86400.0


def test_a_correctly_signed_packet_ten_years_ahead_locks_nobody_out():
    """One packet signed with the real key but stamped +10 years, on the real peer's own stream
    (same ids, same link id): refused, counted; the real peer, on its stream and on a fresh
    link id, is still heard; our own timestamp stays at our clock."""
    rx = Codec(1, 1, signing(t=NOW))
    gcs = Codec(255, 190, signing(t=NOW))
    assert len(rx.decode(hb(gcs))) == 1
    future = Codec(255, 190, signing(t=NOW + TEN_YEARS_S))  # the key, a clock 10 years ahead
    assert rx.decode(hb(future)) == []
    assert rx.stats.future == 1 and rx.stats.refused == {"future timestamp": 1}
    assert len(rx.decode(b"".join(hb(gcs) for _ in range(3)))) == 3   # its stream goes on
    fresh = Codec(255, 190, signing(t=NOW, link_id=7))      # the real peer, a new link id
    assert len(rx.decode(hb(fresh))) == 1
    assert rx.stats.replayed == rx.stats.stale_streams == 0
    ours = signature_timestamp(hb(rx))
    assert ours < int((NOW + 1.0 - SIGNING_EPOCH_UNIX) * 1e5)  # not dragged ahead
    assert rx.peek(hb(future)) == [] and not rx.accepts(hb(future))  # makes no peer


def test_future_slack_is_a_setting_and_must_be_positive():
    rx = Codec(1, 1, signing(t=NOW, future_slack_s=3600.0))
    assert len(rx.decode(hb(Codec(255, 190, signing(t=NOW + 1800.0))))) == 1
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="future_slack_s"):
            signing(future_slack_s=bad)


def mavlink1_command(arm=1.0):
    """A MAVLink 1 COMMAND_LONG ARM (start marker 0xFE), as a v1-only ground station sends."""
    mav = mavlink1.MAVLink(None, 255, 190)
    return mav.command_long_encode(1, 1, 400, 0, arm, 0, 0, 0, 0, 0, 0).pack(mav)


@pytest.mark.parametrize("key", [None, KEY], ids=["unsigned link", "signed link"])
def test_mavlink1_frames_are_refused_and_counted(key):
    rx = Codec(1, 1, signing() if key else None)
    v1 = mavlink1_command()
    assert v1[0] == 0xFE
    assert not rx.accepts(v1) and rx.peek(v1) == []         # makes no peer
    assert rx.decode(v1 + v1) == []
    assert rx.stats.mavlink1 == 2 and rx.stats.refused == {"MAVLink 1": 2}
    assert rx.stats.packets_in == 0 and rx.stats.crc_errors == 0
    sender = Codec(255, 190, signing() if key else None)
    assert len(rx.decode(hb(sender))) == 1                  # MAVLink 2 still heard


def test_refusals_are_counted_by_reason_and_unsigned_by_type(pair):
    tx, rx = pair
    plain = Codec(255, 190)
    arm = plain.encode(plain.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    setp = plain.encode(plain.mav.param_set_encode(1, 1, b"TPD_K_PH", 9.0, 9))
    p1 = hb(tx)
    rx.decode(arm + arm + setp + hb(plain) + p1 + p1 + hb(Codec(1, 1, signing(OTHER))))
    assert rx.stats.refused == {"unsigned COMMAND_LONG": 2, "unsigned PARAM_SET": 1,
                                "unsigned HEARTBEAT": 1, "replay": 1, "bad signature": 1}
    assert rx.stats.refusals == 6 == rx.stats.signature_errors
    assert "refused unsigned COMMAND_LONG 2" in rx.stats.summary()


def test_refusal_reasons_are_bounded():
    """Unsigned packets are counted by type for the first MAX_REFUSED_REASONS types, the rest
    together: whoever sends, the statistics stay small."""
    rx = Codec(1, 1, signing())
    plain = Codec(255, 190)
    types = sorted(mavlink2.mavlink_map.values(), key=lambda c: c.msgname)[:60]
    refused = 0
    for cls in types:
        pkt = plain.encode(_default(cls))
        if not pkt:  # a type whose all-zero fields do not pack (counted, not raised)
            continue
        refused += rx.decode(pkt) == []
    assert refused > 40
    assert len(rx.stats.refused) == MAX_REFUSED_REASONS + 1
    assert rx.stats.refused["unsigned (other types)"] == refused - MAX_REFUSED_REASONS
    assert sum(rx.stats.refused.values()) == rx.stats.refusals == refused


def _default(cls):
    """A message of type ``cls`` with every field zero (arrays of zeros, empty strings)."""
    args = []
    for name, ftype, length in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths):
        if ftype == "char":
            args.append(b"")
        elif length:
            args.append([0] * length)
        else:
            args.append(0)
    return cls(*args)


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
