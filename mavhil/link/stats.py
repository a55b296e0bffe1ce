"""Per-link statistics: what MAVProxy's ``link`` command shows, and more.

`LinkStats` is a plain object the console and tests read. It is fed by a `Codec` (every packet
encoded or decoded) and by a `Link` (transport events). Time comes from a clock the owner passes
in (seconds, any epoch; monotonic), so rates are deterministic in tests and in plant time.

Message rate over a sliding window of ``window_s`` seconds, for the n arrivals t_1 < … < t_n that
fall inside ``[now - window_s, now]``::

    rate = (n - 1) / (now - t_1)      (n >= 2; else 0)

exact for a regular stream read at an arrival, slightly low in between (by less than one
interval in the window), and decaying to zero when the stream stops.

Loss from sequence numbers, per sender (sysid, compid): with e = (last_seq + 1) mod 256 the
expected number, d = (seq - e) mod 256. d = 0: in order. 0 < d < 256 - REORDER_WINDOW: d packets
lost. Otherwise (seq at most REORDER_WINDOW behind): a duplicate or a late packet, counted as
``reordered`` and not as loss (last_seq is not moved back).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Callable

__all__ = ["LinkStats", "SenderStats", "RateMeter", "REORDER_WINDOW", "MAX_REFUSED_REASONS"]

REORDER_WINDOW = 16
#: distinct reasons kept in ``LinkStats.refused``; the unsigned ones beyond go under one
MAX_REFUSED_REASONS = 32
MAX_SENDERS = 64  # (sysid, compid) pairs whose sequence numbers are followed


class RateMeter:
    """Arrival times of one message type within a sliding window (seconds)."""

    __slots__ = ("window_s", "times", "count")

    def __init__(self, window_s: float):
        self.window_s = window_s
        self.times: deque[float] = deque()
        self.count = 0

    def add(self, now: float, n: int = 1) -> None:
        times = self.times
        for _ in range(n):
            times.append(now)
        self.count += n
        cutoff = now - self.window_s
        while times[0] < cutoff:
            times.popleft()

    def rate(self, now: float) -> float:
        """Messages per second over the window ending at `now` (module docstring)."""
        times = self.times
        cutoff = now - self.window_s
        while times and times[0] < cutoff:
            times.popleft()
        n = len(times)
        if n < 2:
            return 0.0
        span = now - times[0]
        return (n - 1) / span if span > 0.0 else 0.0


@dataclass(slots=True)
class SenderStats:
    """Sequence accounting for one sender (sysid, compid) on one link."""

    received: int = 0
    lost: int = 0
    reordered: int = 0
    last_seq: int = -1

    def on_seq(self, seq: int) -> None:
        self.received += 1
        if self.last_seq < 0:
            self.last_seq = seq
            return
        d = (seq - self.last_seq - 1) & 0xFF
        if d == 0:
            self.last_seq = seq
        elif d < 256 - REORDER_WINDOW:
            self.lost += d
            self.last_seq = seq
        else:
            self.reordered += 1

    @property
    def loss_fraction(self) -> float:
        """lost / (lost + received); 0 before any packet."""
        total = self.lost + self.received
        return self.lost / total if total else 0.0


@dataclass(slots=True)
class LinkStats:
    """Counters of one link. Read freely; only the codec and the link write.

    Totals: ``packets_in`` (accepted messages), ``bytes_in`` (every byte read, junk included),
    ``packets_out``/``bytes_out`` (every packet encoded). Errors: ``crc_errors`` (packets whose
    CRC failed), ``junk_bytes`` (bytes outside any packet), ``parse_errors`` (other malformed
    packets), ``unknown_messages`` (ids the dialect lacks; dropped). Signing: ``bad_signatures``
    (signed with a wrong key, or forged), ``replayed`` (signature good but timestamp not newer than
    the stream's), ``stale_streams`` (a new stream more than a minute behind our timestamp),
    ``future`` (signed, but stamped further ahead of our clock than ``Signing.future_slack_s``),
    ``unsigned_rejected``, ``unsigned_allowed`` (allow-listed ids admitted unsigned). Protocol:
    ``mavlink1`` (MAVLink 1 frames, refused on every link). Every refused packet is also counted
    by reason in ``refused`` ("unsigned COMMAND_LONG" — by message type —, "bad signature",
    "replay", "stale stream", "future timestamp", "MAVLink 1"; at most
    ``MAX_REFUSED_REASONS`` message types), ``refusals`` their total
    (`mavhil.link.rejections` reports them).
    Encoding: ``encode_errors`` (a message with a value its field cannot hold, dropped instead of
    raised; ``last_encode_error`` says which). Transport:
    ``tx_dropped`` (a packet we could not hand to the transport: no peer yet, disconnected,
    would block, network error). Peers (a udpin link, `mavhil.link.peers`): ``rx_ignored``
    (datagrams not read: from a sender other than a one-peer link's peer, while that peer is
    alive or when they hold nothing valid; from a new sender past a many-peer link's
    ``max_peers``), ``ignored_senders`` (their count by sender address, for the first
    ``MAX_IGNORED_SENDERS`` senders), ``peer_takeovers`` (a one-peer link's silent peer replaced
    by a new one). TIMESYNC: ``rtt_s``, ``rtt_min_s``, ``clock_offset_s`` (peer clock
    minus ours, seconds) and ``timesync_samples``, copied from the estimator after each sample.
    """

    clock: Callable[[], float]
    window_s: float = 2.0
    detailed: bool = True
    packets_in: int = 0
    bytes_in: int = 0
    packets_out: int = 0
    bytes_out: int = 0
    crc_errors: int = 0
    junk_bytes: int = 0
    parse_errors: int = 0
    unknown_messages: int = 0
    bad_signatures: int = 0
    replayed: int = 0
    stale_streams: int = 0
    future: int = 0
    unsigned_rejected: int = 0
    unsigned_allowed: int = 0
    mavlink1: int = 0
    refusals: int = 0
    tx_dropped: int = 0
    encode_errors: int = 0
    last_encode_error: str = ""
    rx_ignored: int = 0
    peer_takeovers: int = 0
    rtt_s: float = float("nan")
    rtt_min_s: float = float("nan")
    clock_offset_s: float = float("nan")
    timesync_samples: int = 0
    senders: dict[tuple[int, int], SenderStats] = field(default_factory=dict)
    ignored_senders: dict[tuple[str, int], int] = field(default_factory=dict)
    refused: dict[str, int] = field(default_factory=dict)
    rx_types: dict[str, RateMeter] = field(default_factory=dict)
    tx_types: dict[str, RateMeter] = field(default_factory=dict)

    # -- written by the codec -------------------------------------------------------------
    def on_rx(self, msg, now: float) -> None:
        """Count one accepted message `msg` (a pymavlink message) received at `now`."""
        self.packets_in += 1
        if not self.detailed:
            return
        hdr = msg._header
        key = (hdr.srcSystem, hdr.srcComponent)
        s = self.senders.get(key)
        if s is None:
            if len(self.senders) >= MAX_SENDERS:  # a flood of forged ids: not tracked
                return
            s = self.senders[key] = SenderStats()
        s.on_seq(hdr.seq)
        name = msg._type
        m = self.rx_types.get(name)
        if m is None:
            m = self.rx_types[name] = RateMeter(self.window_s)
        m.add(now)

    def refuse(self, reason: str) -> None:
        """Count one refused packet under `reason` (``refused``, ``refusals``)."""
        self.refusals += 1
        refused = self.refused
        if reason not in refused and len(refused) >= MAX_REFUSED_REASONS \
                and reason.startswith("unsigned "):  # by type: the only open-ended reasons
            reason = "unsigned (other types)"
        refused[reason] = refused.get(reason, 0) + 1

    def on_tx(self, name: str, nbytes: int, now: float) -> None:
        """Count one packet of type `name` (nbytes on the wire) sent at `now`."""
        self.packets_out += 1
        self.bytes_out += nbytes
        if not self.detailed:
            return
        m = self.tx_types.get(name)
        if m is None:
            m = self.tx_types[name] = RateMeter(self.window_s)
        m.add(now)

    # -- read by the console and tests -------------------------------------------------------
    @property
    def signature_errors(self) -> int:
        """All packets refused by signing: bad signature, replay, stale stream, a timestamp
        from the future, unsigned."""
        return (self.bad_signatures + self.replayed + self.stale_streams + self.future
                + self.unsigned_rejected)

    @property
    def lost(self) -> int:
        """Packets lost from sequence gaps, summed over senders."""
        return sum(s.lost for s in self.senders.values())

    @property
    def loss_fraction(self) -> float:
        """Lost / (lost + received), over all senders."""
        lost = self.lost
        rx = sum(s.received for s in self.senders.values())
        return lost / (lost + rx) if lost + rx else 0.0

    def rx_rate(self, msg_type: str) -> float:
        """Received rate of `msg_type` (e.g. "HIGHRES_IMU") in Hz over the window."""
        m = self.rx_types.get(msg_type)
        return m.rate(self.clock()) if m is not None else 0.0

    def tx_rate(self, msg_type: str) -> float:
        """Sent rate of `msg_type` in Hz over the window."""
        m = self.tx_types.get(msg_type)
        return m.rate(self.clock()) if m is not None else 0.0

    def rx_rates(self) -> dict[str, float]:
        now = self.clock()
        return {k: m.rate(now) for k, m in sorted(self.rx_types.items())}

    def tx_rates(self) -> dict[str, float]:
        now = self.clock()
        return {k: m.rate(now) for k, m in sorted(self.tx_types.items())}

    def summary(self) -> str:
        """A few lines in the spirit of MAVProxy's ``link`` output."""
        lines = [
            f"in {self.packets_in} pkts {self.bytes_in} B, out {self.packets_out} pkts "
            f"{self.bytes_out} B, lost {self.lost} ({100.0 * self.loss_fraction:.1f}%), "
            f"crc {self.crc_errors}, sig {self.signature_errors}, tx dropped {self.tx_dropped}",
        ]
        if self.encode_errors:
            lines.append(f"not encoded {self.encode_errors} (last: {self.last_encode_error})")
        if self.refused:
            lines.append("refused " + ", ".join(f"{why} {n}" for why, n in self.refused.items()))
        if self.rx_ignored:
            who = ", ".join(f"{h}:{p} ({n})" for (h, p), n in self.ignored_senders.items())
            lines.append(f"ignored {self.rx_ignored} datagrams from senders not our peer: {who}")
        if self.timesync_samples:
            lines.append(f"rtt {1e3 * self.rtt_s:.1f} ms (min {1e3 * self.rtt_min_s:.1f} ms), "
                         f"offset {1e3 * self.clock_offset_s:+.1f} ms")
        for (sysid, compid), s in sorted(self.senders.items()):
            lines.append(f"  from {sysid}/{compid}: rx {s.received} lost {s.lost} "
                         f"reordered {s.reordered}")
        for name, hz in self.rx_rates().items():
            lines.append(f"  rx {name} {hz:.1f} Hz")
        return "\n".join(lines)
