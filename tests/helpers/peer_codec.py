"""An independent MAVLink 2 codec for test peers: pymavlink's own ``MAVLink`` object packs
and parses (nothing from mavhil.link), with its signing when given a key. Shared by the
plant-link peers (tests/sitl_link) and the PX4 stand-ins (tests/px4hil)."""

from __future__ import annotations

import time

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink is imported)
from pymavlink.dialects.v20 import common as mavlink2

M = mavlink2


class _Sink:
    def __init__(self):
        self.buf = bytearray()

    def write(self, b) -> None:
        self.buf.extend(b)


class PeerCodec:
    """pymavlink's own MAVLink 2 packing and parsing (with its signing when given a key);
    the ids default to the companion's (1, 191)."""

    def __init__(self, sysid: int = 1, compid: int = 191, key: bytes | None = None,
                 link_id: int = 0):
        self._sink = _Sink()
        self.mav = M.MAVLink(self._sink, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.link_id = link_id
            self.mav.signing.sign_outgoing = True
            # 10 µs units since 2015-01-01 (the spec's signing epoch)
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)

    def pack(self, msg) -> bytes:
        """Wire bytes of ``msg`` (next sequence number; signed if keyed)."""
        self.mav.send(msg)
        out = bytes(self._sink.buf)
        self._sink.buf.clear()
        return out

    def parse(self, data: bytes) -> list:
        """Messages pymavlink accepts from ``data`` (BAD_DATA dropped)."""
        msgs = self.mav.parse_buffer(data) or []
        return [m for m in msgs if m.get_type() != "BAD_DATA"]
