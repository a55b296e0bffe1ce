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


def screen_text(app) -> str:
    """What the terminal shows, as plain text."""
    return "\n".join(strip.text for strip in app.screen._compositor.render_strips())


class Peer:
    """The vehicle side: collects what the console sends and can answer it."""

    def __init__(self):
        self.conn, self.port = udp_peer()
        self.got: list = []
        self.params = {"ATT_KP": 4.5, "ATT_KD": 0.2, "ALT_KP": 1.0}
        self.refuse: set[str] = set()
        self.ack_estop = False
        self.ignore_lists = 0  # PARAM_REQUEST_LIST left unanswered (a vehicle not up yet)
        self.skip: set[int] = set()  # indices left out of a list answer (lost on the way)

    def poll(self) -> None:
        for _ in range(10000):
            msg = self.conn.recv_msg()
            if msg is None:
                return
            if msg.get_type() == "BAD_DATA":
                continue
            self.got.append(msg)
            self.answer(msg)

    def answer(self, msg) -> None:
        mav = self.conn.mav
        t = msg.get_type()
        if t == "PARAM_REQUEST_LIST":
            if self.ignore_lists > 0:
                self.ignore_lists -= 1
                return
            for i, (k, v) in enumerate(self.params.items()):
                if i not in self.skip:
                    mav.param_value_send(k.encode(), v, 9, len(self.params), i)
        elif t == "PARAM_REQUEST_READ":
            names = list(self.params)
            if 0 <= msg.param_index < len(names):
                k = names[msg.param_index]
                mav.param_value_send(k.encode(), self.params[k], 9, len(names), msg.param_index)
        elif t == "PARAM_SET":
            name = msg.param_id
            if name not in self.refuse:
                self.params[name] = msg.param_value
            i = list(self.params).index(name)
            mav.param_value_send(name.encode(), self.params[name], 9, len(self.params), i)
        elif t == "COMMAND_LONG" and msg.command == 400 and self.ack_estop:
            mav.command_ack_send(400, 0)
        elif t == "TIMESYNC" and msg.tc1 == 0:
            mav.timesync_send(12345, msg.ts1)

    def heartbeat(self, armed: bool, custom_mode: int, system_status: int = 4) -> None:
        self.conn.mav.heartbeat_send(2, 12, 1 | (128 if armed else 0), custom_mode,
                                     system_status)

    def of(self, mtype: str) -> list:
        return [m for m in self.got if m.get_type() == mtype]

    def close(self) -> None:
        self.conn.close()


async def until(pilot, cond, peer: Peer | None = None, loops: int = 1000, dt: float = 0.01):
    """Poll (bounded) until ``cond()`` holds, serving the peer meanwhile."""
    for _ in range(loops):
        if peer is not None:
            peer.poll()
        if cond():
            return True
        await pilot.pause(dt)
    raise AssertionError("condition not met")
