"""The loop latency, from the link itself: what delay compensation and motor-gain adaptation
need (companion/flight.py ``FlightStack.latency``), on a vehicle that does not report it.

The loop latency ``L`` of a sensor frame is the time from its sample (HIGHRES_IMU
``time_usec``, the vehicle's clock) to when the setpoint answering it (carrying the same
``time_usec``) is applied on the vehicle: up link + the companion's compute + down link.

Sources, first that applies (:meth:`LoopLatency.estimate`; codes: mavhil/contract.py
``LATENCY_SOURCES``):

1. **param**: ``LAT_FIXED`` > 0 (s) fixes it; ≤ 0 (the default) measures;
2. **plant**: the vehicle's own report (NAMED_VALUE_FLOAT ``loop_ms``, sitl/endpoint.py) while
   the last came within ``stale_s``: the median of the last ``window`` reports (each is one
   setpoint's latency, the newest: over a jittery link one alone is off the typical value by
   the jitter). It wins over the measurement: it is taken where the setpoint is applied, so it
   also counts a wait between a setpoint's arrival and its use, which nothing on the link can
   see;
3. **link**: measured. Once every ``period_s`` a TIMESYNC request (``tc1 = 0``) rides in the
   datagram of the setpoint answering the sample at ``s``. The vehicle stamps ``tc1`` when the
   request arrives, on the clock of its sensor samples (PX4: ``hrt_absolute_time()`` on
   receipt; ArduPilot: the UART's receive time in ``micros64()``; the plant: the physics step
   the datagram is delivered at, which is where the setpoint in it applies). So each answer is
   one sample of the whole loop, on one clock::

       L = tc1 − s

   No clock offset (both times are the vehicle's), no assumption that the two directions are
   alike, the compute time included. The other way round — the up link from each frame's
   receive time and the TIMESYNC offset, the down link as RTT − up — needs the offset, whose
   estimate assumes the fastest trips each way are equal (mavhil/link/timesync.py), and
   counts in the RTT the time the vehicle holds its answer until its next radio frame (the
   plant's: up to a frame, 20 ms). The estimate is the median of the last ``window`` samples
   (one late or early answer moves it by nothing); a sample outside ``[0, max_s]`` (a vehicle
   that stamps TIMESYNC on another clock) is refused and counted;
4. **plant** again, a report gone stale, when there is nothing else;
5. **none**: the delay compensation has no horizon and the motor gains do not adapt. Armed
   for ``warn_s`` with no source, one warning STATUSTEXT (per arming).

The requests go only while the measurement is what would be used (no LAT_FIXED, no fresh
report): a vehicle that reports sees no TIMESYNC traffic from here, beyond one at the start.

:class:`LoopLatency` is the pure estimator (times in, estimate out); :class:`LinkLatency` is
the node's side of it: the requests it sends with setpoints and the answers the vehicle
link's Timesync has matched (``Timesync.replies``). Times in s; all state bounded.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from companion.modes import Notice
from mavhil.contract import LATENCY_SOURCES
from mavhil.records import record

__all__ = ["LatencyConfig", "LatencyEstimate", "LoopLatency", "LinkLatency", "PARAM_PREFIX",
           "WARNING"]

PARAM_PREFIX = "LAT"  # LAT_FIXED
WARNING = "Loop latency unknown: no delay compensation"
SEVERITY_WARNING = 4


@dataclass(frozen=True)
class LatencyConfig:
    """``fixed``: s; > 0 fixes the loop latency (source "param"), ≤ 0 measures it."""

    fixed: float = field(default=0.0, metadata={"lo": -1.0, "hi": 1.0})


@record
class LatencyEstimate:
    value: float | None  # s; None: unknown
    source: str  # one of mavhil.contract.LATENCY_SOURCES

    @property
    def code(self) -> int:
        """The source's number on the wire (NAMED_VALUE_INT "lat_src")."""
        return LATENCY_SOURCES.index(self.source)


NONE = LatencyEstimate(None, "none")


class _Window:
    """The last ``n`` values and their median (None while empty)."""

    def __init__(self, n: int):
        self.values: deque[float] = deque(maxlen=n)
        self.median: float | None = None

    def add(self, value: float) -> None:
        self.values.append(value)
        xs = sorted(self.values)
        k = len(xs)
        self.median = xs[k // 2] if k % 2 else 0.5 * (xs[k // 2 - 1] + xs[k // 2])


class LoopLatency:
    """The loop latency from its sources (module docstring). Fed with vehicle times (s):
    :meth:`report` (the vehicle's own figure), :meth:`echo` (a TIMESYNC answer to a request
    that rode with the setpoint answering a sample); asked at each frame's sample time ``t``:
    :meth:`estimate`, :meth:`probe_due`, :meth:`watch`.

    window: link samples, and reports, kept (each source's median); period_s: between
    requests; stale_s: a report older than this gives way to the measurement; max_s: longest
    plausible sample; warn_s: armed this long with no source, warn.
    """

    def __init__(self, config: LatencyConfig | None = None, *, window: int = 9,
                 period_s: float = 1.0, stale_s: float = 2.0, max_s: float = 2.0,
                 warn_s: float = 3.0):
        if window < 1:
            raise ValueError(f"window must be ≥ 1, got {window}")
        self.config = config or LatencyConfig()
        self.period_s, self.stale_s, self.max_s, self.warn_s = period_s, stale_s, max_s, warn_s
        self._link = _Window(window)
        self._plant = _Window(window)
        self._report_t: float | None = None  # vehicle time of the last report
        self._last_probe: float | None = None
        self._armed_since: float | None = None
        self._warned = False
        self.samples = 0  # link samples taken
        self.refused = 0  # link samples outside [0, max_s]

    # ------------------------------------------------------------ inputs

    def report(self, latency: float, t: float) -> None:
        """The vehicle's own loop latency (s) at its time ``t``; a NaN (none measured yet) or
        a value outside [0, max_s] is ignored."""
        if math.isfinite(latency) and 0.0 <= latency <= self.max_s:
            self._plant.add(latency)
            self._report_t = t

    def echo(self, t_sample: float, t_arrival: float) -> bool:
        """One link sample: the vehicle's time ``t_arrival`` (TIMESYNC tc1) of a request that
        rode with the setpoint answering the sample at ``t_sample``. False (counted in
        ``refused``) when ``t_arrival − t_sample`` is outside [0, max_s]."""
        latency = t_arrival - t_sample
        if not 0.0 <= latency <= self.max_s:
            self.refused += 1
            return False
        self._link.add(latency)
        self.samples += 1
        return True

    # ------------------------------------------------------------ outputs

    def _fresh_report(self, t: float) -> bool:
        return self._report_t is not None and t - self._report_t <= self.stale_s

    def estimate(self, t: float) -> LatencyEstimate:
        """The loop latency at the vehicle time ``t`` and where it comes from."""
        if self.config.fixed > 0.0:
            return LatencyEstimate(self.config.fixed, "param")
        if self._fresh_report(t):
            return LatencyEstimate(self._plant.median, "plant")
        if self._link.median is not None:
            return LatencyEstimate(self._link.median, "link")
        if self._plant.median is not None:
            return LatencyEstimate(self._plant.median, "plant")
        return NONE

    def probe_due(self, t: float) -> bool:
        """Whether a request should ride with the setpoint answering the sample at ``t``
        (then it counts as sent): every ``period_s`` while the measurement is what would be
        used."""
        if self.config.fixed > 0.0 or self._fresh_report(t):
            return False
        last = self._last_probe
        if last is not None and 0.0 <= t - last < self.period_s:
            return False
        self._last_probe = t
        return True

    def watch(self, t: float, armed: bool, source: str) -> Notice | None:
        """The warning to send, once per arming, when armed ``warn_s`` with no source."""
        if not armed:
            self._armed_since, self._warned = None, False
            return None
        if self._armed_since is None:
            self._armed_since = t
        if source != "none" or self._warned or t - self._armed_since < self.warn_s:
            return None
        self._warned = True
        return Notice(SEVERITY_WARNING, WARNING)


class LinkLatency:
    """The node's side of :class:`LoopLatency` on the vehicle ``link`` (a mavhil Link; None:
    no link, nothing measured): :meth:`probe` adds a TIMESYNC request to a setpoint when one is
    due, :meth:`frame` takes the answers the link has matched and gives the estimate in use,
    :meth:`report` passes the vehicle's own figure on. ``config`` and :meth:`configure` are the
    LAT parameters (companion/params.py)."""

    param_prefix = PARAM_PREFIX

    def __init__(self, link, config: LatencyConfig | None = None, max_outstanding: int = 16,
                 **kwargs):
        self.link = link
        self.estimator = LoopLatency(config, **kwargs)
        self.current = NONE  # the estimate of the last frame
        self._outstanding: dict[int, int] = {}  # request ts1 → time_usec of the sample
        self._max_outstanding = max_outstanding
        self._notices: list[Notice] = []

    @property
    def config(self) -> LatencyConfig:
        return self.estimator.config

    def configure(self, config: LatencyConfig) -> None:
        self.estimator.config = config

    def report(self, latency: float, t: float) -> None:
        self.estimator.report(latency, t)

    def probe(self, usec: int) -> list:
        """Messages to send in the datagram of the setpoint answering the sample ``usec`` (µs,
        vehicle time): a TIMESYNC request when one is due, else none. Its ts1 is the link's
        clock, so the link's own TIMESYNC figures stay right."""
        if self.link is None or not self.estimator.probe_due(usec * 1e-6):
            return []
        request = self.link.timesync.request(int(self.link.clock() * 1e9))
        pending = self._outstanding
        pending[request.ts1] = usec
        while len(pending) > self._max_outstanding:  # lost on the way: forget the oldest
            del pending[next(iter(pending))]
        return [request]

    def frame(self, t: float, armed: bool) -> float | None:
        """At the sensor frame sampled at ``t`` (s, vehicle time): take the answers the link
        has matched, update; the loop latency to fly with (s), None while no source."""
        if self.link is not None:
            replies, pending, est = self.link.timesync.replies, self._outstanding, self.estimator
            while replies:
                tc1, ts1, _ = replies.popleft()
                usec = pending.pop(ts1, None)
                if usec is not None:  # ours (the link may send requests of its own)
                    est.echo(usec * 1e-6, tc1 * 1e-9)
        self.current = current = self.estimator.estimate(t)
        notice = self.estimator.watch(t, armed, current.source)
        if notice is not None:
            self._notices.append(notice)
        return current.value

    def take_notices(self) -> list[Notice]:
        out, self._notices = self._notices, []
        return out
