"""Reviewing a flight from a tlog: what happened, in figures, from the messages alone.

``review(messages)`` takes ``(t, msg)`` pairs (``t`` the tlog's receive time in s, ``msg`` a
pymavlink message) from any of a session's tlogs (the console's and the companion's GCS link,
or the plant's and the companion's vehicle link) and returns a :class:`Review`:

- **duration** from the first to the last message;
- **link**: which link it is (``gcs``: the vehicle's HEARTBEAT and ATTITUDE; ``vehicle``: its
  HIGHRES_IMU), and per sender (sysid/compid) the packets and the loss from the sequence
  numbers (mavhil.link.stats, the link layer's own accounting: a gap of ``d`` is ``d`` lost, a
  packet up to 16 behind is late, not lost). A program's own messages are in its tlog whole;
  the loss of the others' is what its link lost;
- **modes and arming** from the vehicle's HEARTBEAT (armed flag, custom_mode →
  mavhil/contract.py names): every change with its time, and the time spent in each mode;
  on the vehicle link the plant's HEARTBEAT says only armed or not;
- **texts**: every STATUSTEXT; the **failsafes** among them (``failsafe``, ``lost``, ``landing``,
  ``battery``, ``emergency``, ``cut``, ``crash``), and the refusals;
- **take-off, landing and crash** by gcs/flight_events.py from the altitude: on the GCS link
  LOCAL_POSITION_NED (−z, −vz); on the vehicle link DISTANCE_SENSOR (the height over the
  ground, m; out of range near the ground: 0) and its rate (a fit over 0.25 s of readings);
- **tilt**: the maximum, airborne, of ``acos(cos φ cos θ)`` from ATTITUDE or
  ATTITUDE_QUATERNION (on the vehicle link the plant's AHRS);
- **latency**: the loop latency the companion flew with (NAMED_VALUE_FLOAT ``lat_ms``, GCS link)
  or the plant measured (``loop_ms``, vehicle link): median, 99th percentile, maximum, ms.

It also keeps the series a plot needs (``Review.series``, name → list of (t, value)), the
times relative to the first message. Pure: no file, no clock.

Times are the vehicle's: a tlog stamps each packet with the wall clock it arrived at, which is
the flight's only in real time; a lockstep flight (``mavhil fly --tlog``) flies 12 s in 0.7 s
of wall time. So the vehicle's own message times (``time_boot_ms`` of system 1, the plant's
HIGHRES_IMU and the companion's HIL_ACTUATOR_CONTROLS ``time_usec``: plant time) set the
clock, anchored where the first one arrives, and a message without one is placed the wall
time after the last; a vehicle clock that goes back by more than a second (a new plant) is
anchored afresh, so times never go back.
"""

from __future__ import annotations

import math
import re
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Iterable

from gcs.flight_events import FlightEvents
from gcs.inbound import safe_text
from mavhil.contract import MODE_NAMES
from mavhil.geometry import quat_to_euler
from mavhil.link.stats import SenderStats
from mavhil.wire import StatustextAssembler

__all__ = ["Review", "review", "summary_text", "to_jsonable"]

ARMED_FLAG = 128
CUSTOM_MODE_ENABLED = 1
MAV_TYPE_GCS = 6
FAILSAFE = re.compile(r"failsafe|lost|landing|battery|emergency|cut|crash", re.I)
REFUSED = re.compile(r"refused|rejected|denied", re.I)
RANGE_SLOPE_S = 0.25  # s, the range readings a climb rate is fitted to


@dataclass
class Review:
    """What a tlog says (module docstring); times in s from its first message."""

    link: str = "unknown"  # "gcs" | "vehicle" | "unknown"
    duration_s: float = 0.0
    messages: int = 0
    senders: dict[str, dict] = field(default_factory=dict)  # "1/1" → packets, lost, loss_pct
    changes: list[dict] = field(default_factory=list)  # t, armed, mode
    mode_time_s: dict[str, float] = field(default_factory=dict)
    arms: list[float] = field(default_factory=list)
    disarms: list[float] = field(default_factory=list)
    texts: list[dict] = field(default_factory=list)  # t, severity, text
    failsafes: list[dict] = field(default_factory=list)
    refusals: list[dict] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)  # t, kind, speed
    max_tilt_deg: float | None = None
    max_altitude_m: float | None = None
    latency_ms: dict[str, float] = field(default_factory=dict)  # p50, p99, max
    latency_name: str = ""
    series: dict[str, list] = field(default_factory=dict)

    @property
    def crashes(self) -> list[dict]:
        return [e for e in self.events if e["kind"] == "crash"]


def _slope(points) -> float:
    """Least-squares slope of (x, y) points (0 for fewer than two distinct x)."""
    n = len(points)
    if n < 2:
        return 0.0
    mx = sum(x for x, _ in points) / n
    my = sum(y for _, y in points) / n
    sxx = sum((x - mx) ** 2 for x, _ in points)
    return sum((x - mx) * (y - my) for x, y in points) / sxx if sxx > 0 else 0.0


def _pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))]


class _Reader:
    """Folds the messages in, one at a time."""

    def __init__(self):
        self.r = Review()
        self.t0: float | None = None
        self.t_last = 0.0
        self.wall_last = 0.0
        self.anchor: tuple[float, float] | None = None  # (vehicle time, review time) there
        self.vehicle_last = -math.inf
        self.seq: dict[tuple[int, int], SenderStats] = {}
        self.state: tuple[bool, str] | None = None
        self.state_t = 0.0
        self.flight = FlightEvents()
        self.range_recent: deque[tuple[float, float]] = deque()  # in range: (stamp s, m)
        self.range_low = True  # the last reading in range was under 1 m (or none yet)
        self.latency: list[float] = []
        self.kinds: set[str] = set()
        self.texts = StatustextAssembler()  # a long text comes in 50-character chunks

    def add(self, t: float, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        if self.t0 is None:
            self.t0 = t
        t = self._time(t - self.t0, msg)
        self.t_last = t
        self.r.messages += 1
        self.kinds.add(kind)
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        self.seq.setdefault(key, SenderStats()).on_seq(msg.get_seq())
        handler = getattr(self, "_" + kind, None)
        if handler is not None:
            handler(t, msg)

    def _time(self, wall: float, msg: Any) -> float:
        """s on the vehicle's clock from the first message (module docstring)."""
        v = _vehicle_time(msg)
        if v is None:
            t = self.t_last + max(0.0, wall - self.wall_last)
        else:
            if self.anchor is None or v < self.vehicle_last - 1.0:
                self.anchor = (v, self.t_last + max(0.0, wall - self.wall_last))
            self.vehicle_last = v
            t = max(self.t_last, self.anchor[1] + v - self.anchor[0])
        self.wall_last = wall
        return t

    def _point(self, name: str, t: float, value: float) -> None:
        if value is not None and math.isfinite(value):
            self.r.series.setdefault(name, []).append((t, value))

    # ------------------------------------------------------------ state
    def _HEARTBEAT(self, t: float, msg) -> None:
        if msg.type == MAV_TYPE_GCS or (msg.get_srcSystem(), msg.get_srcComponent()) != (1, 1):
            return  # the vehicle's own (the companion on the GCS link, the plant's)
        armed = bool(msg.base_mode & ARMED_FLAG)
        custom = msg.custom_mode if msg.base_mode & CUSTOM_MODE_ENABLED else None
        mode = "—" if custom is None else MODE_NAMES.get(custom, f"MODE {custom}")
        new = (armed, mode)
        if self.state == new:
            return
        if self.state is not None:
            self._close_state(t)
            if armed and not self.state[0]:
                self.r.arms.append(t)
            if not armed and self.state[0]:
                self.r.disarms.append(t)
        elif armed:
            self.r.arms.append(t)
        self.state, self.state_t = new, t
        self.r.changes.append({"t": t, "armed": armed, "mode": mode})

    def _close_state(self, t: float) -> None:
        if self.state is not None and self.state[0]:  # time armed in each mode
            mode = self.state[1]
            self.r.mode_time_s[mode] = self.r.mode_time_s.get(mode, 0.0) + (t - self.state_t)

    def _STATUSTEXT(self, t: float, msg) -> None:
        whole = self.texts.feed(msg)
        if whole is None:  # more chunks to come: the text is told at its last
            return
        text = safe_text(whole)
        entry = {"t": t, "severity": int(msg.severity), "text": text}
        self.r.texts.append(entry)
        if FAILSAFE.search(text):
            self.r.failsafes.append(entry)
        if REFUSED.search(text):
            self.r.refusals.append(entry)

    # ------------------------------------------------------------ attitude
    def _tilt(self, t: float, roll: float, pitch: float, yaw: float) -> None:
        if not all(math.isfinite(v) for v in (roll, pitch, yaw)):
            return
        for name, v in (("roll", roll), ("pitch", pitch), ("yaw", yaw)):
            self._point(name, t, math.degrees(v))
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, math.cos(roll) * math.cos(pitch)))))
        if self.flight.airborne:
            self.r.max_tilt_deg = max(self.r.max_tilt_deg or 0.0, tilt)

    def _ATTITUDE(self, t: float, msg) -> None:
        self._tilt(t, msg.roll, msg.pitch, msg.yaw)

    def _ATTITUDE_QUATERNION(self, t: float, msg) -> None:
        if "ATTITUDE" in self.kinds:
            return  # the same attitude twice on the GCS link
        q = (msg.q1, msg.q2, msg.q3, msg.q4)
        if all(math.isfinite(c) for c in q) and any(q):
            self._tilt(t, *quat_to_euler(q))

    def _ATTITUDE_TARGET(self, t: float, msg) -> None:
        q = tuple(msg.q)
        if all(math.isfinite(c) for c in q) and any(q):
            r, p, y = quat_to_euler(q)
            self._point("roll_target", t, math.degrees(r))
            self._point("pitch_target", t, math.degrees(p))

    # ------------------------------------------------------------ altitude and position
    def _altitude(self, t: float, alt: float, climb: float | None) -> None:
        if not math.isfinite(alt):
            return
        self._point("altitude", t, alt)
        self.r.max_altitude_m = max(self.r.max_altitude_m or alt, alt)
        event = self.flight.update(t, alt, climb)
        if event is not None:
            self.r.events.append({"t": t, "kind": event.kind, "speed": event.speed,
                                  "text": event.text})

    def _LOCAL_POSITION_NED(self, t: float, msg) -> None:
        self._altitude(t, -msg.z, -msg.vz)
        self._point("north", t, msg.x)
        self._point("east", t, msg.y)

    def _POSITION_TARGET_LOCAL_NED(self, t: float, msg) -> None:
        if not msg.type_mask & 4 and math.isfinite(msg.z):
            self._point("altitude_target", t, -msg.z)

    def _DISTANCE_SENSOR(self, t: float, msg) -> None:
        """The height from a downward range reading: in range, that; out of range (reported
        as max + 1 cm) after a reading under 1 m or before any, on the ground (below its
        minimum); else unknown (above its maximum).

        The climb rate is the least-squares slope of the readings in range of the last
        ``RANGE_SLOPE_S`` (0.25 s), by their own stamps (the tlog's receive times bunch). A
        difference of two readings 40 ms apart made the ~2 cm noise ±1.5 m/s, and the step
        from the last reading (20–30 cm) to the ground in one report read as a 3 m/s crash
        the plant never had: a reading taken as the ground has no rate. The slope lags a fall
        by half the window (~1.2 m/s in free fall)."""
        if "LOCAL_POSITION_NED" in self.kinds:
            return
        lo, hi, d = msg.min_distance, msg.max_distance, msg.current_distance
        recent = self.range_recent
        if lo <= d <= hi:
            h, stamp = d / 100.0, msg.time_boot_ms * 1e-3
            if recent and not 0.0 < stamp - recent[-1][0] < 1.0:
                recent.clear()  # a stamp that steps back or a gap: start again
            recent.append((stamp, h))
            while recent[0][0] < stamp - RANGE_SLOPE_S:
                recent.popleft()
            climb = _slope(recent)
            self.range_low = h < 1.0
        elif self.range_low:
            h, climb = 0.0, None
            recent.clear()
        else:
            return
        self._altitude(t, h, climb)

    # ------------------------------------------------------------ motors, latency
    def _SERVO_OUTPUT_RAW(self, t: float, msg) -> None:
        for i in range(1, 9):
            v = getattr(msg, f"servo{i}_raw", 0)
            if v:
                self._point(f"motor{i}", t, (v - 1000) / 1000.0)

    def _HIL_ACTUATOR_CONTROLS(self, t: float, msg) -> None:
        if msg.get_srcComponent() == 1:
            return
        for i, v in enumerate(msg.controls[:8]):
            if v:
                self._point(f"motor{i + 1}", t, v)

    def _NAMED_VALUE_FLOAT(self, t: float, msg) -> None:
        name = safe_text(msg.name)
        if name in ("lat_ms", "loop_ms") and math.isfinite(msg.value):
            if not self.r.latency_name or self.r.latency_name == name:
                self.r.latency_name = name
                self.latency.append(msg.value)
                self._point("latency_ms", t, msg.value)

    # ------------------------------------------------------------ the end
    def done(self) -> Review:
        r = self.r
        r.duration_s = self.t_last
        self._close_state(self.t_last)
        r.link = "vehicle" if "HIGHRES_IMU" in self.kinds else \
            "gcs" if "ATTITUDE" in self.kinds or "LOCAL_POSITION_NED" in self.kinds else "unknown"
        for (sysid, compid), s in sorted(self.seq.items()):
            r.senders[f"{sysid}/{compid}"] = {"packets": s.received, "lost": s.lost,
                                             "loss_pct": 100.0 * s.loss_fraction}
        if self.latency:
            r.latency_ms = {"p50": _pct(self.latency, 0.5), "p99": _pct(self.latency, 0.99),
                            "max": max(self.latency)}
        return r


_PLANT_USEC = ("HIGHRES_IMU", "HIL_ACTUATOR_CONTROLS")


def _vehicle_time(msg: Any) -> float | None:
    """s, the plant time a message of the vehicle's system (1) carries, or None."""
    if msg.get_srcSystem() != 1:
        return None
    ms = getattr(msg, "time_boot_ms", None)
    if isinstance(ms, int):
        return ms * 1e-3
    if msg.get_type() in _PLANT_USEC:
        return msg.time_usec * 1e-6
    return None


def review(messages: Iterable[tuple[float, Any]]) -> Review:
    """The review of the ``(t, msg)`` pairs of one tlog (module docstring)."""
    reader = _Reader()
    for t, msg in messages:
        reader.add(t, msg)
    return reader.done()


SENDERS = {"1/1": "vehicle", "1/191": "companion", "255/190": "console"}


def _fmt(v, spec: str = ".1f") -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def summary_text(r: Review, name: str = "") -> str:
    """The review as the lines ``mavhil log`` prints."""
    out = [f"{name}: {r.link} link, {r.duration_s:.1f} s, {r.messages} messages"]
    for key, s in r.senders.items():
        who = SENDERS.get(key, "")
        out.append(f"  from {key} {who:<9} {s['packets']:>7} packets, {s['lost']} lost "
                   f"({s['loss_pct']:.2f} %)")
    if r.changes:
        out.append("  arming and modes:")
        for c in r.changes:
            out.append(f"    {c['t']:7.1f} s  {'ARMED   ' if c['armed'] else 'DISARMED'} "
                       f"{c['mode']}")
    if r.mode_time_s:
        out.append("  armed time by mode: " + ", ".join(
            f"{m} {s:.1f} s" for m, s in sorted(r.mode_time_s.items(), key=lambda kv: -kv[1])))
    out.append(f"  armed {len(r.arms)}×, disarmed {len(r.disarms)}×")
    for e in r.events:
        out.append(f"  {e['t']:7.1f} s  {e['text']}")
    out.append(f"  crashes {len(r.crashes)}; max tilt airborne {_fmt(r.max_tilt_deg)}°; "
               f"max altitude {_fmt(r.max_altitude_m, '.2f')} m")
    if r.latency_ms:
        lat = r.latency_ms
        out.append(f"  loop latency ({r.latency_name}) median {lat['p50']:.1f} ms, p99 "
                   f"{lat['p99']:.1f} ms, max {lat['max']:.1f} ms")
    if r.failsafes:
        out.append("  failsafes and cuts:")
        out += [f"    {f['t']:7.1f} s  {f['text']}" for f in r.failsafes]
    if r.refusals:
        out.append(f"  refusals: {len(r.refusals)} (first: {r.refusals[0]['text']})")
    return "\n".join(out)


def to_jsonable(r: Review) -> dict:
    """The review without its series, for ``--json``."""
    d = {k: v for k, v in r.__dict__.items() if k != "series"}
    d["crashes"] = len(r.crashes)
    return d
