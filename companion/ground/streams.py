"""What the GCS link is sent unasked, at what rate, and what a ground station may ask for
(mavlink.io services: message interval, standard modes; the legacy data streams).

**Streams.** Each stream is one message (:data:`STREAMS`: its default rate, its legacy
MAV_DATA_STREAM group), built by messages.py from the newest frame. They run off the sensor
frames (50 Hz): a stream is due at a frame once its interval has passed since it last went
(plant time), and a frame's due messages go as one datagram (``Link.send_many``); the 10 Hz
ones go together, each slower one a few frames after them (``StreamSpec.phase``). With no
frames (the vehicle link down) only the HEARTBEAT, a mode change and what is asked for go
out. The HEARTBEAT is the 1 Hz wall-clock beat (:meth:`Streams.beat`); CURRENT_MODE goes on
each change of mode (looked at every service of the links) as well as at its 0.5 Hz.

**The budget.** The streams together may take :func:`link_budget` bytes a second of the GCS
link (each message counted at its largest MAVLink 2 packet, signature included when the link
signs, the heartbeat too; several links: the slowest): 80 % of a serial link's ``baud / 10``
(57600 baud: 4608 B/s, which the defaults, 3.4 kB/s, fit signed or not; the rest is left for
replies, parameters and texts), and :data:`NETWORK_BUDGET` on UDP or TCP, or a serial link
faster than that: what the companion packs in well under a tenth of its frame time (≈ 300
messages a second at 5 µs each, DESIGN.md's per-frame budget). If the defaults do not fit (a slow radio), they are all
slowed by the same factor until they do. A SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM that
would take the streams over the budget changes nothing and is refused: DENIED with a
STATUSTEXT naming the rate that does not fit (a slower rate, or another stream slowed, fits).

**Commands** (answered by commands.py's COMMAND_ACK, to the sender; what they ask for goes
right after the ACK, at the next service of the links):

- MAV_CMD_REQUEST_MESSAGE (param1 the message id): any message of :data:`REQUESTABLE`,
  ACCEPTED and sent; AVAILABLE_MODES with param2 the mode index (1..6; 0 or NaN all of them);
  MESSAGE_INTERVAL with param2 the message asked about. One that needs a frame, a GPS report
  or a position not there yet is TEMPORARILY_REJECTED; any other message id DENIED (as PX4:
  the command is known, the message is not one this vehicle sends). param7 (the response
  target) is not read: a reply goes on the link, to every ground station on it;
- MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES (param1 1): AUTOPILOT_VERSION;
  MAV_CMD_REQUEST_PROTOCOL_VERSION (param1 1): PROTOCOL_VERSION; MAV_CMD_GET_HOME_POSITION
  (MAVProxy): HOME_POSITION;
- MAV_CMD_SET_MESSAGE_INTERVAL (param1 the message id, param2 the interval µs, −1 off, 0 the
  default): a stream of :data:`STREAMS`; below one frame (20 ms) it is sent every frame and
  the interval is taken as 20 ms (ACCEPTED, with a STATUSTEXT naming the rate it gets). The
  HEARTBEAT's 1 Hz and the messages sent on request only
  (AUTOPILOT_VERSION, PROTOCOL_VERSION, AVAILABLE_MODES, MESSAGE_INTERVAL) are DENIED, as is
  a message this vehicle never sends, or one over the budget;
- MAV_CMD_GET_MESSAGE_INTERVAL (param1 the message id): MESSAGE_INTERVAL, the interval in µs,
  −1 when off or sent on request only, 0 for a message this vehicle never sends.

**REQUEST_DATA_STREAM** (the legacy message; MAVProxy sends stream 0, rate 4 Hz, every 15 s):
every stream of the group (:data:`STREAMS`; MAV_DATA_STREAM_ALL: all of the groups) at that
rate, or off with start_stop 0 or rate 0; answered with DATA_STREAM (the group's fastest rate
in force, on_off), to the sender. RAW_SENSORS has no stream here (the companion forwards no
raw sensor message). Groups: EXTENDED_STATUS SYS_STATUS, GPS_RAW_INT, EXTENDED_SYS_STATE and
the companion's named values; RC_CHANNELS SERVO_OUTPUT_RAW; RAW_CONTROLLER ATTITUDE_TARGET;
POSITION LOCAL_POSITION_NED, GLOBAL_POSITION_INT; EXTRA1 ATTITUDE, ATTITUDE_QUATERNION;
EXTRA2 VFR_HUD; EXTRA3 ALTITUDE, BATTERY_STATUS. CURRENT_MODE, HOME_POSITION and
AVAILABLE_MODES_MONITOR are in no group.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.ground.messages import MODES, VehicleMessages
from mavhil import wire
from mavhil.link import extra

__all__ = ["Streams", "StreamSpec", "STREAMS", "REQUESTABLE", "link_budget", "NETWORK_BUDGET",
           "SERIAL_SHARE", "MIN_INTERVAL_S"]

M = wire.M
ACCEPTED, TEMPORARILY_REJECTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = M.MAV_RESULT_DENIED
NETWORK_BUDGET = 20_000.0  # B/s, the streams' budget on a network link
SERIAL_SHARE = 0.8  # of a serial link's bytes per second (baud / 10: 8N1)
MIN_INTERVAL_S = 0.02  # s, one 50 Hz frame: the streams run off the frames
HEADER_CRC = 12  # bytes of a MAVLink 2 packet besides its payload
SIGNATURE = 13  # bytes, when signed
BEAT_S = 1.0  # s, the heartbeat's interval (wall clock)
TOLERANCE_S = 0.005  # s, a stream is due this much before its interval is up (a frame's jitter)

EXTENDED_STATUS, RC_CHANNELS = M.MAV_DATA_STREAM_EXTENDED_STATUS, M.MAV_DATA_STREAM_RC_CHANNELS
RAW_CONTROLLER, POSITION = M.MAV_DATA_STREAM_RAW_CONTROLLER, M.MAV_DATA_STREAM_POSITION
EXTRA1, EXTRA2, EXTRA3 = (M.MAV_DATA_STREAM_EXTRA1, M.MAV_DATA_STREAM_EXTRA2,
                          M.MAV_DATA_STREAM_EXTRA3)


@dataclass(frozen=True)
class StreamSpec:
    """One stream: message ``name``, its default rate (Hz; 0: off until asked for), the legacy
    MAV_DATA_STREAM ``group`` it belongs to (None: none), ``count`` messages each time, and
    ``phase``: frames added to its first interval (it first goes one interval after the first
    frame, or after its rate changes). The 10 Hz ones go together; each slower one 1..4 frames
    after them, so the frames that carry the 10 Hz group carry little else (a frame's work and
    bytes stay near the group's)."""

    name: str
    default_hz: float
    group: int | None = None
    phase: int = 0
    count: int = 1


STREAMS: tuple[StreamSpec, ...] = (
    StreamSpec("ATTITUDE", 10.0, EXTRA1),
    StreamSpec("ATTITUDE_QUATERNION", 10.0, EXTRA1),
    StreamSpec("ATTITUDE_TARGET", 10.0, RAW_CONTROLLER),
    StreamSpec("LOCAL_POSITION_NED", 10.0, POSITION),
    StreamSpec("SERVO_OUTPUT_RAW", 10.0, RC_CHANNELS),
    StreamSpec("GLOBAL_POSITION_INT", 5.0, POSITION, phase=1),
    StreamSpec("GPS_RAW_INT", 2.0, EXTENDED_STATUS, phase=2),
    StreamSpec("VFR_HUD", 4.0, EXTRA2, phase=3),
    StreamSpec("ALTITUDE", 4.0, EXTRA3, phase=4),
    StreamSpec("SYS_STATUS", 2.0, EXTENDED_STATUS, phase=1),
    StreamSpec("EXTENDED_SYS_STATE", 1.0, EXTENDED_STATUS, phase=2),
    StreamSpec("BATTERY_STATUS", 1.0, EXTRA3, phase=3),
    # the loop latency lat_ms (NAMED_VALUE_FLOAT, with loop_us) and where it comes from,
    # lat_src (NAMED_VALUE_INT), in the same frame, in that order
    StreamSpec("NAMED_VALUE_FLOAT", 2.0, EXTENDED_STATUS, phase=4, count=2),
    StreamSpec("NAMED_VALUE_INT", 2.0, EXTENDED_STATUS, phase=4),
    StreamSpec("CURRENT_MODE", 0.5, phase=2),
    StreamSpec("HOME_POSITION", 0.0, phase=3),
    StreamSpec("AVAILABLE_MODES_MONITOR", 0.0, phase=1),
)
#: messages sent on request only (REQUEST_MESSAGE), never as a stream
ON_REQUEST = ("HEARTBEAT", "AUTOPILOT_VERSION", "PROTOCOL_VERSION", "AVAILABLE_MODES",
              "MESSAGE_INTERVAL")
#: every message REQUEST_MESSAGE answers
REQUESTABLE = tuple(s.name for s in STREAMS) + ON_REQUEST


def _message_id(name: str) -> int:
    return extra.PROTOCOL_VERSION_ID if name == "PROTOCOL_VERSION" \
        else getattr(M, f"MAVLINK_MSG_ID_{name}")


def _packet_size(name: str) -> int:
    """Bytes of message ``name``'s largest MAVLink 2 packet, unsigned."""
    return HEADER_CRC + M.mavlink_map[_message_id(name)].unpacker.size


def _links(link) -> tuple:
    """The links behind a GCS side's link (a `LinkGroup`'s, or the one)."""
    return tuple(getattr(link, "links", (link,)))


def link_budget(link) -> float:
    """B/s the streams may take of ``link`` (module docstring); of a `LinkGroup`, which sends
    everything on each of its links, its slowest link's."""
    def one(parsed) -> float:
        if parsed.is_serial:
            return min(NETWORK_BUDGET, SERIAL_SHARE * parsed.baud / 10.0)
        return NETWORK_BUDGET
    return min(one(each.parsed) for each in _links(link))


class _Stream:
    __slots__ = ("spec", "interval", "default", "phase", "due_t")

    def __init__(self, spec: StreamSpec, interval: float | None, phase: float):
        self.spec = spec
        self.interval = self.default = interval  # s; None: off
        self.phase = phase  # s, added to its first interval
        self.due_t: float | None = None  # plant time it is next due (None: not started)

    def due(self, t: float) -> bool:
        """Due at frame time ``t``; if so, the next time it is due is moved on."""
        if self.interval is None:
            return False
        # started, or its interval changed: first one interval on; and so when the clock went
        # back past the last send (a new plant starts at 0: its streams waited until the new
        # clock passed the old one's time, 15-64 s of no attitude on the ground station)
        if self.due_t is None or t < self.due_t - self.interval - self.phase - TOLERANCE_S:
            self.due_t = t + self.interval + self.phase
        if t < self.due_t - TOLERANCE_S:
            return False
        behind = t - self.due_t >= self.interval
        self.due_t = (t if behind else self.due_t) + self.interval
        return True


class Streams:
    """The telemetry of a GCS link (``side``: its GcsSide; ``side.node`` the CompanionNode);
    ``budget`` B/s (None: :func:`link_budget` of the side's link)."""

    def __init__(self, side, budget: float | None = None):
        self.side, self.node = side, side.node
        self.messages = VehicleMessages(side.node)
        self.budget = link_budget(side.link) if budget is None else budget
        signed = any(each.codec.signing is not None and each.codec.signing.sign_outgoing
                     for each in _links(side.link))
        self._extra = SIGNATURE if signed else 0
        self._streams = {s.name: _Stream(s, 1.0 / s.default_hz if s.default_hz else None,
                                         s.phase * MIN_INTERVAL_S) for s in STREAMS}
        self._ids = {_message_id(name): name for name in REQUESTABLE}
        self._fit_defaults()
        self._last_beat = -math.inf
        self._replies: list = []  # what was asked for, to go after the command's ACK
        self._mode_sent: tuple[int, int] | None = None  # (standard, custom) last told
        extra.prepare()  # PROTOCOL_VERSION generated now, not at a ground station's request

    # ------------------------------------------------------------ budget

    def _rate_bytes(self, name: str, interval: float | None) -> float:
        if interval is None:
            return 0.0
        spec = self._streams[name].spec
        return spec.count * (_packet_size(name) + self._extra) / max(interval, MIN_INTERVAL_S)

    def load(self, intervals: dict[str, float | None] | None = None) -> float:
        """B/s of the streams (and the heartbeat) at their intervals, or with ``intervals``
        (name → s or None) in place of theirs."""
        intervals = intervals or {}
        total = (_packet_size("HEARTBEAT") + self._extra) / BEAT_S
        for name, st in self._streams.items():
            total += self._rate_bytes(name, intervals.get(name, st.interval))
        return total

    def _fit_defaults(self) -> None:
        fixed = (_packet_size("HEARTBEAT") + self._extra) / BEAT_S
        need = self.load() - fixed
        room = self.budget - fixed
        if need <= room:
            return
        scale = need / room if room > 0 else math.inf
        for st in self._streams.values():
            if st.interval is not None:
                st.interval = st.default = st.interval * scale if math.isfinite(scale) else None

    def interval(self, name: str) -> float | None:
        """s between two of message ``name`` (None: off)."""
        return BEAT_S if name == "HEARTBEAT" else self._streams[name].interval

    # ------------------------------------------------------------ out, unasked

    def beat(self, wall: float) -> bool:
        """The heartbeat, once a second of wall time; True when it went."""
        if wall - self._last_beat < BEAT_S:
            return False
        self._last_beat = wall
        link = self.side.link
        link.send_many(self.messages.build(link.mav, "HEARTBEAT", self.node.last_output))
        return True

    def service(self) -> None:
        """What is owed between frames: the replies to requests (after their ACK), then a
        CURRENT_MODE if the mode changed; one datagram."""
        msgs, self._replies = self._replies, []
        mode = self.messages.current_mode()
        if mode != self._mode_sent:
            self._mode_sent = mode
            msgs += self.messages.build(self.side.link.mav, "CURRENT_MODE", None)
        if msgs:
            self.side.link.send_many(msgs)

    def telemetry(self, k: int, out, loop_us: float, battery_v: float | None) -> None:
        """Frame ``k``'s telemetry as one datagram (``Link.send_many``): every stream due at its
        time (``out.estimate.t``); ``loop_us`` the compute of the last finished frame (the
        battery's voltage, ``battery_v``, is read from the node's battery report)."""
        self.messages.loop_us = loop_us
        t = out.estimate.t
        mav = self.side.link.mav
        msgs = []
        for name, st in self._streams.items():
            if st.due(t):
                msgs += self.messages.build(mav, name, out)
                if name == "CURRENT_MODE":
                    self._mode_sent = self.messages.current_mode()
        if msgs:
            self.side.link.send_many(msgs)

    # ------------------------------------------------------------ asked for

    def command(self, cmd) -> int | None:
        """The answer to a command the streams serve (message requests and intervals), or
        None: not one of theirs (the commands module answers UNSUPPORTED)."""
        c = cmd.command
        if c == M.MAV_CMD_REQUEST_MESSAGE:
            return self._request(cmd)
        if c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(cmd)
        if c == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            return self._reply_interval(cmd.params[0])
        if c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return self._reply_if_one(cmd, "AUTOPILOT_VERSION")
        if c == M.MAV_CMD_REQUEST_PROTOCOL_VERSION:
            return self._reply_if_one(cmd, "PROTOCOL_VERSION")
        if c == M.MAV_CMD_GET_HOME_POSITION:
            return self._reply("HOME_POSITION")
        return None

    def _reply(self, name: str, index: int = 0) -> int:
        msgs = self.messages.build(self.side.link.mav, name, self.node.last_output, index)
        if not msgs:
            return TEMPORARILY_REJECTED
        self._replies += msgs
        return ACCEPTED

    def _reply_if_one(self, cmd, name: str) -> int:
        return self._reply(name) if cmd.finite(1) and round(cmd.params[0]) == 1 else DENIED

    def _request(self, cmd) -> int:
        name = self._named(cmd.params[0])
        if name is None:
            return DENIED
        if name == "MESSAGE_INTERVAL":
            return self._reply_interval(cmd.params[1])
        if name == "AVAILABLE_MODES":
            index = cmd.params[1] if cmd.finite(2) else 0.0
            if index != int(index) or not 0 <= index <= len(MODES):
                return DENIED
            return self._reply(name, int(index))
        return self._reply(name)

    def _named(self, msg_id: float) -> str | None:
        """The message of a command's message-id parameter, if this vehicle sends it."""
        if not math.isfinite(msg_id) or msg_id != int(msg_id):
            return None
        return self._ids.get(int(msg_id))

    def _reply_interval(self, msg_id: float) -> int:
        if not math.isfinite(msg_id) or msg_id != int(msg_id) or msg_id < 0:
            return DENIED
        name = self._ids.get(int(msg_id))
        mav = self.side.link.mav
        if name is None:
            msg = wire.message_interval(mav, int(msg_id), None, available=False)
        elif name in ON_REQUEST and name != "HEARTBEAT":
            msg = wire.message_interval(mav, int(msg_id), None)
        else:
            msg = wire.message_interval(mav, int(msg_id), self.interval(name))
        self._replies.append(msg)
        return ACCEPTED

    def _set_interval(self, cmd) -> int:
        name = self._named(cmd.params[0])
        if name is None or not cmd.finite(2):
            return DENIED
        if name not in self._streams:
            self.side.text(4, f"Interval refused: {name} is sent on request only"
                           if name != "HEARTBEAT" else "Interval refused: HEARTBEAT is 1 Hz")
            return DENIED
        us = cmd.params[1]
        st = self._streams[name]
        if us < 0:
            interval = None
        elif us == 0:
            interval = st.default
        else:
            interval = max(MIN_INTERVAL_S, us * 1e-6)
        what = f"{name} at {1.0 / interval:.3g} Hz" if interval else f"{name} off"
        if not self._change({name: interval}, what):
            return DENIED
        if 0 < us * 1e-6 < MIN_INTERVAL_S:  # accepted, at the rate it can have: say which
            self.side.text(6, f"{name} at {1.0 / MIN_INTERVAL_S:.0f} Hz, the frame rate")
        return ACCEPTED

    def _change(self, intervals: dict[str, float | None], what: str) -> bool:
        """Set the streams' intervals if they fit the budget (or lower the load), else say
        why (``what`` was asked) and change none."""
        load = self.load(intervals)
        if load > self.budget and load > self.load():
            self.side.text(4, f"Rate refused: {what} needs {load:.0f} B/s of the link, over "
                              f"its {self.budget:.0f} B/s budget")
            return False
        for name, interval in intervals.items():
            st = self._streams[name]
            if interval != st.interval:
                st.interval, st.due_t = interval, None
        return True

    def data_stream(self, msg) -> None:
        """REQUEST_DATA_STREAM: a group's streams at a rate, or off; DATA_STREAM back."""
        group, hz = msg.req_stream_id, msg.req_message_rate
        names = [s.name for s in STREAMS if s.group is not None
                 and (group == M.MAV_DATA_STREAM_ALL or s.group == group)]
        if names:
            on = msg.start_stop and hz > 0
            interval = max(MIN_INTERVAL_S, 1.0 / hz) if on else None  # at most every frame
            self._change(dict.fromkeys(names, interval), f"data stream {group} at {hz} Hz")
        rates = [1.0 / self._streams[n].interval for n in names
                 if self._streams[n].interval is not None]
        fastest = max(rates, default=0.0)
        link = self.side.link
        self._replies.append(link.mav.data_stream_encode(group, round(fastest), int(fastest > 0)))
