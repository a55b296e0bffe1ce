"""`Link`: one MAVLink 2 connection over a socket or a serial port, with signing, TIMESYNC,
statistics and tlog recording. Built from `Codec` (bytes <-> messages) and a transport."""

from __future__ import annotations

import os
import select
import time
from typing import Callable, Optional, Union

from mavhil.errors import LinkError
from mavhil.link.address import LinkAddress, parse_address
from mavhil.link.codec import Codec
from mavhil.link.peers import PEER_TIMEOUT_S, Peers, check_policy
from mavhil.link.signing import Signing

#: transports whose every read is one whole datagram (mavhil.link.codec: ``datagrams``)
DATAGRAM_KINDS = frozenset({"udpin", "udpout", "memory"})
from mavhil.link.stats import LinkStats
from mavhil.link.timesync import Timesync
from mavhil.link.tlog import TlogWriter
from mavhil.link.transport import Transport, open_transport

__all__ = ["Link", "open_link"]


class Link:
    """An open MAVLink 2 link. Make one with `open_link`.

    Sending: ``send(msg)`` for a message object (``link.mav.heartbeat_encode(...)``), or
    ``link.mav.heartbeat_send(...)`` directly; both sign, count, record and write at once.
    Receiving: ``recv(timeout)`` drains what is available (bounded) and returns accepted
    messages. TIMESYNC is handled inside `recv`: requests are answered at once, replies feed the
    estimator, our own requests go out every ``timesync_period_s``; TIMESYNC messages are not
    returned. ``fileno()`` for select (ask again after each recv: a tcpin link changes it).

    Attributes: ``address`` (the string), ``parsed`` (`LinkAddress`), ``mav`` (pymavlink MAVLink),
    ``codec``, ``stats`` (`LinkStats`), ``timesync`` (`Timesync`), ``transport``.
    """

    def __init__(self, parsed: LinkAddress, transport: Transport, codec: Codec, timesync: Timesync,
                 *, clock: Callable[[], float], tlog: Optional[TlogWriter], owns_tlog: bool):
        self.address = parsed.text
        self.parsed = parsed
        self.transport = transport
        self.codec = codec
        self.mav = codec.mav
        self.stats: LinkStats = codec.stats
        self.timesync = timesync
        self.clock = clock
        self._tlog = tlog
        self._owns_tlog = owns_tlog
        self.closed = False
        codec.output = self._write

    # -- I/O ----------------------------------------------------------------------------------
    def _write(self, buf) -> None:
        if self.closed:
            raise LinkError(self.address, "link is closed")
        if not self.transport.write(buf):
            self.stats.tx_dropped += 1

    def send(self, msg) -> None:
        """Encode `msg` (a pymavlink message object) and write it; a packet the transport cannot
        take now (no udpin peer yet, TCP disconnected, buffer full) is counted in
        ``stats.tx_dropped``, never queued."""
        self._write(self.codec.encode(msg))

    def send_many(self, msgs) -> None:
        """Encode several messages and write them as one chunk (one UDP datagram: a frame's
        messages cost one syscall and one wake-up of the receiver; pymavlink and MAVProxy
        receivers parse several packets per datagram)."""
        encode = self.codec.encode
        self._write(b"".join([encode(m) for m in msgs]))

    def send_bytes(self, buf) -> None:
        """Write already-encoded packet bytes (from this link's codec) as they are."""
        self._write(buf)

    def recv(self, timeout: float = 0.0) -> list:
        """Messages accepted since the last call. Waits up to `timeout` seconds for the first
        bytes if none are ready (0: never waits), then reads at most ``max_reads`` chunks.
        Also answers TIMESYNC, sends a due TIMESYNC request, and flushes the tlog."""
        if self.closed:
            raise LinkError(self.address, "link is closed")
        t = self.transport
        chunks = t.read()
        if not chunks and timeout > 0.0:
            r, _, _ = select.select([t.fileno()], [], [], timeout)
            if r:
                chunks = t.read()
        out = []
        decode = self.codec.decode
        for data in chunks:
            out.extend(decode(data))
        if out:
            out = self._service_timesync(out)
        if self.timesync.period_ns is not None and t.connected:
            req = self.timesync.poll(self._now_ns())
            if req is not None:
                self.send(req)
        if self._tlog is not None:
            self._tlog.flush()
        return out

    def _now_ns(self) -> int:
        return int(self.clock() * 1e9)

    def _service_timesync(self, msgs: list) -> list:
        kept = []
        for m in msgs:
            if m._type == "TIMESYNC":
                reply = self.timesync.handle(m, self._now_ns())
                if reply is not None:
                    self.send(reply)
                else:
                    self._copy_timesync()
            else:
                kept.append(m)
        return kept

    def _copy_timesync(self) -> None:
        est = self.timesync.estimator
        if est is not None:
            s = self.stats
            s.rtt_s, s.rtt_min_s, s.clock_offset_s = est.rtt_s, est.rtt_min_s, est.offset_s
            s.timesync_samples = est.samples

    # -- plumbing -----------------------------------------------------------------------------
    def fileno(self) -> int:
        return self.transport.fileno()

    def filenos(self) -> list[int]:
        """``[fileno()]``: what to wait on (a `LinkGroup` has one per link)."""
        return [self.transport.fileno()]

    @property
    def connected(self) -> bool:
        """False while a udpin link has no peer yet or a TCP peer has gone."""
        return self.transport.connected

    def take_notes(self) -> list[str]:
        """What happened to the connection since the last call ("TCP … closed: reconnecting",
        "… reconnected"), each prefixed with the link's address: for the program to say."""
        notes = self.transport.take_notes()
        return [f"{self.address}: {n}" for n in notes] if notes else notes

    @property
    def local_address(self):
        """(host, port) of our socket (the ephemeral port for ``udpin:…:0``), None for serial."""
        return self.transport.local_address

    @property
    def peer_address(self):
        """(host, port) we send to: a udpin link's peer (the newest of many), the udpout or
        TCP destination; None before a udpin link has a peer, and for serial."""
        return self.transport.peer_address

    @property
    def peers(self) -> tuple:
        """The (host, port) of every peer a udpin link serves now (`mavhil.link.peers`);
        ``(peer_address,)`` or ``()`` for the other kinds."""
        table = getattr(self.transport, "peers", None)
        if table is not None:
            return table.peers
        peer = self.transport.peer_address
        return (peer,) if peer is not None else ()

    def flush(self) -> None:
        """Flush the tlog (call once per frame if you send after the frame's recv)."""
        if self._tlog is not None:
            self._tlog.flush()

    def close(self) -> None:
        """Close the transport, and the tlog if this link opened it. Idempotent."""
        if self.closed:
            return
        self.closed = True
        try:
            self.transport.close()
        finally:
            if self._tlog is not None:
                if self._owns_tlog:
                    self._tlog.close()
                else:
                    self._tlog.flush()

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Link({self.address!r}, connected={self.connected})"


def open_link(address: str, *, source_system: int, source_component: int,
              signing: Optional[Signing] = None,
              tlog: Union[None, str, os.PathLike, TlogWriter] = None,
              stats: bool = True, clock: Callable[[], float] = time.monotonic,
              timesync_period_s: Optional[float] = 1.0, stats_window_s: float = 2.0,
              max_reads: int = 64, connect_timeout_s: float = 2.0,
              peers: str = "one", peer_timeout_s: float = PEER_TIMEOUT_S,
              wrap: Optional[Callable[[Transport], Transport]] = None) -> Link:
    """Open a MAVLink 2 link from an address string (`mavhil.link.address` lists the forms).

    source_system, source_component: our ids. signing: a `Signing` or None. tlog: a path (opened
    and closed by the link) or a `TlogWriter` (shared; flushed, not closed). stats: False keeps only
    totals and error counters (no per-type rates, no per-sender loss). clock: seconds, monotonic,
    for rates and TIMESYNC (ns = clock()·1e9). timesync_period_s: our TIMESYNC request interval
    (None: only answer). max_reads: chunks read per recv (bounds its work). peers, peer_timeout_s:
    whom a udpin link serves (`mavhil.link.peers`): "one" (a vehicle link: bound to the first
    sender of a packet this link accepts, taken over only after peer_timeout_s of its silence)
    or "many" (a GCS link: every sender heard within peer_timeout_s); other kinds have one
    peer by nature and ignore both. wrap: a decorator put around the opened transport (the
    lockstep pipeline's datagram gate), or None.

    Raises LinkError naming `address` if it is malformed or cannot be opened.
    """
    parsed = parse_address(address)
    check_policy(peers, peer_timeout_s)  # before anything is opened
    owns_tlog = False
    writer: Optional[TlogWriter] = None
    if tlog is not None:
        if isinstance(tlog, TlogWriter):
            writer = tlog
        else:
            try:
                writer = TlogWriter(tlog)
            except OSError as e:
                raise LinkError(address, f"cannot open tlog {os.fspath(tlog)!r}: {e.strerror}") from None
            owns_tlog = True
    link_stats = LinkStats(clock=clock, window_s=stats_window_s, detailed=stats)
    codec = Codec(source_system, source_component, signing, stats=link_stats, clock=clock, tlog=writer)
    table = Peers(peers, peer_timeout_s, valid=codec.accepts, clock=clock, stats=link_stats)
    try:
        transport = open_transport(parsed, max_reads=max_reads, connect_timeout_s=connect_timeout_s,
                                   peers=table)
    except BaseException:
        if owns_tlog:
            writer.close()
        raise
    ts = Timesync(period_s=timesync_period_s)
    codec.datagrams = transport.kind in DATAGRAM_KINDS
    if wrap is not None:
        transport = wrap(transport)
    return Link(parsed, transport, codec, ts, clock=clock, tlog=writer, owns_tlog=owns_tlog)
