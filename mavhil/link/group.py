"""`LinkGroup`: several links that act as one, for a program with more than one ground station
on different transports (``mavhil companion --gcs udpout:… --gcs udpin:… --gcs /dev/ttyUSB1,57600``).

What is sent goes out on every link; what any link receives comes in. Each link keeps its own
codec (its sequence numbers, its parser: a TCP or serial stream is never mixed with another's
bytes), statistics, signing state and tlog, so each ground station sees a whole, in-order
stream. The messages of a `send` are packed once per link (a few µs a message).

Several ground stations on *one* UDP port need no group: a ``udpin`` link with
``peers="many"`` serves them all (`mavhil.link.peers`).
"""

from __future__ import annotations

import select
from typing import Sequence

from mavhil.errors import LinkError
from mavhil.link.connection import Link

__all__ = ["LinkGroup"]


class LinkGroup:
    """Links (at least one) used through the subset of `Link` a ground-station side needs:
    ``mav`` (to build messages: ``mav.heartbeat_encode(...)``; its ``*_send`` methods would
    write on the first link only, so send with ``send``), ``send``, ``send_many``, ``recv``,
    ``filenos``, ``close`` (each link), ``connected`` (any), ``address`` (the addresses
    joined by ", "). ``links``: the links, in order."""

    def __init__(self, links: Sequence[Link]):
        if not links:
            raise ValueError("a LinkGroup needs at least one link")
        self.links = tuple(links)
        self.mav = self.links[0].mav
        self.address = ", ".join(link.address for link in self.links)
        self.closed = False

    # ------------------------------------------------------------ out

    def send(self, msg) -> None:
        """`Link.send` on each link: each packs ``msg`` with its own sequence and signature."""
        self._check()
        for link in self.links:
            link.send(msg)

    def send_many(self, msgs) -> None:
        """`Link.send_many` on each link: one datagram (or write) per link."""
        self._check()
        msgs = list(msgs)
        for link in self.links:
            link.send_many(msgs)

    # ------------------------------------------------------------ in

    def recv(self, timeout: float = 0.0) -> list:
        """What every link has now (each `Link.recv` bounded by its ``max_reads``), in link
        order; if none had anything, waits up to ``timeout`` s for any, then reads again."""
        self._check()
        out = []
        for link in self.links:
            out.extend(link.recv())
        if not out and timeout > 0.0:
            ready, _, _ = select.select(self.filenos(), [], [], timeout)
            if ready:
                for link in self.links:
                    out.extend(link.recv())
        return out

    def filenos(self) -> list[int]:
        """Every link's descriptor (ask again after each recv: a tcpin link changes it)."""
        return [fd for link in self.links for fd in link.filenos()]

    # ------------------------------------------------------------ plumbing

    @property
    def connected(self) -> bool:
        return any(link.connected for link in self.links)

    def take_notes(self) -> list[str]:
        return [n for link in self.links for n in link.take_notes()]

    def close(self) -> None:
        """Close every link (each even if another fails). Idempotent."""
        if self.closed:
            return
        self.closed = True
        errors = []
        for link in self.links:
            try:
                link.close()
            except Exception as e:  # noqa: BLE001 - the others are closed all the same
                errors.append(e)
        if errors:
            raise errors[0]

    def _check(self) -> None:
        if self.closed:
            raise LinkError(self.address, "link is closed")

    def __enter__(self) -> "LinkGroup":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"LinkGroup({self.address!r}, connected={self.connected})"
