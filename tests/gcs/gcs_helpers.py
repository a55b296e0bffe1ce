"""Helpers for the console tests: real pymavlink messages, a manual clock, a UDP peer.

A module of its own (not conftest) so the tests can import it by a name no other folder uses.
"""

from __future__ import annotations

import mavhil  # noqa: F401  (MAVLINK20 before pymavlink)
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink


class ManualClock:
    """A clock the test advances by hand."""

    def __init__(self, t: float = 1000.0):
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


class Feed:
    """Packs messages as a vehicle would (sysid 1, compid 1) and parses them back, so the model
    sees real pymavlink objects with sequence numbers; ``drop`` packs and throws away."""

    def __init__(self, sysid: int = 1, compid: int = 1):
        self.tx = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True

    def make(self, name: str, *args, **kw):
        msg = getattr(self.tx, name + "_encode")(*args, **kw)
        buf = msg.pack(self.tx)
        self.tx.seq = (self.tx.seq + 1) % 256
        out = self.rx.parse_buffer(bytes(buf))
        assert out and len(out) == 1
        return out[0]

    def drop(self, name: str, *args, **kw) -> None:
        msg = getattr(self.tx, name + "_encode")(*args, **kw)
        msg.pack(self.tx)
        self.tx.seq = (self.tx.seq + 1) % 256


def udp_peer():
    """A vehicle-side peer on an ephemeral loopback port: (conn, port). Caller closes it."""
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=1)
    return conn, conn.port.getsockname()[1]
