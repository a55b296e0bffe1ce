"""TIMESYNC (MAVLink message 111): answering requests and estimating round trip and clock offset.

Protocol (MAVLink common.xml, TIMESYNC): a request carries ``tc1 = 0`` and ``ts1`` = the
requester's time in ns; the responder answers with ``tc1`` = its own time in ns and ``ts1``
echoed. The requester, receiving the answer at its time ``t3``, gets one sample::

    rtt    = t3 - ts1                         (ns, requester clock only: exact whatever the peer's clock)
    offset = tc1 - (ts1 + t3) / 2             (ns, peer clock minus ours, exact if the path is symmetric)

One sample's offset is off by half the path asymmetry, up to rtt/2 — tens of ms over a radio
with 20-200 ms round trips and queueing jitter. But each sample also *bounds* the offset
without any symmetry assumption: the peer stamped tc1 at some instant t* of ours with
ts1 <= t* <= t3, so::

    tc1 - t3  <=  offset  <=  tc1 - ts1

The estimator intersects these intervals over a window of recent samples (default 32):
``lo = max(tc1 - t3)`` comes from the sample with the least downlink delay, ``hi = min(tc1 - ts1)``
from the one with the least uplink delay, and the offset is their midpoint, with the half width
as a guaranteed bound (``offset_bound_s``). This is the min-delay idea of NTP's clock filter
applied to each direction separately, so one-sided queueing (a congested uplink) does not bias
it. If the intervals stop overlapping (clock drift over the window, or the peer's clock jumped)
the oldest samples are dropped until they overlap again. The fixed part of an asymmetric path
is unobservable by any two-way method. The reported round trip is an exponential average (the
typical value, what a pilot feels), with the window minimum beside it. No sample is thrown
away for being slow, only for being impossible (negative, or over ``max_rtt_s``, default 10 s).
"""

from __future__ import annotations

from collections import OrderedDict, deque
from typing import Optional

from mavhil.dialect import mavlink2

__all__ = ["TimesyncEstimator", "Timesync"]


class TimesyncEstimator:
    """Round trip and clock offset from TIMESYNC samples (module docstring for the equations).

    window: samples kept for the min-rtt offset; alpha: weight of a new sample in the rtt average;
    max_rtt_s: samples with a longer round trip (or a negative one) are rejected and counted.
    """

    def __init__(self, window: int = 32, alpha: float = 0.2, max_rtt_s: float = 10.0):
        if window < 1:
            raise ValueError("window must be >= 1")
        if not 0.0 < alpha <= 1.0:
            raise ValueError("alpha must be in (0, 1]")
        self.window = window
        self.alpha = alpha
        self.max_rtt_ns = int(max_rtt_s * 1e9)
        self._samples: deque[tuple[int, int, int]] = deque(maxlen=window)   # (rtt, lo, hi) ns
        self._rtt_avg_ns = float("nan")
        self._rtt_min_ns: int | None = None
        self._lo = self._hi = 0
        self.samples = 0
        self.rejected = 0
        self.resets = 0
        self.last_rtt_ns = 0

    def update(self, tc1_ns: int, ts1_ns: int, now_ns: int) -> bool:
        """Add one sample: ``tc1_ns`` peer time at the reply, ``ts1_ns`` our time at the request,
        ``now_ns`` our time at receipt. Returns False (and counts it) if the sample is impossible."""
        rtt = now_ns - ts1_ns
        if rtt < 0 or rtt > self.max_rtt_ns:
            self.rejected += 1
            return False
        samples = self._samples
        samples.append((rtt, tc1_ns - now_ns, tc1_ns - ts1_ns))
        while True:
            lo = max(s[1] for s in samples)
            hi = min(s[2] for s in samples)
            if lo <= hi:
                break
            samples.popleft()       # never empties: the newest sample alone has lo <= hi
            self.resets += 1
        self._lo, self._hi = lo, hi
        self._rtt_min_ns = min(s[0] for s in samples)
        if self.samples == 0:
            self._rtt_avg_ns = float(rtt)
        else:
            self._rtt_avg_ns += self.alpha * (rtt - self._rtt_avg_ns)
        self.samples += 1
        self.last_rtt_ns = rtt
        return True

    @property
    def rtt_s(self) -> float:
        """Filtered round-trip time (exponential average), s; NaN before the first sample."""
        return self._rtt_avg_ns * 1e-9

    @property
    def rtt_min_s(self) -> float:
        """Smallest round trip in the window, s; NaN before the first sample."""
        return self._rtt_min_ns * 1e-9 if self.samples else float("nan")

    @property
    def offset_ns(self) -> int:
        """Peer clock minus ours, ns: the midpoint of the window's bound (0 before any sample)."""
        return (self._lo + self._hi) // 2

    @property
    def offset_s(self) -> float:
        return self.offset_ns * 1e-9 if self.samples else float("nan")

    @property
    def offset_bound_s(self) -> float:
        """Half width of the offset interval, s: |offset_s - true offset| <= this, whatever the
        path asymmetry (no drift assumed over the window); NaN before any sample."""
        return (self._hi - self._lo) * 0.5e-9 if self.samples else float("nan")

    @property
    def jitter_s(self) -> float:
        """Mean absolute deviation of the window's round trips from their mean, s."""
        n = len(self._samples)
        if n < 2:
            return 0.0
        mean = sum(s[0] for s in self._samples) / n
        return sum(abs(s[0] - mean) for s in self._samples) / n * 1e-9

    def to_local_ns(self, peer_ns: int) -> int:
        """A peer timestamp (ns) on our clock."""
        return peer_ns - self.offset_ns

    def to_peer_ns(self, local_ns: int) -> int:
        """One of our timestamps (ns) on the peer's clock."""
        return local_ns + self.offset_ns


class Timesync:
    """The TIMESYNC protocol for one link, free of I/O: the link (or the plant's radio endpoint)
    feeds it every TIMESYNC it receives and polls it for requests to send.

    period_s: interval between our requests (None: never initiate, only answer).
    One `TimesyncEstimator` per responding peer (sysid, compid), in ``estimators``; a reply is used
    only if its ts1 matches one of our last ``max_outstanding`` requests, once per peer.
    Each reply used is also kept, as ``(tc1_ns, ts1_ns, now_ns)``, in ``replies`` (the newest
    ``max_outstanding``) for a caller that wants the peer's own time stamp ``tc1`` of one of its
    requests (companion/latency.py); whoever takes them pops them.
    """

    def __init__(self, *, period_s: Optional[float] = 1.0, window: int = 32, alpha: float = 0.2,
                 max_rtt_s: float = 10.0, max_outstanding: int = 16):
        self.period_ns = None if period_s is None else int(period_s * 1e9)
        self._window, self._alpha, self._max_rtt_s = window, alpha, max_rtt_s
        self._max_outstanding = max_outstanding
        self._outstanding: OrderedDict[int, set] = OrderedDict()
        self._next_due_ns: Optional[int] = None
        self.estimators: dict[tuple[int, int], TimesyncEstimator] = {}
        self.replies: deque[tuple[int, int, int]] = deque(maxlen=max_outstanding)
        self.requests_sent = 0
        self.requests_answered = 0
        self.replies_unmatched = 0
        self.last_peer: Optional[tuple[int, int]] = None

    def handle(self, msg, now_ns: int):
        """Process a received TIMESYNC `msg` at our time `now_ns`.

        Returns the reply message to send (a request was received) or None (a reply was used).
        """
        if msg.tc1 == 0:
            self.requests_answered += 1
            return mavlink2.MAVLink_timesync_message(max(now_ns, 1), msg.ts1)
        peers = self._outstanding.get(msg.ts1)
        src = (msg._header.srcSystem, msg._header.srcComponent)
        if peers is None or src in peers:
            self.replies_unmatched += 1
            return None
        peers.add(src)
        self.replies.append((msg.tc1, msg.ts1, now_ns))
        est = self.estimators.get(src)
        if est is None:
            est = self.estimators[src] = TimesyncEstimator(self._window, self._alpha, self._max_rtt_s)
        if est.update(msg.tc1, msg.ts1, now_ns):
            self.last_peer = src
        return None

    def poll(self, now_ns: int):
        """A TIMESYNC request to send now, or None if one is not yet due."""
        if self.period_ns is None:
            return None
        if self._next_due_ns is not None and now_ns < self._next_due_ns:
            return None
        self._next_due_ns = now_ns + self.period_ns
        return self.request(now_ns)

    def request(self, now_ns: int):
        """A TIMESYNC request stamped `now_ns`, remembered for matching its replies."""
        ts1 = max(now_ns, 1)
        self._outstanding[ts1] = set()
        while len(self._outstanding) > self._max_outstanding:
            self._outstanding.popitem(last=False)
        self.requests_sent += 1
        return mavlink2.MAVLink_timesync_message(0, ts1)

    @property
    def estimator(self) -> Optional[TimesyncEstimator]:
        """The estimator of the peer that answered last (None before any reply)."""
        return self.estimators.get(self.last_peer) if self.last_peer is not None else None
