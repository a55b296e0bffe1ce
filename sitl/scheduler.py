"""The plant's per-frame sender: which telemetry streams go out in this radio frame.

At 57600 baud one 50 Hz frame carries ``57600 / 10 / 50 = 115.2`` bytes, and HIGHRES_IMU (74 B
in MAVLink 2) plus ATTITUDE_QUATERNION (44 B) already need 118: the radio that set the off-board
testbed's 50 Hz sample rate (the off-board testbed, section II) cannot carry every stream at its
nominal rate, so the plant schedules by priority.

Model, per call of :meth:`FrameScheduler.plan` at time ``t`` (one call per radio frame):

- **Budget**: a token bucket in the plant's time, ``c ← min(C, c + r (t - t_prev))``, with
  ``r = baud/10`` bytes per second and capacity ``C = max(burst_frames · r T, r T + s_max)``
  (``T`` the frame period, ``s_max`` the largest message seen), so the long-run rate never
  exceeds the radio's and every message eventually fits. Sending ``s`` bytes costs ``s``.
- **Due**: a stream with nominal rate ``f`` is due at ``t0 + k/f`` (``rate_hz=None``: every
  frame). A due stream becomes *pending*. A stream already pending when it falls due again is
  not queued twice: the newer instance replaces it (counted as ``skipped``) — the scheduler
  keeps the pending stream, not a backlog, and the caller's encoder always encodes the newest
  value at the moment the message is sent.
- **Order**: essential streams first (HIGHRES_IMU), by priority; then the others by
  ``priority − aging · w`` (``w`` = frames the stream has been pending), so a deferred stream
  rises and none starves. Ties go to the lower priority number, then to declaration order.
- **Fit**: candidates go out in that order while their size (the last encoded size, or an
  encode when unknown) fits the credit. The first that does not fit stops the frame (the credit
  carries over to it); every pending stream left counts one ``deferred``.

With these rules HIGHRES_IMU goes out every frame whenever it fits one frame's budget
(``s_imu ≤ r T``): the credit is ≥ 0 after each frame, up to the few bytes by which a message
outgrows its previous size, and grows by ``r T`` before the next.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable

from mavhil.errors import ConfigError

__all__ = ["StreamSpec", "StreamStats", "FrameScheduler", "DEFAULT_STREAMS", "ONESHOT"]

_EPS = 1e-6  # [s] tolerance on due times (frame times are sums of floats)

#: Name under which one-shot packets (:meth:`FrameScheduler.push`) are counted.
ONESHOT = "ONESHOT"


@dataclass(frozen=True)
class StreamSpec:
    """One periodic stream. ``priority`` 0 is the most important; ``rate_hz`` None = every
    frame; ``essential`` streams are served before all others, not overtaken by aged ones.
    An ``on_demand`` stream follows its source instead of a clock (a sensor with its own rate,
    whose samples must neither be dropped by a phase mismatch nor sent twice): it falls due
    each frame a new value was offered, and ``rate_hz`` only documents the nominal rate."""

    name: str
    priority: int
    rate_hz: float | None = None
    essential: bool = False
    on_demand: bool = False  # due only when :meth:`FrameScheduler.offer` says a new value exists

    def __post_init__(self) -> None:
        if self.rate_hz is not None and not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ConfigError("StreamSpec", f"{self.name}.rate_hz",
                              f"must be > 0 or None (every frame), got {self.rate_hz!r}")


#: The plant's telemetry (issue 3): IMU every frame first, then the rest at their own rates.
DEFAULT_STREAMS: tuple[StreamSpec, ...] = (
    StreamSpec("HIGHRES_IMU", 0, None, essential=True),
    StreamSpec("ATTITUDE_QUATERNION", 1, None),
    StreamSpec("DISTANCE_SENSOR", 2, 10.0),
    StreamSpec("GPS_RAW_INT", 3, 5.0),
    StreamSpec("BATTERY_STATUS", 4, 2.0),
    StreamSpec("RAW_RPM", 5, 10.0),  # motor speeds; ESC_STATUS is not in pymavlink common
    StreamSpec("RADIO_STATUS", 6, 1.0),
    StreamSpec("HEARTBEAT", 7, 1.0),
)


@dataclass(slots=True)
class StreamStats:
    """Counters of one stream since the scheduler was built.

    due: instances that fell due. sent: messages sent (``bytes`` their size).
    deferred: frame-ends at which the stream was still pending (held back for lack of room).
    skipped: instances replaced by a newer one before they were sent (the decimation).
    wait_frames / max_wait_frames: frames from first pending to sent, summed / largest.
    """

    due: int = 0
    sent: int = 0
    deferred: int = 0
    skipped: int = 0
    bytes: int = 0
    wait_frames: int = 0
    max_wait_frames: int = 0


class _Stream:
    __slots__ = ("spec", "index", "period", "k", "t0", "pending_since", "size", "stats",
                 "offered")

    def __init__(self, spec: StreamSpec, index: int):
        self.spec = spec
        self.index = index
        self.period = None if spec.rate_hz is None else 1.0 / spec.rate_hz
        self.k = 0                    # index of the next due instant t0 + k·period
        self.t0: float | None = None
        self.pending_since: int | None = None
        self.size: int | None = None  # last encoded size [bytes]
        self.stats = StreamStats()
        self.offered = False  # on-demand streams: a new value since the last plan


class FrameScheduler:
    """Chooses, each frame, which streams the plant sends within the radio's byte budget.

    ``bytes_per_s`` is the radio's throughput (``baud / 10``; None = unlimited: every due stream
    goes out each frame). ``frame_rate`` [Hz] sets one frame's budget ``bytes_per_s /
    frame_rate``. See the module docstring for the rules.

    Use::

        sched = FrameScheduler(DEFAULT_STREAMS, frame_rate=50.0, bytes_per_s=5760.0)
        for name, packet in sched.plan(t, encode):   # encode(name) -> bytes, newest value
            radio.up.send(packet, t)
    """

    def __init__(self, streams: Iterable[StreamSpec], frame_rate: float = 50.0,
                 bytes_per_s: float | None = None, *, burst_frames: float = 2.0,
                 aging: float = 1.0, oneshot_max: int = 16):
        specs = tuple(streams)
        names = [s.name for s in specs]
        if len(set(names)) != len(names) or ONESHOT in names:
            raise ConfigError("FrameScheduler", "streams",
                              f"stream names must be unique and not {ONESHOT!r}: {names}")
        if not (math.isfinite(frame_rate) and frame_rate > 0):
            raise ConfigError("FrameScheduler", "frame_rate", f"must be > 0, got {frame_rate!r}")
        if bytes_per_s is not None and not (math.isfinite(bytes_per_s) and bytes_per_s > 0):
            raise ConfigError("FrameScheduler", "bytes_per_s",
                              f"must be > 0 or None, got {bytes_per_s!r}")
        if not burst_frames >= 1.0:
            raise ConfigError("FrameScheduler", "burst_frames", f"must be ≥ 1, got {burst_frames!r}")
        if not aging >= 0.0:
            raise ConfigError("FrameScheduler", "aging", f"must be ≥ 0, got {aging!r}")
        self._streams = [_Stream(s, i) for i, s in enumerate(specs)]
        self._by_name = {s.spec.name: s for s in self._streams}
        self.frame_rate = float(frame_rate)
        self.bytes_per_s = bytes_per_s
        self.frame_budget = None if bytes_per_s is None else bytes_per_s / frame_rate
        self.burst_frames = float(burst_frames)
        self.aging = float(aging)
        self.oneshot_max = int(oneshot_max)
        self.credit = 0.0 if bytes_per_s is None else self.frame_budget
        self.frame = 0
        self.bytes_sent = 0
        self.oneshot_dropped = 0
        self._max_size = 0
        self._t_prev: float | None = None
        # (priority, frame pushed, packet or its size, its encoder or None)
        self._oneshots: list[tuple[int, int, bytes | int, Callable[[], bytes] | None]] = []
        self.stats: dict[str, StreamStats] = {s.spec.name: s.stats for s in self._streams}
        self.stats[ONESHOT] = StreamStats()

    @property
    def capacity(self) -> float | None:
        """Token-bucket capacity ``C`` [bytes] (None when unlimited)."""
        if self.frame_budget is None:
            return None
        return max(self.burst_frames * self.frame_budget, self.frame_budget + self._max_size)

    def push(self, packet: bytes | int, priority: int = 0,
             encode: Callable[[], bytes] | None = None) -> None:
        """Queue a one-shot packet (TIMESYNC answer, STATUSTEXT, COMMAND_ACK) for the next frames.

        One-shots compete with the non-essential streams by the same aged priority; at most
        ``oneshot_max`` wait, the oldest is dropped beyond that (``oneshot_dropped``). With
        ``encode``, the packet is made when it goes out (``packet`` is then its size in bytes,
        for the budget): a signed packet made when pushed would carry an older signing
        timestamp than the frame's packets sent before it, and the receiver refuse it as a
        replay (mavhil/link/signing.py).
        """
        if len(self._oneshots) >= self.oneshot_max:
            self._oneshots.pop(0)
            self.oneshot_dropped += 1
        self._oneshots.append((priority, self.frame, packet, encode))
        self.stats[ONESHOT].due += 1

    def offer(self, name: str) -> None:
        """An on-demand stream has a new value: it falls due in the next plan."""
        self._by_name[name].offered = True

    def pending(self) -> list[str]:
        """Names of the streams waiting to be sent (in declaration order)."""
        return [s.spec.name for s in self._streams if s.pending_since is not None]

    def plan(self, now: float, encode: Callable[[str], bytes]) -> list[tuple[str, bytes]]:
        """The messages to send in the frame at ``now`` [s], in send order, as (name, packet).

        ``encode(name)`` is called only for streams that will (most likely) be sent, so it
        encodes the newest value; a size is learned from each encode.
        """
        frame = self.frame
        self.frame = frame + 1
        budget = self.frame_budget
        if budget is not None and self._t_prev is not None:
            dt = now - self._t_prev
            if dt > 0.0:
                self.credit = min(self.capacity, self.credit + self.bytes_per_s * dt)
        self._t_prev = now

        # which streams fall due now
        for s in self._streams:
            if s.spec.on_demand:
                due, s.offered = s.offered, False
            elif s.period is None:
                due = True
            else:
                if s.t0 is None:
                    s.t0 = now
                due = False
                while s.t0 + s.k * s.period <= now + _EPS:
                    s.k += 1
                    due = True
            if due:
                s.stats.due += 1
                if s.pending_since is None:
                    s.pending_since = frame
                else:
                    s.stats.skipped += 1

        # order: essentials by priority, then the others (and one-shots) by aged priority;
        # each candidate is (stream, -1) or (None, index into the one-shot list)
        aging = self.aging
        essential: list[tuple[int, int, _Stream]] = []
        others: list[tuple[float, int, int, _Stream | None, int]] = []
        for s in self._streams:
            if s.pending_since is None:
                continue
            p = s.spec.priority
            if s.spec.essential:
                essential.append((p, s.index, s))
            else:
                others.append((p - aging * (frame - s.pending_since), p, s.index, s, -1))
        n_streams = len(self._streams)
        for j, (p, f0, _, _) in enumerate(self._oneshots):
            others.append((p - aging * (frame - f0), p, n_streams + j, None, j))
        essential.sort(key=lambda e: e[:2])
        others.sort(key=lambda e: e[:3])
        order = [(e[2], -1) for e in essential] + [(e[3], e[4]) for e in others]

        out: list[tuple[str, bytes]] = []
        sent_oneshots: list[int] = []
        for s, j in order:
            if s is None:  # a one-shot: its size is known
                _, f0, packet, make = self._oneshots[j]
                size = packet if make is not None else len(packet)
                if budget is not None and size > self.credit:
                    break
                if make is not None:
                    packet = make()
                self._account(len(packet))
                self._count(self.stats[ONESHOT], len(packet), frame - f0)
                sent_oneshots.append(j)
                out.append((ONESHOT, packet))
                continue
            name = s.spec.name
            if budget is not None and s.size is not None and s.size > self.credit:
                break
            packet = encode(name)
            n = len(packet)
            s.size = n
            if n > self._max_size:
                self._max_size = n
            if budget is not None and n > self.credit and n - self.credit > 0.1 * n:
                break  # much larger than its last size: wait for credit (encode wasted)
            self._account(n)
            self._count(s.stats, n, frame - s.pending_since)
            s.pending_since = None
            out.append((name, packet))

        if sent_oneshots:
            for j in sorted(sent_oneshots, reverse=True):
                del self._oneshots[j]
        for s in self._streams:
            if s.pending_since is not None:
                s.stats.deferred += 1
        if self._oneshots:
            self.stats[ONESHOT].deferred += len(self._oneshots)
        return out

    @staticmethod
    def _count(st: StreamStats, n: int, wait: int) -> None:
        st.sent += 1
        st.bytes += n
        st.wait_frames += wait
        if wait > st.max_wait_frames:
            st.max_wait_frames = wait

    def _account(self, n: int) -> None:
        self.bytes_sent += n
        if self.frame_budget is not None:
            self.credit -= n
