"""The plant's MAVLink endpoint: sensor frames out, setpoints in, through the emulated radio.

Pure logic: bytes and plant time in, bytes out; the sockets and the clocks are in sitl/server.py.

Per radio frame k at plant time ``t_k = k T`` (T = 1 / frame rate):
1. the plant's physics has run up to ``t_k``; the sensors are sampled (``SensorFrame``);
2. the frame scheduler picks, within the radio's byte budget, which streams go now
   (HIGHRES_IMU first every frame; the rest at their rates, deferred when the radio is full);
3. the frame's messages travel as one packet through the up channel (latency, jitter, loss,
   bandwidth, corruption), and whatever the channel delivers is handed to the I/O side.
Bytes from the companion enter the down channel when they arrive; once delivered they are
decoded (a bad CRC is counted and dropped) and a valid setpoint is applied at the physics step
where it lands, so the loop latency is exactly ``t_applied − t_sample``, measured from the
``time_usec`` the setpoint carries (the sensor frame it answers, ../shared/DESIGN.md).

Setpoints: HIL_ACTUATOR_CONTROLS (controls[0:n] motor commands in [0, 1]; for a tilting
airframe controls[n:2n] the tilt servos in [−1, 1]; armed when ``mode`` has
MAV_MODE_FLAG_SAFETY_ARMED) or SET_ATTITUDE_TARGET (the emulated on-board flight controller,
sitl/flight_controller.py, closes attitude and rate loops at the physics rate). NaN, infinite or
out-of-range values are refused, counted and reported in a STATUSTEXT, never applied. With no
valid setpoint for ``command_timeout_s`` the motors are cut, with a STATUSTEXT. Packets the
link refuses (unsigned, replayed or forged on a signed link; MAVLink 1: mavhil/link/signing.py)
are counted in the codec's statistics and said in a STATUSTEXT, rate-limited
(mavhil/link/rejections.py: "plant: unsigned HIL_ACTUATOR_CONTROLS refused").

Lockstep: :meth:`advance_to` stops at the delivery of each frame that carries a HIGHRES_IMU the
companion has not seen, and returns it; the clock then waits for the setpoint that answers it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

from mavhil import wire
from mavhil.contract import IGNORE_THRUST
from mavhil.link import Codec, Rejections, Timesync
from mavhil.measurements import SensorFrame
from mavhil.records import record
from mavhil.refusals import Refusals
from mavhil.window import window
from sitl.command_loss import LossLanding
from sitl.flight_controller import AttitudeTarget, OnboardFlightController
from sitl.plant import Plant, ideal_frame
from sitl.radio import Radio
from sitl.scheduler import DEFAULT_STREAMS, FrameScheduler, StreamSpec
from sitl.state import ActuatorCommand

__all__ = ["EndpointConfig", "EndpointStats", "PlantEndpoint", "Delivery"]

M = wire.M
SEVERITY_CRITICAL, SEVERITY_WARNING, SEVERITY_INFO = 2, 4, 6
MAV_TYPES = {"quadrotor": M.MAV_TYPE_QUADROTOR, "tricopter": M.MAV_TYPE_TRICOPTER,
             "hexarotor": M.MAV_TYPE_HEXAROTOR}
# The sensors with rates of their own are sent when they have a new sample (on demand), so a
# 5 Hz GPS never falls between the beats of a 5 Hz stream clock.
SENSOR_STREAMS = ("DISTANCE_SENSOR", "GPS_RAW_INT", "BATTERY_STATUS", "RAW_RPM")
STREAMS: tuple[StreamSpec, ...] = tuple(
    replace(s, on_demand=True) if s.name in SENSOR_STREAMS else s for s in DEFAULT_STREAMS
) + (StreamSpec("NAMED_VALUE_FLOAT", 8, 2.0),)


@dataclass(frozen=True)
class EndpointConfig:
    command_timeout_s: float = 0.5
    home: wire.Home = field(default_factory=wire.Home)
    frame_rate: float = 50.0
    # send the measured loop latency (NAMED_VALUE_FLOAT "loop_ms", 2 Hz); False: a vehicle
    # that does not, as a real one would not (the companion then measures it over the link)
    report_latency: bool = True
    # with no setpoint for command_timeout_s: "land" (level, descend at land_rate with the
    # vehicle's own loops: sitl/command_loss.py) or "cut" the motors
    on_command_loss: str = "land"
    land_rate: float = 0.5  # m/s


@dataclass
class EndpointStats:
    frames: int = 0
    commands_applied: int = 0
    commands_refused: int = 0
    commands_stale: int = 0  # answered a frame older than the last one applied
    decode_errors: int = 0  # packets the codec dropped (CRC, signature)
    timeouts: int = 0  # times the motors were cut for want of a command
    latencies: deque = field(default_factory=window)  # s, sample → applied (mavhil/window.py)

    def latency_summary(self) -> tuple[float, float, float]:
        """(median, p99, max) loop latency in seconds; NaN before any command."""
        xs = sorted(self.latencies)
        if not xs:
            return (math.nan,) * 3
        return xs[len(xs) // 2], xs[min(len(xs) - 1, int(0.99 * len(xs)))], xs[-1]


@record
class Delivery:
    """Bytes the up channel delivers at plant time ``t``; ``frame_usec`` is the time_usec of a
    HIGHRES_IMU it carries for the first time (the lockstep clock waits for its answer)."""

    t: float
    data: bytes
    frame_usec: int | None


class PlantEndpoint:
    #: the streams the scheduler serves, and the message that anchors a frame (the lockstep
    #: clock waits for the answer to each new one); a protocol variant overrides both
    #: (sitl/px4hil.py: HIL_SENSOR)
    STREAMS: tuple[StreamSpec, ...] = STREAMS
    ANCHOR = "HIGHRES_IMU"
    #: (on-demand stream, the SensorFrame field whose new samples it sends)
    ON_DEMAND: tuple[tuple[str, str], ...] = tuple(zip(SENSOR_STREAMS, (
        "range", "gps", "battery", "rotor_speeds")))

    def __init__(self, plant: Plant, radio: Radio, codec: Codec,
                 config: EndpointConfig | None = None):
        self.plant, self.radio, self.codec = plant, radio, codec
        self.config = config or EndpointConfig()
        self.airframe = frame = plant.airframe
        self.n = frame.n_rotors
        streams = self.STREAMS if self.config.report_latency else tuple(
            s for s in self.STREAMS if s.name != "NAMED_VALUE_FLOAT")
        self.scheduler = FrameScheduler(streams, self.config.frame_rate,
                                        radio.up.config.bytes_per_s)
        self.fc = OnboardFlightController(frame)
        self.timesync = Timesync(period_s=None)
        self.stats = EndpointStats()
        self.frame_period = 1.0 / self.config.frame_rate
        self._mav = codec.mav
        self._scratch = Codec(0, 0)  # reads frames the channel corrupted, to find their IMU
        self._sizer = M.MAVLink(None)  # packs one-shots for their size (never sent)
        self._frame: SensorFrame | None = None
        self._latest: dict[str, object] = {}  # newest sample of each on-demand sensor stream
        self._frame_usec: dict[bytes, int] = {}
        self._seen_usec = -1
        self._last_command_t = 0.0
        self._last_applied_usec = -1
        self._newest_usec = -1  # the newest frame sampled: no setpoint can answer a later one
        self._motors_cut = False
        self._landing: LossLanding | None = None  # landing by itself (command loss)
        self.refused = Refusals()
        self.rejections = Rejections([("plant", codec.stats)])  # what the link refused
        self._armed = False

    # ------------------------------------------------------------ time

    @property
    def t(self) -> float:
        return self.plant.t

    def advance_to(self, t_end: float, stop_at_frame: bool = False) -> list[Delivery]:
        """Run physics to ``t_end``, applying down-link deliveries at their steps; returns what
        the up link delivered. With ``stop_at_frame`` it returns early, at the delivery of an
        unseen IMU frame (lockstep)."""
        plant, up = self.plant, self.radio.up
        out: list[Delivery] = []
        while True:
            # what is due at the current step's time first (a zero-latency frame is
            # delivered at the time it was sent, not one physics step later)
            self._deliver_down(plant.t)
            due = up.next_due()
            if due is not None and due <= plant.t + 1e-9:
                delivered = self.deliver_up(plant.t)
                out += delivered
                if stop_at_frame and any(d.frame_usec is not None for d in delivered):
                    break
            if plant.t >= t_end - 1e-9:
                break
            # step until the next event: the end, or a delivery due in either direction
            limit = t_end if due is None or due > t_end else due
            down_due = self.radio.down.next_due()
            if down_due is not None and down_due < limit:
                limit = down_due
            self._run_until(limit - 1e-9)
        return out

    def _run_until(self, limit: float) -> None:
        """Physics steps until ``plant.t ≥ limit``. The on-board flight controller needs every
        step; motor commands are held, so those steps run as one batch (the plant's fused loop),
        cut short where the command timeout could fire."""
        plant = self.plant
        while plant.t < limit:
            timing = self._armed and not self._motors_cut
            if timing:
                self._check_timeout()
            if self.fc.active:
                self._fly_by_wire()
                plant.step()
                continue
            stop = limit
            if timing:
                stop = min(stop, self._last_command_t + self.config.command_timeout_s)
            plant.advance(max(1, math.ceil((stop - plant.t) / plant.dt - 1e-6)) * plant.dt)

    def _fly_by_wire(self) -> None:
        p = self.plant
        y = p._y
        motors = self.fc.update((y[6], y[7], y[8], y[9]), (y[10], y[11], y[12]),
                                p.battery.voltage)
        p.set_command(ActuatorCommand(motors, (), self._armed))

    # ------------------------------------------------------------ frames out

    def frame(self) -> SensorFrame:
        """Sample the sensors at a frame boundary and send this frame's messages up."""
        plant = self.plant
        truth = plant.truth()
        sensors = plant.sensors
        self._frame = sample = sensors.sample(truth) if sensors is not None else \
            ideal_frame(truth)
        self._newest_usec = wire.usec(sample.imu.t)
        self.stats.frames += 1
        if self._landing is not None:
            self._land_step(truth)
        for name, attr in self.ON_DEMAND:
            value = getattr(sample, attr)
            if value is not None:  # a new sample: newest wins if the last one still waits
                self._latest[name] = value
                self.scheduler.offer(name)
        packets = self.scheduler.plan(plant.t, self._encode)
        if packets:
            blob = b"".join(p for _, p in packets)
            if any(name == self.ANCHOR for name, _ in packets):
                self._frame_usec[blob] = wire.usec(sample.imu.t)
            self.radio.up.send(blob, plant.t)
        return sample

    def _encode(self, name: str) -> bytes:
        f, mav, enc = self._frame, self._mav, self.codec.encode
        if name == "HIGHRES_IMU":
            return enc(wire.highres_imu(mav, f.imu, f.baro))
        if name == "ATTITUDE_QUATERNION":
            return enc(wire.attitude_quaternion(mav, f.attitude)) if f.attitude else b""
        latest = self._latest
        if name == "DISTANCE_SENSOR":
            return enc(wire.distance_sensor(mav, latest[name]))
        if name == "GPS_RAW_INT":
            return enc(wire.gps_raw_int(mav, latest[name], self.config.home))
        if name == "BATTERY_STATUS":
            return enc(wire.battery_status(mav, latest[name], self.airframe.battery.cells))
        if name == "RAW_RPM":
            return b"".join(enc(wire.raw_rpm(mav, i, w)) for i, w in enumerate(latest[name]))
        if name == "RADIO_STATUS":
            s = self.radio.status(self.plant.t)
            return enc(mav.radio_status_encode(s.rssi, s.remrssi, s.txbuf, s.noise, s.remnoise,
                                               s.rxerrors, s.fixed))
        if name == "HEARTBEAT":
            mode = wire.ARMED_FLAG if self._armed else 0
            return enc(mav.heartbeat_encode(MAV_TYPES[self.airframe.mav_type],
                                            M.MAV_AUTOPILOT_GENERIC, mode, 0, M.MAV_STATE_ACTIVE))
        if name == "NAMED_VALUE_FLOAT":
            lat = self.stats.latencies
            value = lat[-1] * 1e3 if lat else float("nan")
            return enc(mav.named_value_float_encode(wire.msec(self.plant.t), b"loop_ms", value))
        raise KeyError(name)

    def say(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT for the next frame."""
        self._push(self._mav.statustext_encode(severity, text[:50].encode()), priority=0)

    def _push(self, msg, priority: int) -> None:
        """Queue a one-shot message, encoded (numbered, signed) when it goes out, so its
        signing timestamp follows the frame's packets before it (sitl/scheduler.py)."""
        self.scheduler.push(self._size(msg), priority, encode=lambda: self.codec.encode(msg))

    def _size(self, msg) -> int:
        """The bytes ``msg`` takes on the link (packed on a scratch MAVLink; signed: + 13)."""
        signed = self.codec.signing is not None and self.codec.signing.sign_outgoing
        return len(msg.pack(self._sizer)) + (M.MAVLINK_SIGNATURE_BLOCK_LEN if signed else 0)

    def deliver_up(self, now: float) -> list[Delivery]:
        """What the up channel delivers by plant time ``now``, each with the frame it anchors:
        every delivery goes through here, so the table of frames sent keeps step (real time
        too: it took the channel's bytes directly, and the table grew by a frame a frame)."""
        return [Delivery(now, data, self._anchor(data)) for data in self.radio.up.receive(now)]

    def _anchor(self, data: bytes) -> int | None:
        usec = self._frame_usec.pop(data, None)
        if len(self._frame_usec) > 64:  # frames the radio lost: forget those already passed
            self._frame_usec = {k: v for k, v in self._frame_usec.items()
                                if v > self._seen_usec}
        if usec is None:  # corrupted or duplicated copy: does it still carry a new IMU?
            for msg in self._scratch.decode(data):
                if msg.get_type() == self.ANCHOR:
                    usec = msg.time_usec
                    break
        if usec is None or usec <= self._seen_usec:
            return None
        self._seen_usec = usec
        return usec

    def anchors_ahead(self, packets) -> list[int | None]:
        """What :meth:`_anchor` will return for each of ``packets`` if the up channel delivers
        them next, in this order; changes nothing. For a channel that does not corrupt (a
        copy the frame table does not know is then a duplicate, or a frame without an IMU:
        neither is a new anchor). The pipelined flight's lookahead uses it
        (testbed/pipeline.py)."""
        pending = dict(self._frame_usec)
        seen = self._seen_usec
        out: list[int | None] = []
        for data in packets:
            usec = pending.pop(data, None)
            if usec is not None and usec > seen:
                seen = usec
                out.append(usec)
            else:
                out.append(None)
        return out

    # ------------------------------------------------------------ setpoints in

    def receive(self, data: bytes, now: float) -> None:
        """Bytes from the companion, arriving at plant time ``now``, enter the down channel."""
        self.radio.down.send(bytes(data), now)

    def _deliver_down(self, now: float) -> None:
        due = self.radio.down.next_due()
        if due is None or due > now + 1e-9:
            return
        codec = self.codec
        for data in self.radio.down.receive(now):
            before = codec.stats.crc_errors + codec.stats.signature_errors
            for msg in codec.decode(data):
                self._handle(msg, now)
            self.stats.decode_errors += codec.stats.crc_errors + codec.stats.signature_errors \
                - before
        for text in self.rejections.poll(now):
            self.say(SEVERITY_WARNING, text)

    def _handle(self, msg, now: float) -> None:
        kind = msg.get_type()
        if kind == "HIL_ACTUATOR_CONTROLS":
            self._actuators(msg, now)
        elif kind == "SET_ATTITUDE_TARGET":
            self._attitude_target(msg, now)
        elif kind == "TIMESYNC":
            reply = self.timesync.handle(msg, int(now * 1e9))
            if reply is not None:
                self._push(reply, priority=1)

    def _actuators(self, msg, now: float) -> None:
        sp = wire.decode_actuator_controls(msg, self.n, self.airframe.tilting)
        bad = refusal(sp.motors, 0.0, 1.0, "motor") or refusal(sp.tilts, -1.0, 1.0, "tilt")
        if bad or not self._fresh(sp.usec, now):
            return self._refuse(bad, now) if bad else None
        if self._landing is not None and not sp.armed:
            return  # landing by itself: only an armed companion takes the vehicle back
        self._armed = sp.armed
        self.fc.set_target(None)
        self.plant.set_command(ActuatorCommand(sp.motors, sp.tilts, self._armed))
        self._applied(sp.usec, now)

    def _attitude_target(self, msg, now: float) -> None:
        """SET_ATTITUDE_TARGET: only the fields the type_mask does not ignore are checked and
        used; an ignored thrust keeps the previous target's (0 before any), as an autopilot
        holds its last throttle; ignored rates are 0 (no feed-forward)."""
        cmd = wire.decode_set_attitude_target(msg)
        bad = refusal(cmd.rates, -1e3, 1e3, "body rate")
        if not bad and cmd.q is not None:
            bad = refusal(cmd.q, -1.0 - 1e-3, 1.0 + 1e-3, "quaternion")
            if not bad and abs(math.sqrt(sum(c * c for c in cmd.q)) - 1.0) > 1e-3:
                bad = "attitude quaternion not unit"
        if cmd.thrust is None:
            previous = self.fc.target
            thrust = previous.thrust if previous is not None else 0.0
        else:
            thrust = cmd.thrust
            bad = bad or refusal((thrust,), 0.0, 1.0, "thrust")
        if bad or not self._fresh(cmd.usec, now):
            return self._refuse(bad, now) if bad else None
        self._armed = True
        self.fc.set_target(AttitudeTarget(cmd.q or (1.0, 0.0, 0.0, 0.0), cmd.rates, thrust,
                                          cmd.mask & ~IGNORE_THRUST))
        self._applied(cmd.usec, now)

    def _fresh(self, usec: int, now: float) -> bool:
        """A setpoint answers a frame sent: not one older than the last applied (stale,
        dropped), nor one not yet sampled (refused: adopted, one stamped an hour ahead would
        make every real setpoint after it stale)."""
        if usec > self._newest_usec:
            self._refuse(f"it answers a frame not sent ({(usec - self._newest_usec) * 1e-6:.0f}"
                         f" s ahead)", now)
            return False
        if usec < self._last_applied_usec:
            self.stats.commands_stale += 1
            return False
        return True

    def _applied(self, usec: int, now: float) -> None:
        self._last_applied_usec = usec
        self._last_command_t = now
        self.stats.commands_applied += 1
        if usec > 0 or self.stats.frames:
            self.stats.latencies.append(now - usec * 1e-6)
        if self._motors_cut:
            self._motors_cut = False
            self._landing = None
            self.say(SEVERITY_INFO, "Commands back: motors live")

    def _refuse(self, why: str, now: float) -> None:
        """Counted, and said once a second per reason with the count since (refusals.py)."""
        self.stats.commands_refused += 1
        text = self.refused.refuse(f"Setpoint refused: {why}", now)
        if text is not None:
            self.say(SEVERITY_WARNING, text)

    def _check_timeout(self) -> None:
        now = self.plant.t
        if (not self._motors_cut and self._armed
                and now - self._last_command_t > self.config.command_timeout_s):
            self._motors_cut = True
            self.stats.timeouts += 1
            truth = self.plant.truth()
            if self.config.on_command_loss == "land" and not truth.on_ground \
                    and not self.airframe.tilting:
                self._landing = LossLanding(self.airframe, truth, self.config.land_rate)
                self.fc.set_target(self._landing.target(truth))
                self.say(SEVERITY_CRITICAL, f"No setpoint for "
                                            f"{self.config.command_timeout_s:g} s: landing")
                return
            self._cut()
            self.say(SEVERITY_CRITICAL,
                     f"No setpoint for {self.config.command_timeout_s:g} s: motors cut")

    def _land_step(self, truth) -> None:
        """Once a frame while landing by itself: the descent's thrust, or on the ground the
        motors stopped."""
        if truth.on_ground:
            self._cut()
            self.say(SEVERITY_CRITICAL, "Landed by itself: motors cut")
        else:
            self.fc.set_target(self._landing.target(truth))

    def _cut(self) -> None:
        self._landing = None
        self._armed = False
        self.fc.set_target(None)
        self.plant.set_command(ActuatorCommand((0.0,) * self.n, (), False))


def refusal(values: tuple, lo: float, hi: float, what: str) -> str:
    """Why ``values`` may not be applied (NaN, infinite, outside [lo, hi]); "" when they may."""
    for i, v in enumerate(values):
        if not math.isfinite(v):
            return f"{what} {i} is {v}"
        if v < lo or v > hi:
            return f"{what} {i} = {v:.3g} outside [{lo:g}, {hi:g}]"
    return ""
