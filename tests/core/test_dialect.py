"""The one dialect every link speaks (mavhil/dialect.py): pymavlink's ``development``, a superset
of ``common`` that a peer speaking ``common`` reads as before."""

from __future__ import annotations

from pymavlink.dialects.v20 import common

from mavhil import wire
from mavhil.contract import M as contract_dialect
from mavhil.dialect import DIALECT, mavlink2
from mavhil.link import Codec


def test_every_common_message_is_the_same_in_the_dialect():
    for msg_id, cls in common.mavlink_map.items():
        ours = mavlink2.mavlink_map[msg_id]
        assert (ours.msgname, ours.crc_extra, ours.fieldnames, ours.fieldtypes) == \
            (cls.msgname, cls.crc_extra, cls.fieldnames, cls.fieldtypes), cls.msgname


def test_every_common_enum_value_is_the_same_in_the_dialect():
    for name, value in vars(common).items():
        if name.isupper() and isinstance(value, int) and not name.endswith("_ENUM_END"):
            assert getattr(mavlink2, name) == value, name


def test_the_standard_modes_messages_are_there():
    for name in ("AVAILABLE_MODES", "CURRENT_MODE", "AVAILABLE_MODES_MONITOR"):
        assert getattr(mavlink2, f"MAVLINK_MSG_ID_{name}") in mavlink2.mavlink_map
        assert not hasattr(common, f"MAVLINK_MSG_ID_{name}")


def test_the_core_and_its_links_use_it():
    assert mavlink2.__name__.endswith(f".{DIALECT}")
    assert wire.M is mavlink2 and contract_dialect is mavlink2
    codec, peer = Codec(1, 1), Codec(255, 190)
    sent = mavlink2.MAVLink_current_mode_message(4, 2, 2)
    (got,) = peer.decode(codec.encode(sent))
    assert got.get_type() == "CURRENT_MODE" and got.custom_mode == 2


def test_pymavlink_takes_its_fast_crc():
    """fastcrc is a dependency (pymavlink 2.4.50 requires it, older releases do not): without
    it pymavlink falls back to a per-byte Python loop, the same checksums at 4x the cost of
    packing a message and a third more for the frame's encode and decode (bench/frame.py)."""
    assert mavlink2.x25crc.__name__ == "_x25crc_fast"
    payload = bytes(range(40))
    slow = mavlink2._x25crc_slow(payload)
    assert mavlink2.x25crc(payload).crc == slow.crc
