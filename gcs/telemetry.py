"""The telemetry model: what the vehicle said, derived quantities and link statistics.

A plain object fed with pymavlink message objects, ``TelemetryModel.update(msg, now)``, where
``now`` is the receiver's clock in seconds (injected, so tests are deterministic). It knows
nothing of Textual; the widgets only read it. Each section carries a revision counter
(``rev["attitude"]`` …) that is bumped when the section changes, so the UI redraws only what
changed.

Units: SI inside (rad, m, m/s, V, s). MAVLink units converted here, once per message:
ATTITUDE in rad; LOCAL_POSITION_NED in m (NED, altitude = −z, climb = −vz); SYS_STATUS voltage
in mV, remaining in %; BATTERY_STATUS voltages in mV per cell; SERVO_OUTPUT_RAW in µs
(1000–2000 mapped to 0..1); ACTUATOR_OUTPUT_STATUS already 0..1 (tilt servos −1..1).

Link statistics (per the contract in ../shared/DESIGN.md, "The MAVLink contract") come from
the link layer (``mavhil.link``: sequence accounting per sender, per-type rates, TIMESYNC round
trip), as `LinkReport` snapshots fed with ``update_link(report, now)`` — plain values, so the
model is tested without sockets. From the reports at ``t0`` (the oldest within the window) and
``t1`` (the newest):

- loss % over the window: ``loss = Δlost / (Δlost + Δreceived)``, where ``lost`` counts the
  gaps ``(seq − seq_prev − 1) mod 256`` in each sender's 8-bit sequence number;
- bytes/s ``= Δbytes_in / (t1 − t0)``; the rate of each message type in Hz is the link's own;
- round-trip time: the link's TIMESYNC estimate (``rtt = t3 − ts1`` per answer, averaged);
- level ``ok`` / ``amber`` / ``red`` from loss, RTT and silence (time since the last message
  ``update`` saw); "link lost" after ``lost_after_s`` (1 s) of silence;
- signing of each link (`signing_text`): "signed", "unsigned" or "signing rejected N" — the
  GCS link's N what this console's link refused plus what the companion's GCS links refused
  (NAMED_VALUE_INT ``sign_gcs``), the vehicle link's as the companion says (``sign_veh``;
  mavhil/contract.py).

What comes in is checked once, here (gcs/inbound.py): a message with a non-finite or
implausible value is refused whole, counted by reason (``refusals``, mavhil/refusals.py; the
first of each reason, then one summary every ``REFUSAL_PERIOD_S``, goes to the message log)
and changes nothing, so every figure the widgets draw is finite and the last good one is kept.
Received text (STATUSTEXT, parameter ids, named-value names) is made safe to show
(``safe_text``: no terminal control sequence survives).

Readouts beyond attitude and altitude: the position (m, NED about the start) and velocity
from LOCAL_POSITION_NED, shown only while there is a position estimate (:meth:`has_position`:
a GLOBAL_POSITION_INT within ``POSITION_FRESH_S``, or a LOCAL_POSITION_NED whose horizontal
part is not exactly zero, which is what an estimator without a position sends); ground speed
from VFR_HUD, else from the velocity; the altitude target from POSITION_TARGET_LOCAL_NED (z,
unless its type_mask ignores it) or NAMED_VALUE_FLOAT ``alt_sp``; the battery's charge as
reported (SYS_STATUS or BATTERY_STATUS ``battery_remaining``), else estimated from its voltage
(gcs/battery.py, ``battery_estimated``), and its time left (BATTERY_STATUS
``time_remaining``, else from the charge's fall); the radio (RADIO_STATUS: RSSI, noise,
errors; NAMED_VALUE_FLOAT :data:`~mavhil.contract.RADIO_LOSS`, the vehicle link's loss as the
companion counts it); take-off, landing and crash from the altitude (gcs/flight_events.py);
``landed_state`` from EXTENDED_SYS_STATE; the newest failsafe or disarm reason
(``last_reason``), and after a silence what changed while the link was down.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Mapping

import re

from gcs.battery import TimeLeft, cells_of, lipo_percent
from gcs.flight_events import FlightEvent, FlightEvents
from gcs.inbound import refusal, safe_text
from mavhil.contract import (LATENCY_SOURCE, LATENCY_SOURCES, MODE_NAMES, RADIO_LOSS,
                             SIGNING_GCS, SIGNING_VEHICLE, UNSIGNED)
from mavhil.geometry import quat_to_euler
from mavhil.refusals import Refusals
from mavhil.wire import StatustextAssembler

__all__ = [
    "DEFAULT_MODES",
    "LinkHealth",
    "LinkReport",
    "LogEntry",
    "ParamEntry",
    "TelemetryModel",
    "signing_text",
]

#: custom_mode → mode name, the companion's modes (HEARTBEAT.custom_mode).
DEFAULT_MODES: dict[int, str] = MODE_NAMES

MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_TYPE_GCS = 6
POSITION_TARGET_Z_IGNORE = 4  # POSITION_TARGET_TYPEMASK_Z_IGNORE
MAX_PARAMS = 2048  # parameters kept (a vehicle inventing names does not fill the memory)
MAX_VALUES = 64  # named values kept
POSITION_FRESH_S = 3.0  # s, a GLOBAL_POSITION_INT counts as a position estimate this long
REFUSAL_PERIOD_S = 5.0  # s, one summary of refused messages per reason per period
#: MAV_LANDED_STATE names (EXTENDED_SYS_STATE)
LANDED_STATES = ("unknown", "on ground", "in air", "taking off", "landing")
#: HEARTBEAT system_status (MAV_STATE) that say something is wrong
STATE_WORDS = {5: "CRITICAL", 6: "EMERGENCY"}
# a STATUSTEXT that explains a mode change or a disarm: kept as the last reason
_REASON = re.compile(r"disarm|failsafe|lost|landing|landed|emergency|crash|kill|refused|"
                     r"battery|cut", re.I)

# MAV_SEVERITY names for STATUSTEXT.
_SEVERITY = ["EMERG", "ALERT", "CRIT", "ERROR", "WARN", "NOTICE", "INFO", "DEBUG"]
# MAV_RESULT names for COMMAND_ACK.
_RESULT = ["ACCEPTED", "TEMP_REJECTED", "DENIED", "UNSUPPORTED", "FAILED", "IN_PROGRESS",
           "CANCELLED", "LONG_ONLY", "INT_ONLY", "FRAME_UNSUPPORTED"]
# A few command names for the log (MAV_CMD ids).
_COMMANDS = {400: "ARM_DISARM", 176: "DO_SET_MODE", 22: "NAV_TAKEOFF", 21: "NAV_LAND"}


@dataclass
class LogEntry:
    """One line of the message log (STATUSTEXT or COMMAND_ACK)."""

    t: float
    severity: int  # MAV_SEVERITY (0 = emergency … 7 = debug); COMMAND_ACK: 6 ok, 3 refused
    text: str


@dataclass(frozen=True)
class RadioFigures:
    """The vehicle radio's RADIO_STATUS (SiK units: RSSI and noise 0..254, 255 unknown)."""

    rssi: int
    remrssi: int
    noise: int
    remnoise: int
    rxerrors: int
    fixed: int
    txbuf: int  # % free
    t: float  # s, when it came


@dataclass
class ParamEntry:
    """One parameter as the vehicle reported it (PARAM_VALUE)."""

    name: str
    value: float
    type: int  # MAV_PARAM_TYPE
    index: int
    count: int
    requested: float | None = None  # the value we last PARAM_SET, until its echo arrives
    accepted: bool = False  # the echo of our last PARAM_SET matched it
    refused: bool = False  # the echo differed from what we set
    refused_value: float | None = None  # what we asked for when refused
    t: float = 0.0  # time of the last PARAM_VALUE


@dataclass
class LinkHealth:
    """A snapshot of link health, ``TelemetryModel.link(now)``."""

    rtt_s: float | None
    loss_pct: float
    rates_hz: dict[str, float]
    bytes_per_s: float
    signed: bool
    silence_s: float
    lost: bool
    level: str  # "ok" | "amber" | "red"
    received: int
    signature_errors: int = 0
    crc_errors: int = 0
    tx_dropped: int = 0
    gcs_signing: str = "unsigned"  # this console's link to the companion (`signing_text`)
    vehicle_signing: str | None = None  # the companion's vehicle link; None: not said


def signing_text(signed: bool, refused: int) -> str:
    """A link's signing as the link panel shows it: "signing rejected N" once its signing has
    refused N > 0 packets, else "signed" or "unsigned"."""
    if refused > 0:
        return f"signing rejected {refused}"
    return "signed" if signed else "unsigned"


@dataclass(frozen=True)
class LinkReport:
    """A snapshot of the link layer's statistics (``mavhil.link.LinkStats``), taken by the
    thread that owns the link and handed to the UI (a plain value: safe across threads).

    Counters are totals since the link opened; the model turns two reports ``window_s`` apart
    into windowed figures. ``rx_rates`` are the link's own sliding-window rates (Hz per message
    type); ``rtt_s`` is the TIMESYNC round trip (exponential average), None before a sample.
    """

    packets_in: int = 0
    bytes_in: int = 0
    packets_out: int = 0
    bytes_out: int = 0
    received: int = 0  # packets counted in the per-sender sequence accounting
    lost: int = 0  # sequence gaps, summed over senders
    rx_rates: Mapping[str, float] = field(default_factory=dict)
    rtt_s: float | None = None
    rtt_min_s: float | None = None
    crc_errors: int = 0
    signature_errors: int = 0
    tx_dropped: int = 0
    signing: bool = False  # the link signs and verifies

    @classmethod
    def from_stats(cls, stats: Any, signing: bool = False) -> "LinkReport":
        """Snapshot a ``mavhil.link.LinkStats`` (read on the thread that owns its link)."""
        senders = list(stats.senders.values())
        have_rtt = stats.timesync_samples > 0
        return cls(
            packets_in=stats.packets_in, bytes_in=stats.bytes_in,
            packets_out=stats.packets_out, bytes_out=stats.bytes_out,
            received=sum(s.received for s in senders), lost=sum(s.lost for s in senders),
            rx_rates=stats.rx_rates(),
            rtt_s=stats.rtt_s if have_rtt else None,
            rtt_min_s=stats.rtt_min_s if have_rtt else None,
            crc_errors=stats.crc_errors, signature_errors=stats.signature_errors,
            tx_dropped=stats.tx_dropped, signing=signing)


def _ring(window_s: float, rate_hz: float = 60.0) -> deque:
    return deque(maxlen=int(window_s * rate_hz) + 8)


class TelemetryModel:
    """Everything the vehicle told the console, plus derived link statistics.

    Parameters
    ----------
    mode_names : custom_mode → name table (HEARTBEAT.custom_mode); default ``DEFAULT_MODES``.
    plot_window_s : length of the ring buffers for the plots (s).
    log_size : number of log lines kept (newest first).
    lost_after_s : silence after which the link is "lost" (s).
    vehicle_sysid : only messages from this system update the vehicle state (None = any).
    stats_window_s : window of the loss and bytes/s figures (s).
    """

    def __init__(
        self,
        mode_names: Mapping[int, str] | None = None,
        plot_window_s: float = 30.0,
        log_size: int = 200,
        lost_after_s: float = 1.0,
        vehicle_sysid: int | None = 1,
        stats_window_s: float = 2.0,
    ):
        self.mode_names = dict(DEFAULT_MODES if mode_names is None else mode_names)
        self.plot_window_s = plot_window_s
        self.lost_after_s = lost_after_s
        self.vehicle_sysid = vehicle_sysid
        self.rev: dict[str, int] = dict.fromkeys(
            ("attitude", "position", "battery", "state", "motors", "values", "log", "params",
             "link", "plots", "radio"), 0)
        # attitude (rad), body FRD → NED
        self.roll = self.pitch = self.yaw = 0.0
        self.rollspeed = self.pitchspeed = self.yawspeed = 0.0
        self.q: tuple[float, float, float, float] | None = None
        self.target_roll: float | None = None
        self.target_pitch: float | None = None
        self.target_yaw: float | None = None
        self.target_thrust: float | None = None
        self.have_attitude = False
        # position (m, m/s): NED about the start point
        self.altitude: float | None = None
        self.climb: float | None = None
        self.altitude_target: float | None = None
        self.north = self.east = 0.0
        self.v_north = self.v_east = 0.0
        self._horizontal_seen = False  # a LOCAL_POSITION_NED with a horizontal part
        self._global_t: float | None = None  # the newest GLOBAL_POSITION_INT
        self._hud_speed: tuple[float, float] | None = None  # VFR_HUD groundspeed, t
        self.home: tuple[float, float, float] | None = None  # lat, lon (deg), alt (m AMSL)
        # battery
        self.voltage: float | None = None
        self.current: float | None = None
        self.battery_pct: float | None = None
        self.battery_estimated = False  # battery_pct from the voltage, not reported
        self.battery_time_left_s: float | None = None
        self._reported_time_left = False
        self._time_left = TimeLeft()
        self._cells: int | None = None  # the pack's cell count, guessed from a voltage
        # state
        self.armed = False
        self.mode = "—"
        self.custom_mode: int | None = None
        self.have_heartbeat = False
        self.vehicle_type: int | None = None
        self.system_status: int | None = None  # HEARTBEAT MAV_STATE
        self.landed_state: int | None = None  # EXTENDED_SYS_STATE MAV_LANDED_STATE
        # take-off, landing, crash (gcs/flight_events.py), newest last
        self.flight_events = FlightEvents()
        self.events: deque[FlightEvent] = deque(maxlen=50)
        self.last_reason: LogEntry | None = None  # the newest failsafe / disarm explanation
        # the radio (RADIO_STATUS) and the vehicle link's loss as the companion counts it (%)
        self.radio: RadioFigures | None = None
        self.radio_loss_pct: float | None = None
        # what was refused, by reason (gcs/inbound.py)
        self.refusals = Refusals(period_s=REFUSAL_PERIOD_S)
        # motors: outputs 0..1 (tilt servos −1..1)
        self.motors: list[float] = []
        # NAMED_VALUE_FLOAT name → value
        self.values: dict[str, float] = {}
        # where the companion's loop latency (values["lat_ms"]) comes from: "none" | "param" |
        # "plant" | "link" (NAMED_VALUE_INT lat_src, mavhil.contract); None: not said
        self.latency_source: str | None = None
        # message log, newest first; a long STATUSTEXT comes in chunks (MAVLink 2 id, chunk_seq)
        # and is logged whole
        self.log: deque[LogEntry] = deque(maxlen=log_size)
        self._texts = StatustextAssembler()
        # parameters by name, in index order when listed
        self.params: dict[str, ParamEntry] = {}
        self.param_count: int | None = None
        # link
        self.stats_window_s = stats_window_s
        self.report: LinkReport | None = None  # the newest
        self._reports: deque[tuple[float, LinkReport]] = deque()
        self.received = 0  # messages folded in
        self.t_first: float | None = None
        self.t_last: float | None = None
        self.signed = False
        # the companion's word on its links' signing (NAMED_VALUE_INT sign_veh, sign_gcs)
        self.companion_signing: dict[str, int] = {}
        self._acked: dict[int, tuple[int, float]] = {}  # command → (result, t)
        self._gap: tuple[float, bool, str] | None = None  # (silence s, armed, mode) before it
        # plots: (t, value) ring buffers
        self.plots: dict[str, deque] = {
            k: _ring(plot_window_s)
            for k in ("roll", "roll_target", "pitch", "pitch_target", "alt", "alt_target")
        }

    # ------------------------------------------------------------------ feeding
    def _bump(self, *sections: str) -> None:
        for s in sections:
            self.rev[s] += 1

    def update(self, msg: Any, now: float) -> None:
        """Fold one received pymavlink message into the model; ``now`` in s. A message with a
        value the console may not use is refused (module docstring) and changes nothing."""
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        self.received += 1
        if self.t_first is None:
            self.t_first = now
        silence = None if self.t_last is None else now - self.t_last
        self.t_last = now
        self.signed = bool(getattr(msg, "_signed", False))
        if silence is not None and silence > self.lost_after_s:
            self._gap = (silence, self.armed, self.mode)  # judged at the next heartbeat
        if self.vehicle_sysid is not None and msg.get_srcSystem() != self.vehicle_sysid:
            return
        handler = getattr(self, "_on_" + mtype, None)
        if handler is None:
            return
        why = refusal(msg)
        if why:
            self._refuse(f"{mtype} refused: {why}", now)
            return
        handler(msg, now)

    def _refuse(self, reason: str, now: float) -> None:
        text = self.refusals.refuse(reason, now)
        if text is not None:
            self.note_local(f"console {text}", now, 4)

    def _push_plot(self, key: str, now: float, value: float | None) -> None:
        if value is None:
            return
        ring = self.plots[key]
        ring.append((now, value))
        t0 = now - self.plot_window_s
        while ring and ring[0][0] < t0:
            ring.popleft()

    def _on_ATTITUDE(self, msg: Any, now: float) -> None:
        self.roll, self.pitch, self.yaw = msg.roll, msg.pitch, msg.yaw
        self.rollspeed, self.pitchspeed, self.yawspeed = msg.rollspeed, msg.pitchspeed, msg.yawspeed
        self._attitude_common(now)

    def _on_ATTITUDE_QUATERNION(self, msg: Any, now: float) -> None:
        n = math.sqrt(msg.q1 ** 2 + msg.q2 ** 2 + msg.q3 ** 2 + msg.q4 ** 2)  # ≈ 1 (inbound)
        self.q = (msg.q1 / n, msg.q2 / n, msg.q3 / n, msg.q4 / n)
        self.roll, self.pitch, self.yaw = quat_to_euler(self.q)
        self.rollspeed, self.pitchspeed, self.yawspeed = msg.rollspeed, msg.pitchspeed, msg.yawspeed
        self._attitude_common(now)

    def _attitude_common(self, now: float) -> None:
        self.have_attitude = True
        self._push_plot("roll", now, self.roll)
        self._push_plot("pitch", now, self.pitch)
        self._push_plot("roll_target", now, self.target_roll)
        self._push_plot("pitch_target", now, self.target_pitch)
        self._bump("attitude", "plots")

    def _on_ATTITUDE_TARGET(self, msg: Any, now: float) -> None:
        q = tuple(msg.q)
        if any(q):
            n = math.sqrt(sum(c * c for c in q))  # ≈ 1 (inbound)
            self.target_roll, self.target_pitch, self.target_yaw = \
                quat_to_euler(tuple(c / n for c in q))
        self.target_thrust = msg.thrust
        self._bump("attitude")

    def _on_LOCAL_POSITION_NED(self, msg: Any, now: float) -> None:
        self.altitude = -msg.z
        self.climb = -msg.vz
        self.north, self.east, self.v_north, self.v_east = msg.x, msg.y, msg.vx, msg.vy
        if msg.x or msg.y or msg.vx or msg.vy:
            self._horizontal_seen = True
        self._push_plot("alt", now, self.altitude)
        self._push_plot("alt_target", now, self.altitude_target)
        self._bump("position", "plots")
        event = self.flight_events.update(now, self.altitude, self.climb)
        if event is not None:
            self.events.append(event)
            self.note_local(event.text, now, 2 if event.kind == "crash" else 6)
            self._bump("state")

    def _on_GLOBAL_POSITION_INT(self, msg: Any, now: float) -> None:
        self._global_t = now
        self._bump("position")

    def _on_HOME_POSITION(self, msg: Any, now: float) -> None:
        self.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        self._bump("position")

    def _on_VFR_HUD(self, msg: Any, now: float) -> None:
        self._hud_speed = (msg.groundspeed, now)
        self._bump("position")

    def _on_ALTITUDE(self, msg: Any, now: float) -> None:
        if self.altitude is None and math.isfinite(msg.altitude_relative):
            self.altitude = msg.altitude_relative  # until a LOCAL_POSITION_NED says it
            self._bump("position")

    def _on_POSITION_TARGET_LOCAL_NED(self, msg: Any, now: float) -> None:
        if msg.type_mask & POSITION_TARGET_Z_IGNORE or math.isnan(msg.z):
            return
        self.altitude_target = -msg.z
        self._bump("position")

    def _on_SYS_STATUS(self, msg: Any, now: float) -> None:
        if msg.voltage_battery not in (0, 65535):
            self.voltage = msg.voltage_battery / 1000.0
        if msg.current_battery >= 0:
            self.current = msg.current_battery / 100.0
        self._charge(msg.battery_remaining, None, now)

    def _on_BATTERY_STATUS(self, msg: Any, now: float) -> None:
        cells = [v for v in msg.voltages if v not in (65535, 0)]
        if cells:
            self.voltage = sum(cells) / 1000.0
        if msg.current_battery >= 0:
            self.current = msg.current_battery / 100.0
        self._charge(msg.battery_remaining, len(cells) or None, now)
        if msg.time_remaining > 0:
            self.battery_time_left_s = float(msg.time_remaining)
            self._reported_time_left = True
            self._bump("battery")

    def _charge(self, remaining: int, cells: int | None, now: float) -> None:
        """The charge (%) as reported (``remaining`` ≥ 0), else estimated from the voltage;
        the time left from its fall unless the vehicle reports one."""
        if remaining >= 0:
            self.battery_pct, self.battery_estimated = float(remaining), False
        elif self.voltage is not None:
            if cells is None:
                self._cells = self._cells or cells_of(self.voltage)  # from the first reading
            pct = lipo_percent(self.voltage, cells or self._cells)
            self.battery_pct, self.battery_estimated = pct, True
        if self.battery_pct is not None and not self._reported_time_left:
            if self.armed:
                self.battery_time_left_s = self._time_left.update(now, self.battery_pct)
            else:
                self._time_left.reset()
                self.battery_time_left_s = None
        self._bump("battery")

    def _on_HEARTBEAT(self, msg: Any, now: float) -> None:
        if msg.type == MAV_TYPE_GCS:
            return
        armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
        mode = self.mode_names.get(msg.custom_mode, f"MODE {msg.custom_mode}")
        if self._gap is not None:
            self._after_gap(armed, mode, now)
        if armed and not self.armed and self.have_heartbeat:
            self.last_reason = None  # why it last disarmed: no longer the news once re-armed
        if armed != self.armed or mode != self.mode or not self.have_heartbeat \
                or msg.system_status != self.system_status:
            self.armed, self.mode, self.custom_mode = armed, mode, msg.custom_mode
            self.system_status = msg.system_status
            self._bump("state")
        self.have_heartbeat = True
        self.vehicle_type = msg.type

    def _after_gap(self, armed: bool, mode: str, now: float) -> None:
        """The first heartbeat after a silence: say what changed while the link was down (its
        STATUSTEXT explaining it never came)."""
        silence, was_armed, was_mode = self._gap
        self._gap = None
        if not self.have_heartbeat or (armed, mode) == (was_armed, was_mode):
            self.note_local(f"link back after {silence:.1f} s", now, 5)
            return
        before = f"{'ARMED' if was_armed else 'DISARMED'} {was_mode}"
        after = f"{'ARMED' if armed else 'DISARMED'} {mode}"
        what = "disarmed" if was_armed and not armed else f"now {after}"
        text = f"{what} while the link was down ({silence:.0f} s; was {before})"
        entry = self.note_local(text, now, 4)
        self.last_reason = entry
        self._bump("state")

    def _on_EXTENDED_SYS_STATE(self, msg: Any, now: float) -> None:
        if msg.landed_state != self.landed_state:
            self.landed_state = msg.landed_state
            self._bump("state")

    def _on_RADIO_STATUS(self, msg: Any, now: float) -> None:
        self.radio = RadioFigures(msg.rssi, msg.remrssi, msg.noise, msg.remnoise, msg.rxerrors,
                                  msg.fixed, msg.txbuf, now)
        self._bump("radio")

    def _on_SERVO_OUTPUT_RAW(self, msg: Any, now: float) -> None:
        raw = [getattr(msg, f"servo{i}_raw", 0) for i in range(1, 17)]
        n = 0
        for i, v in enumerate(raw):
            if v:
                n = i + 1
        self.motors = [min(max((v - 1000) / 1000.0, 0.0), 1.0) for v in raw[:n]]
        self._bump("motors")

    def _on_ACTUATOR_OUTPUT_STATUS(self, msg: Any, now: float) -> None:
        self.motors = [float(v) for v in msg.actuator[: msg.active]]
        self._bump("motors")

    def _on_NAMED_VALUE_FLOAT(self, msg: Any, now: float) -> None:
        name = safe_text(msg.name)
        if name not in self.values and len(self.values) >= MAX_VALUES:
            return  # a sender inventing names: keep the ones we have
        self.values[name] = msg.value
        if name in ("alt_sp", "alt_tgt", "alt_target"):
            self.altitude_target = msg.value
            self._bump("position")
        if name == RADIO_LOSS:
            self.radio_loss_pct = msg.value
            self._bump("radio")
        self._bump("values")

    def _on_NAMED_VALUE_INT(self, msg: Any, now: float) -> None:
        name = safe_text(msg.name)
        if name == LATENCY_SOURCE:
            code = msg.value
            self.latency_source = LATENCY_SOURCES[code] if 0 <= code < len(LATENCY_SOURCES) \
                else f"#{code}"
            self._bump("values")
        elif name in (SIGNING_VEHICLE, SIGNING_GCS):
            self.companion_signing[name] = int(msg.value)
            self._bump("link")

    def _on_STATUSTEXT(self, msg: Any, now: float) -> None:
        text = self._texts.feed(msg)
        if text is None:  # a chunk of a longer text: logged when the last one comes
            return
        text = safe_text(text)
        entry = LogEntry(now, min(max(int(msg.severity), 0), 7), text)
        self.log.appendleft(entry)
        if entry.severity <= 4 or _REASON.search(text):
            self.last_reason = entry
            self._bump("state")
        self._bump("log")

    def _on_COMMAND_ACK(self, msg: Any, now: float) -> None:
        self._acked[msg.command] = (msg.result, now)
        name = _COMMANDS.get(msg.command, str(msg.command))
        result = _RESULT[msg.result] if 0 <= msg.result < len(_RESULT) else str(msg.result)
        severity = 6 if msg.result in (0, 5) else 3
        self.log.appendleft(LogEntry(now, severity, f"ACK {name}: {result}"))
        self._bump("log")

    def _on_PARAM_VALUE(self, msg: Any, now: float) -> None:
        name = safe_text(msg.param_id)
        entry = self.params.get(name)
        if entry is None:
            if len(self.params) >= MAX_PARAMS:
                return
            entry = ParamEntry(name, msg.param_value, msg.param_type, msg.param_index,
                               msg.param_count)
            self.params[name] = entry
        entry.value = msg.param_value
        entry.type = msg.param_type
        if msg.param_index != 65535:
            entry.index = msg.param_index
        entry.count = msg.param_count
        entry.t = now
        self.param_count = msg.param_count
        if entry.requested is not None:
            if _same_value(entry.requested, msg.param_value):
                entry.accepted, entry.refused, entry.refused_value = True, False, None
            else:
                entry.accepted, entry.refused = False, True
                entry.refused_value = entry.requested
            entry.requested = None
        self._bump("params")

    def update_link(self, report: LinkReport, now: float) -> None:
        """Fold in a `LinkReport` taken at ``now`` (s). Keeps the reports of the last
        ``stats_window_s`` plus one older (the window's base)."""
        self.report = report
        hist = self._reports
        hist.append((now, report))
        t0 = now - self.stats_window_s
        while len(hist) >= 2 and hist[1][0] <= t0:
            hist.popleft()
        self.rev["link"] += 1

    @property
    def rtt_s(self) -> float | None:
        """The link's TIMESYNC round trip (s), None before the first answer."""
        return None if self.report is None else self.report.rtt_s

    def _windowed(self) -> tuple[float, float]:
        """(loss %, bytes/s) between the window's base report and the newest (module doc);
        the first report counts from the link's opening (loss only)."""
        hist = self._reports
        if not hist:
            return 0.0, 0.0
        t1, r1 = hist[-1]
        if len(hist) == 1:
            t0, lost0, rx0, b0 = t1, 0, 0, r1.bytes_in
        else:
            t0, r0 = hist[0]
            lost0, rx0, b0 = r0.lost, r0.received, r0.bytes_in
        dlost, drx = r1.lost - lost0, r1.received - rx0
        loss = 100.0 * dlost / (dlost + drx) if dlost + drx > 0 else 0.0
        bps = (r1.bytes_in - b0) / (t1 - t0) if t1 > t0 else 0.0
        return loss, bps

    # ------------------------------------------------------------------ the console's own acts
    def note_param_set(self, name: str, value: float) -> None:
        """Record that we PARAM_SET ``name`` to ``value``; the echo decides accepted/refused."""
        entry = self.params.get(name)
        if entry is None:
            entry = ParamEntry(name, float("nan"), 9, 65535, self.param_count or 0)
            self.params[name] = entry
        entry.requested = float(value)
        self._bump("params")

    def note_local(self, text: str, now: float, severity: int = 6) -> LogEntry:
        """Add a console-side line to the message log (e.g. "sent EMERGENCY STOP")."""
        entry = LogEntry(now, severity, text)
        self.log.appendleft(entry)
        self._bump("log")
        return entry

    def acked(self, command: int, since: float = -math.inf) -> int | None:
        """The MAV_RESULT of the newest COMMAND_ACK for ``command`` received after ``since``."""
        got = self._acked.get(command)
        if got is None or got[1] < since:
            return None
        return got[0]

    # ------------------------------------------------------------------ derived
    def link(self, now: float) -> LinkHealth:
        """Link health at time ``now``: amber if loss > 5 %, RTT > 0.15 s or 0.3 s of silence;
        red if loss > 20 %, RTT > 0.5 s or silent longer than ``lost_after_s`` (then "lost")."""
        silence = math.inf if self.t_last is None else max(now - self.t_last, 0.0)
        lost = silence > self.lost_after_s
        loss, bps = self._windowed()
        rep = self.report
        rtt = self.rtt_s
        if lost or loss > 20.0 or (rtt is not None and rtt > 0.5):
            level = "red"
        elif loss > 5.0 or silence > 0.3 or (rtt is not None and rtt > 0.15):
            level = "amber"
        else:
            level = "ok"
        return LinkHealth(
            rtt_s=rtt,
            loss_pct=loss,
            rates_hz=dict(rep.rx_rates) if rep is not None else {},
            bytes_per_s=bps,
            signed=self.signed,
            silence_s=silence,
            lost=lost,
            level=level,
            received=self.received,
            signature_errors=rep.signature_errors if rep is not None else 0,
            crc_errors=rep.crc_errors if rep is not None else 0,
            tx_dropped=rep.tx_dropped if rep is not None else 0,
            **self._signing(rep),
        )

    def has_position(self, now: float) -> bool:
        """True while there is a position estimate (module docstring)."""
        fresh = self._global_t is not None and now - self._global_t <= POSITION_FRESH_S
        return fresh or (self._horizontal_seen and self.altitude is not None)

    def ground_speed(self, now: float) -> float | None:
        """m/s: VFR_HUD's while it is fresh, else the horizontal speed of the estimate (with a
        position estimate); None when neither."""
        hud = self._hud_speed
        if hud is not None and now - hud[1] <= POSITION_FRESH_S:
            return hud[0]
        if self.has_position(now):
            return math.hypot(self.v_north, self.v_east)
        return None

    @property
    def landed_text(self) -> str | None:
        """EXTENDED_SYS_STATE's landed state in words (None before one came)."""
        s = self.landed_state
        return None if s is None else LANDED_STATES[s] if 0 <= s < len(LANDED_STATES) \
            else f"state {s}"

    @property
    def state_word(self) -> str | None:
        """"CRITICAL" or "EMERGENCY" when the heartbeat's system_status says so."""
        return STATE_WORDS.get(self.system_status)

    @property
    def refused(self) -> int:
        """Messages refused so far (gcs/inbound.py)."""
        return self.refusals.total

    def _signing(self, rep: LinkReport | None) -> dict[str, str | None]:
        """The link panel's signing words for each link (`signing_text`)."""
        said = self.companion_signing
        ours = rep.signature_errors if rep is not None else 0
        gcs = signing_text(self.signed, ours + max(0, said.get(SIGNING_GCS, 0)))
        vehicle = said.get(SIGNING_VEHICLE)
        if vehicle is not None:
            vehicle = signing_text(vehicle != UNSIGNED, max(0, vehicle))
        return {"gcs_signing": gcs, "vehicle_signing": vehicle}

    def sorted_params(self) -> list[ParamEntry]:
        """Parameters in index order (unknown index last, then by name)."""
        return sorted(self.params.values(), key=lambda p: (p.index, p.name))


def _same_value(a: float, b: float) -> bool:
    """PARAM_VALUE travels as float32: compare at float32 precision."""
    if math.isnan(a) or math.isnan(b):
        return False
    return abs(a - b) <= 1e-6 * max(1.0, abs(a), abs(b))
