"""Socket-free MAVLink 2 encoding and decoding on top of pymavlink's generated dialect
(``development``, a superset of ``common``: mavhil/dialect.py).

`Codec` turns message objects into wire bytes and wire bytes back into message objects, so the
plant's radio emulation (which carries bytes between two endpoints in-process) and a socket
`Link` share one implementation of: sequence numbers, signing (with the receive-side fixes
described in `mavhil.link.signing`), statistics, and tlog recording. Packing, CRC and parsing
are pymavlink's; nothing here packs a field or computes a CRC.

Decoding never raises on bad input: a packet whose CRC fails is counted (``stats.crc_errors``)
and the parser resynchronises on the byte after its start marker, as the C library does, so one
corrupted byte costs one packet, not the rest of the datagram; stray bytes are counted in
``stats.junk_bytes``; signing rejections are counted by cause.

MAVLink 1 is refused: pymavlink's parser reads both versions, so a CRC-valid frame with the
version 1 start marker (0xFE) is counted (``stats.mavlink1``, reason "MAVLink 1") and dropped,
on every link, signed or not; it never makes a peer (`accepts`). A signed link refuses the rest
by the rules of `mavhil.link.signing`, each refusal counted under its reason
(``stats.refused``).

Parsing costs more than the rest (pymavlink's ``parse_char``/``decode``, 6–8 µs a message on
this machine, against ≈ 1 µs of accounting here; ``bench/closed_loop.py``), so a datagram that
is looked at before it is decoded — the plant's server sees a setpoint when it arrives, the
endpoint decodes it when the emulated radio delivers it — is parsed once: `Codec.peek` keeps
its parse and ``decode`` of the same bytes only does the accounting. A datagram's whole MAVLink 2
packets (each found by its length byte) go to pymavlink's ``MAVLink.decode`` one by one, as its
parser hands them over after reading them byte by byte (``parse_char``): the same messages, a
third of the parse's cost; from the first byte that is not such a packet on (a MAVLink 1
frame, stray bytes, a truncated packet, a bad CRC) the parser reads the rest as before.
"""

from __future__ import annotations

import struct
import time
from typing import Callable, Optional

from mavhil.dialect import mavlink2
from mavhil.link.signing import (Signing, signature_timestamp, signing_timestamp_now,
                                 verify_signature)
from mavhil.link.stats import LinkStats
from mavhil.link.tlog import TlogWriter

__all__ = ["Codec", "mavlink2"]

_IFLAG_SIGNED = mavlink2.MAVLINK_IFLAG_SIGNED
_STX1 = mavlink2.PROTOCOL_MARKER_V1
_STX2 = mavlink2.PROTOCOL_MARKER_V2
# a MAVLink 2 packet's length beyond its payload: header and CRC, and the signature if signed
_FRAMING = mavlink2.HEADER_LEN_V2 + 2
_FRAMING_SIGNED = _FRAMING + mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN
_NEW_STREAM_SLACK = 6000 * 1000   # one minute in 10 µs units (spec; pymavlink uses the same)
#: the reason each signing verdict is counted under in ``LinkStats.refused`` (unsigned: by type)
_REASONS = {"bad_signature": "bad signature", "replayed": "replay",
            "stale_stream": "stale stream", "future": "future timestamp"}
_COUNTERS = {"unsigned": "unsigned_rejected", "bad_signature": "bad_signatures",
             "replayed": "replayed", "stale_stream": "stale_streams", "future": "future"}
_MAX_PASSES = 100_000             # hard bound on parser iterations for one decode() call
_MAX_PEEKED = 64                  # parses kept for decode(); older ones are forgotten


class _Sink:
    """File-like object given to pymavlink's MAVLink so ``codec.mav.<name>_send(...)`` works."""

    __slots__ = ("codec",)

    def __init__(self, codec: "Codec"):
        self.codec = codec

    def write(self, buf) -> None:
        c = self.codec
        c._after_pack(buf)
        if c.output is not None:
            c.output(buf)
        else:
            c.pending.extend(buf)


class Codec:
    """MAVLink 2 encoder/decoder for one end of one link.

    source_system, source_component: our ids in every packet we encode.
    signing: a `Signing` (sign outgoing, verify incoming) or None (no signing; every CRC-valid
    MAVLink 2 packet is accepted, signed or not). stats: a `LinkStats` to update (one is
    created if None; ``detailed=False`` keeps only totals and error counters). clock: seconds
    (monotonic) for the stats. tlog: a `TlogWriter` recording every packet encoded and every packet accepted.
    output: where ``mav.<name>_send`` delivers bytes (a callable); if None they collect in
    ``pending`` (take them with `take_pending`).
    datagrams: each ``decode`` call is one whole datagram (UDP, a memory link): a partial
    packet at its end is counted (``parse_errors``) and dropped, never joined to the next
    datagram (one truncated datagram would otherwise swallow the first packet of the next:
    on the vehicle link, a frame's IMU). False for a byte stream (TCP, serial).

    Attributes: ``mav`` — the pymavlink ``MAVLink`` object (``mav.heartbeat_encode(...)`` builds a
    message, ``mav.heartbeat_send(...)`` encodes and delivers it); ``stats``; ``signing``.
    """

    def __init__(self, source_system: int, source_component: int, signing: Optional[Signing] = None,
                 *, stats: Optional[LinkStats] = None, clock: Callable[[], float] = time.monotonic,
                 tlog: Optional[TlogWriter] = None, output: Optional[Callable[[bytes], None]] = None,
                 datagrams: bool = False):
        if not 0 <= source_system <= 255 or not 0 <= source_component <= 255:
            raise ValueError("source_system and source_component must be in 0..255")
        self.clock = clock
        self.datagrams = datagrams
        self.stats = stats if stats is not None else LinkStats(clock=clock)
        self.tlog = tlog
        self.output = output
        self.pending = bytearray()
        self.mav = mavlink2.MAVLink(_Sink(self), srcSystem=source_system, srcComponent=source_component)
        # The parser never gets the key: signatures are checked here (see mavhil.link.signing).
        self._parser = mavlink2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._parser.robust_parsing = True
        self.signing = signing
        self.stream_timestamps: dict[tuple[int, int, int], int] = {}
        if signing is not None:
            s = self.mav.signing
            s.secret_key = signing.key
            s.link_id = signing.link_id
            s.sign_outgoing = signing.sign_outgoing
            s.timestamp = signing_timestamp_now(signing.wall_clock)
        self._names = {mid: cls.msgname for mid, cls in mavlink2.mavlink_map.items()}
        self._peek_parser = None
        self._peeked: dict[bytes, list] = {}  # datagram -> its CRC-valid messages (peek)

    # -- encoding ---------------------------------------------------------------------------
    def encode(self, msg) -> bytes:
        """Pack `msg` (a pymavlink message object) with our ids and next sequence number, signed
        if configured; count and record it; return the packet bytes (first byte 0xFD)."""
        mav = self.mav
        try:
            buf = msg.pack(mav)
        except (struct.error, TypeError, ValueError, OverflowError) as exc:
            # a value its field cannot hold (a bug upstream: values are clamped, wrapped or
            # refused before packing): dropped and counted, never raised into a flight loop
            self.stats.encode_errors += 1
            self.stats.last_encode_error = f"{msg.get_type()}: {exc}"
            return b""
        mav.seq = (mav.seq + 1) & 0xFF
        self._after_pack(buf)
        return buf

    def _after_pack(self, buf) -> None:
        self.stats.on_tx(self._names.get(buf[7] | (buf[8] << 8) | (buf[9] << 16), "UNKNOWN"),
                         len(buf), self.clock())
        if self.tlog is not None:
            self.tlog.write(buf)
        signing = self.signing
        if signing is not None:
            # Keep our timestamp at least the wall clock, so a restarted receiver (whose own
            # timestamp is the wall clock) still accepts our stream as new (spec: "at most one
            # minute behind"); pymavlink alone only increments it per packet.
            now = signing_timestamp_now(signing.wall_clock)
            if self.mav.signing.timestamp < now:
                self.mav.signing.timestamp = now

    def take_pending(self) -> bytes:
        """Bytes produced by ``mav.<name>_send`` since the last call (when no `output` is set)."""
        out = bytes(self.pending)
        self.pending.clear()
        return out

    # -- decoding ---------------------------------------------------------------------------
    def decode(self, data) -> list:
        """Feed received bytes (a datagram, or any part of a byte stream); return the accepted
        messages in order. Never raises on bad data; counts it in ``stats``. On a stream a
        partial packet waits in the parser for the next call; a datagram's is dropped."""
        stats = self.stats
        stats.bytes_in += len(data)
        p = self._parser
        out = []
        now = None
        if self._peeked and p.buf_index >= len(p.buf):
            parsed = self._peeked.pop(data if isinstance(data, bytes) else bytes(data), None)
            if parsed is not None:  # parsed by peek(): the same messages, accounted here
                for m in parsed:
                    now = self._admit(m, out, now)
                return out
        if self.datagrams and p.buf_index >= len(p.buf):
            data, now = self._decode_packets(data, out, now)
            if not data:
                return out
        m = p.parse_char(data)
        for _ in range(_MAX_PASSES):
            if m is None:
                break
            mtype = m._type
            if mtype == "BAD_DATA":
                reason = m.reason
                if reason == "Bad prefix":
                    stats.junk_bytes += len(m.data)
                else:
                    if reason.startswith("invalid MAVLink CRC"):
                        stats.crc_errors += 1
                    else:
                        stats.parse_errors += 1
                    self._resync(bytes(m.data))
            elif mtype.startswith("UNKNOWN_"):
                stats.unknown_messages += 1
            else:
                now = self._admit(m, out, now)
            m = p.parse_char(b"")
        if self.datagrams and _drop_partial(p):
            stats.parse_errors += 1
        return out

    def _decode_packets(self, data, out: list, now):
        """Decode the whole MAVLink 2 packets ``data`` starts with (``_packets``) into ``out``
        as the parser would; returns the bytes from the first it did not (or that pymavlink
        refused: the parser reads those, counting why) and the receive time."""
        decode = self._parser.decode
        packets, end = _packets(data)
        for start, packet in packets:
            try:
                m = decode(packet)
            except mavlink2.MAVError:
                return data[start:], now
            if m._type.startswith("UNKNOWN_"):
                self.stats.unknown_messages += 1
            else:
                now = self._admit(m, out, now)
        return data[end:], now

    def peek(self, data) -> list:
        """The messages that ``decode(data)`` would accept, without decoding: no statistics,
        no tlog, no signing state changes (signatures are checked, and replays refused
        against the stream timestamps as they are, without advancing them). For a whole
        datagram (every packet complete, no stray bytes) the parse is kept, and the next
        ``decode`` of exactly these bytes reuses it, so a datagram looked at on arrival and
        decoded on delivery is parsed once. A datagram with bad or partial data is not kept
        (``decode`` parses it, counting what is wrong); neither is a stream's chunk: use
        peek on datagrams only. A datagram already looked at is not parsed again."""
        key = data if isinstance(data, bytes) else bytes(data)
        raw = self._peeked.get(key)
        if raw is None:
            raw = self._parse_datagram(key)
        if self.signing is None:
            return [m for m in raw if m._msgbuf[0] != _STX1]
        return [m for m in raw if self._check(m)[0] == "ok"]

    def accepts(self, data) -> bool:
        """Would ``decode(data)`` accept a message of this datagram (a CRC-valid MAVLink 2
        packet of a known message; its signature checked when signing)? Changes nothing; the
        parse is kept for the decode (`peek`). What makes a sender a peer of a udpin link
        (`mavhil.link.peers`)."""
        return bool(self.peek(data))

    def _parse_datagram(self, data: bytes) -> list:
        """Every CRC-valid packet of a known message in ``data``, kept for ``decode`` when the
        datagram is clean (`peek`)."""
        p = self._peek_parser
        if p is None:
            p = self._peek_parser = mavlink2.MAVLink(None, srcSystem=0, srcComponent=0)
            p.robust_parsing = True
        raw = []
        clean = True
        packets, end = _packets(data)
        rest = data[end:]
        for start, packet in packets:
            try:
                m = p.decode(packet)
            except mavlink2.MAVError:
                rest = data[start:]
                break
            if m._type.startswith("UNKNOWN_"):
                clean = False
            else:
                raw.append(m)
        m = p.parse_char(rest) if rest else None
        for _ in range(_MAX_PASSES):
            if m is None:
                break
            if m._type == "BAD_DATA" or m._type.startswith("UNKNOWN_"):
                clean = False
            else:
                raw.append(m)
            m = p.parse_char(b"")
        if _drop_partial(p):  # datagrams only
            clean = False
        if clean and raw:
            peeked = self._peeked
            if len(peeked) >= _MAX_PEEKED:  # never decoded (lost by the radio): the oldest
                del peeked[next(iter(peeked))]
            peeked[data] = raw
        return raw

    def _admit(self, m, out: list, now):
        """Accept a parsed message (MAVLink 2 only; signature checked when signing): count it,
        record it, keep it; returns the receive time, read from the clock once per decode."""
        if m._msgbuf[0] == _STX1:
            self.stats.mavlink1 += 1
            self.stats.refuse("MAVLink 1")
            return now
        if self.signing is None or self._accept(m):
            if now is None:
                now = self.clock()
            self.stats.on_rx(m, now)
            if self.tlog is not None:
                self.tlog.write(m._msgbuf)
            out.append(m)
        return now

    def _resync(self, bad: bytes) -> None:
        """Put back a rejected packet minus its first byte, so parsing restarts right after the
        start marker that turned out false (the C library's behaviour)."""
        p = self._parser
        rest = bytes(p.buf[p.buf_index:])
        p.buf = bytearray(bad[1:]) + rest
        p.buf_index = 0
        p.expected_length = mavlink2.HEADER_LEN_V1 + 2

    def _check(self, m) -> tuple[str, tuple | None, int]:
        """Signing verdict for a CRC-valid message `m`, changing nothing: ("ok" | "mavlink1" |
        "unsigned" | "unsigned_allowed" | "bad_signature" | "replayed" | "stale_stream" |
        "future", stream key, signature timestamp). Timestamps are judged against our wall
        clock, never against one a packet brought (`mavhil.link.signing`)."""
        hdr = m._header
        buf = m._msgbuf
        if buf[0] == _STX1:
            return "mavlink1", None, 0
        if not (hdr.incompat_flags & _IFLAG_SIGNED):
            if hdr.msgId in self.signing.allow_unsigned:
                return "unsigned_allowed", None, 0
            return "unsigned", None, 0
        if not verify_signature(self.signing.key, buf):
            return "bad_signature", None, 0
        ts = signature_timestamp(buf)
        signing = self.signing
        now = signing_timestamp_now(signing.wall_clock)
        if ts > now + int(signing.future_slack_s * 100_000):
            return "future", None, ts
        key = (buf[-13], hdr.srcSystem, hdr.srcComponent)
        last = self.stream_timestamps.get(key)
        if last is not None:
            if ts <= last:
                return "replayed", key, ts
        elif ts + _NEW_STREAM_SLACK < max(now, self.mav.signing.timestamp):
            return "stale_stream", key, ts
        return "ok", key, ts

    def _accept(self, m) -> bool:
        """Signing checks for a CRC-valid MAVLink 2 message `m` (module `mavhil.link.signing`):
        a refusal is counted by its cause and reason."""
        stats = self.stats
        verdict, key, ts = self._check(m)
        if verdict == "ok":
            # Only now, with the signature verified, does the timestamp count; our own
            # timestamp stays our clock's (never dragged ahead by a peer's).
            self.stream_timestamps[key] = ts
            m._signed = True
            m._link_id = key[0]
            return True
        if verdict == "unsigned_allowed":
            stats.unsigned_allowed += 1
            return True
        counter = _COUNTERS[verdict]
        setattr(stats, counter, getattr(stats, counter) + 1)
        stats.refuse(_REASONS.get(verdict) or f"unsigned {m._type}")
        return False


def _packets(data) -> tuple[list, int]:
    """``([(offset, packet), …], end)``: the whole MAVLink 2 packets at the start of datagram
    ``data``, each cut at its length byte as pymavlink's parser cuts it (a bytearray: its
    ``_msgbuf``), and the offset of the first byte that does not start one (what is left to
    the parser: a MAVLink 1 frame, stray bytes, a truncated packet, incompat flags other than
    signed; ``len(data)`` when none is)."""
    out = []
    i, n = 0, len(data)
    while i + 3 <= n and data[i] == _STX2 and not data[i + 2] & ~_IFLAG_SIGNED:
        end = i + data[i + 1] + (_FRAMING_SIGNED if data[i + 2] & _IFLAG_SIGNED else _FRAMING)
        if end > n:
            break
        out.append((i, bytearray(data[i:end])))
        i = end
    return out, i


def _drop_partial(parser) -> bool:
    """Forget a partial packet left in ``parser`` (the end of a datagram); True if there was
    one."""
    if parser.buf_index >= len(parser.buf):
        return False
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink2.HEADER_LEN_V1 + 2
    return True
