"""PROTOCOL_VERSION, which no bundled pymavlink dialect has, built by pymavlink's mavgen from its
XML definition (mavhil/link/extra.py) and sent through an ordinary link's codec."""

from __future__ import annotations

from mavhil.link import Codec, Signing, extra


def test_mavgen_builds_the_message_the_c_library_knows():
    msg = extra.protocol_version()
    assert msg.id == extra.PROTOCOL_VERSION_ID == 300 and msg.msgname == "PROTOCOL_VERSION"
    assert msg.crc_extra == 217  # MAVLINK_MSG_ID_PROTOCOL_VERSION_CRC of the C headers
    assert (msg.version, msg.min_version, msg.max_version) == (200, 200, 200)


def test_it_travels_through_a_links_codec_signed_or_not():
    for signing in (None, Signing(key=bytes(range(32)))):
        codec = Codec(1, 1, signing)
        data = codec.encode(extra.protocol_version(spec_hash=b"\x01" * 8))
        (got,) = extra.parser().parse_buffer(data)
        assert got.get_type() == "PROTOCOL_VERSION" and got.max_version == 200
        assert (got.get_srcSystem(), got.get_srcComponent()) == (1, 1)
        assert list(got.spec_version_hash) == [1] * 8
        assert codec.stats.packets_out == 1
        # a link's own parser does not know it: counted, nothing raised
        peer = Codec(255, 190, signing)
        assert peer.decode(data) == [] and peer.stats.unknown_messages == 1


def test_when_mavgen_cannot_run_the_messages_are_unavailable_not_a_crash(monkeypatch):
    from mavhil.link import extra

    def no_tmp():
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(extra, "_generated", no_tmp)
    monkeypatch.setattr(extra, "_unavailable", None)
    assert extra.prepare() is False
    assert "Read-only" in extra.unavailable()
