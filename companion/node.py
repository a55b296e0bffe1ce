"""The companion's node: the vehicle link and the GCS link tied to the flight stack.

Vehicle link (the companion is component 191, mavhil/contract.py): each HIGHRES_IMU closes a
sensor frame with the newest ATTITUDE_QUATERNION, DISTANCE_SENSOR, GPS_RAW_INT, BATTERY_STATUS
and RAW_RPM received since the last one; the stack computes, and one setpoint goes back at once
carrying that frame's ``time_usec`` — HIL_ACTUATOR_CONTROLS (``--output motors``) or
SET_ATTITUDE_TARGET (``--output attitude``), with a TIMESYNC request in its datagram when the
loop latency is being measured (companion/latency.py), then the frame's telemetry; the stack
finishes the
frame (the estimator's corrections, companion/estimators/deferred.py) at the end of the read
(:meth:`finish_frame`). The compute time of each frame is measured, whole (telemetry aside)
and up to its setpoint.

GCS link: companion/ground/; one `Link`, or a `LinkGroup` of several (``--gcs`` repeated):
every ground station gets the telemetry, and the commands of any are obeyed.

What the links refuse (a signed link's unsigned, replayed or forged packets, MAVLink 1 frames:
mavhil/link/signing.py) is counted in each link's statistics and said on the GCS links in a
STATUSTEXT, rate-limited (mavhil/link/rejections.py: "gcs: unsigned COMMAND_LONG refused");
``rejections.summary()`` is the exit summary's line, :meth:`link_signing` what the console is
told of each side's signing.

The node moves bytes and keeps time: modes, arming and failsafes are the supervisor's
(companion/modes.py), the per-frame work the stack's (companion/flight.py,
companion/trirotor.py), the parameters those two declare (companion/params.py).

Time: the companion's clock is the plant time of the newest sensor frame plus the wall time
since it arrived, so in lockstep the failsafes count plant time and in real time wall time.

Waiting (:meth:`poll`, real time): the next frame is due one frame interval after the last
one was there to read (the wait's return); within ``spin_s`` either side of that the node
polls its links instead of sleeping (mavhil/link/wait.py: a halted virtual CPU takes ~0.4 ms
to wake for a datagram).
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections import deque
from dataclasses import dataclass, field

from companion.pilot_command import PilotCommand
from companion.ground import GcsSide
from companion.latency import LinkLatency
from companion.vehicle_time import AHEAD, BACK, NEW, STALE, VehicleTime
from companion.modes import Mode, Supervisor, VehicleStatus
from companion.param_file import ParamFile
from companion.params import stack_params
from mavhil import wire
from mavhil.airframe import G as GRAVITY
from mavhil.contract import (AUTOPILOT_COMPID, LOOP_MS, MODE_NUMBERINGS, OUTPUTS, UNSIGNED,
                             VEHICLE_SYSID)
from mavhil.geometry import tilt_between
from mavhil.heap import frozen_heap
from mavhil.link import Link, Rejections
from mavhil.link.wait import wait_readable
from mavhil.measurements import BaroSample, BatterySample, GpsSample, RangeSample, SensorFrame
from mavhil.refusals import Refusals
from mavhil.window import window

__all__ = ["CompanionNode", "NodeStats"]

log = logging.getLogger(__name__)
VEHICLE = (VEHICLE_SYSID, AUTOPILOT_COMPID)  # who speaks on the vehicle link
OVERSPEED = 1.5  # × the motor's top speed: an ESC report above it is not a rotor's
#: a motor commanded above idle is still spinning up, and may read stopped, for the loop
#: latency plus SPIN_UP_TAUS of its lag plus SPIN_UP_MARGIN_S (an ESC report's own age)
SPIN_UP_TAUS, SPIN_UP_MARGIN_S = 3.0, 0.1
BATTERY_STALE_S = 3.0  # s without a battery report (sent at 2 Hz): the reading is lost
INT32_MAX = 2**31 - 1  # NAMED_VALUE_INT's value


@dataclass
class NodeStats:
    frames: int = 0
    setpoints: int = 0
    stale_frames: int = 0
    compute_us: deque = field(default_factory=window)  # µs, a frame's work (window.py)
    answer_us: deque = field(default_factory=window)  # µs, of which before its setpoint
    refused_gcs: int = 0
    not_for_us: int = 0  # GCS messages for another system; vehicle messages from another

    def compute_summary(self) -> tuple[float, float]:
        xs = sorted(self.compute_us)
        if not xs:
            return math.nan, math.nan
        return xs[len(xs) // 2], xs[min(len(xs) - 1, int(0.99 * len(xs)))]


class CompanionNode:
    def __init__(self, vehicle: Link, gcs: Link | None, stack, supervisor: Supervisor | None = None,
                 *, output: str = "motors", params_path: str | None = None, wall=time.monotonic,
                 spin_s: float = 0.0, mode_numbers: str = "arducopter"):
        if output not in OUTPUTS:
            raise ValueError(f"output must be motors or attitude, got {output!r}")
        if mode_numbers not in MODE_NUMBERINGS:
            raise ValueError(f"mode_numbers must be one of {MODE_NUMBERINGS}, got {mode_numbers!r}")
        self.mode_numbers = mode_numbers  # the custom_mode numbers the GCS links speak
        self.vehicle, self.gcs, self.stack = vehicle, gcs, stack
        self.supervisor = supervisor or Supervisor()
        self.output = output
        self.wall = wall
        self.spin_s = spin_s
        self.stats = NodeStats()
        self.latency = LinkLatency(vehicle)  # the loop latency's sources (companion/latency.py)
        self.params = stack_params(stack, self.supervisor)
        self.params.add_dataclass(self.latency.param_prefix, lambda: self.latency.config,
                                  self.latency.configure)
        self.params_path = params_path
        # a bad file is reported and the last good one loaded (companion/param_file.py)
        self.param_file = ParamFile(params_path) if params_path else None
        problems = self.param_file.load(self.params) if self.param_file else []
        self.ground = GcsSide(gcs, self) if gcs is not None else None
        self._report_param_file(problems)
        self.last_output = None  # the stack's FrameOutput of the newest frame
        self._commanded_since: dict[int, float] = {}  # motor → plant time, above idle since
        self._latest: dict[str, object] = {}  # what arrived since the last frame
        self._newest: dict[str, object] = {}  # the newest of each kind, in whichever frame
        self._frame_in: SensorFrame | None = None
        self.vehicle_time = VehicleTime()  # is a frame's sample time plausible?
        self.refused = Refusals()  # vehicle inputs refused, by reason
        self.rejections = Rejections([(name, link.stats) for name, link in self.links()])
        self._last_usec = -1
        self._takeovers = 0  # the vehicle link's peer takeovers seen
        self._plant_t = 0.0
        self._plant_wall = wall()
        self._last_sensor: float | None = None
        self._battery_v: float | None = None
        self._battery_at: float | None = None  # wall time of the newest battery report
        self._last_frame_t: float | None = None
        self._frame_interval: float | None = None  # s, between the last two sensor frames
        self._frame_wall = 0.0  # wall time the last sensor frame was found readable
        self._woke: float | None = None  # wall time poll's wait returned (during service)
        self._unfinished_us: float | None = None  # µs of a frame whose finish_frame is due

    def links(self) -> list[tuple[str, Link]]:
        """The links by name: "vehicle", then "gcs", "gcs2" … (those there are)."""
        out = [("vehicle", self.vehicle)] if self.vehicle is not None else []
        gcs = () if self.gcs is None else getattr(self.gcs, "links", (self.gcs,))
        out += [("gcs" if k == 1 else f"gcs{k}", link) for k, link in enumerate(gcs, start=1)]
        return out

    def link_signing(self) -> tuple[int, int]:
        """(vehicle, GCS) signing, as the console is told (mavhil/contract.py
        ``SIGNING_VEHICLE``): −1 unsigned, else the packets its signing refused so far (over
        every GCS link)."""
        vehicle = [link for name, link in self.links() if name == "vehicle"]
        gcs = [link for name, link in self.links() if name != "vehicle"]
        return _signing_state(vehicle), _signing_state(gcs)

    @property
    def pilot(self):
        """The pilot's newest MANUAL_CONTROL (scaled), as the GCS side holds it."""
        return self.ground.pilot

    # the vehicle's newest reports, read by the GCS side's telemetry (each sample's ``t`` says
    # how old it is); None before the first

    @property
    def frame(self) -> SensorFrame | None:
        """The newest sensor frame (its IMU, and what else came with it)."""
        return self._frame_in

    @property
    def gps(self) -> GpsSample | None:
        return self._newest.get("gps")

    @property
    def battery(self) -> BatterySample | None:
        return self._newest.get("battery")

    @property
    def baro(self) -> BaroSample | None:
        return self._newest.get("baro")

    @property
    def rangefinder(self) -> RangeSample | None:
        return self._newest.get("range")

    # ------------------------------------------------------------ clock

    def now(self) -> float:
        return self._plant_t + (self.wall() - self._plant_wall)

    # ------------------------------------------------------------ loop

    def run(self, duration_s: float | None = None) -> NodeStats:
        end = None if duration_s is None else self.wall() + duration_s
        with frozen_heap():  # mavhil/heap.py: no full collection of the start-up heap mid-frame
            while end is None or self.wall() < end:
                self.poll(0.05)
        return self.stats

    def poll(self, timeout: float, also: tuple[int, ...] = ()) -> list[int]:
        """Wait up to ``timeout`` s for either link (or a descriptor of ``also``), then
        :meth:`service`; returns the descriptors of ``also`` that are readable."""
        links = [self.vehicle] + ([self.gcs] if self.gcs is not None else [])
        ready = wait_readable([fd for link in links for fd in link.filenos()] + list(also),
                              timeout, *self.spin_window())
        self._woke = self.wall()
        self.service()
        self._woke = None
        return [fd for fd in also if fd in ready]

    def spin_window(self) -> tuple[float | None, float | None]:
        """Wall times between which to poll rather than sleep: ``spin_s`` either side of when
        the next sensor frame is due (None, None: no frame yet, or no spinning)."""
        if not self.spin_s > 0.0 or self._frame_interval is None:
            return None, None
        due = self._frame_wall + self._frame_interval
        return due - self.spin_s, due + self.spin_s

    def service(self, finish: bool = True) -> None:
        """Handle what both links hold now, then the housekeeping: :meth:`poll` without the
        wait, for a caller that does its own waiting (a scripted flight, an in-process rig).
        Then :meth:`finish_frame`, unless ``finish`` is False (the caller does it later: a
        driven child reports what it sent first)."""
        self._vehicle_messages(self.vehicle.recv())
        if self.ground is not None:
            for msg in self.gcs.recv():
                self.ground.handle(msg)
        self._housekeeping()
        if finish:
            self.finish_frame()

    def finish_frame(self) -> None:
        """The last sensor frame's work that its setpoint and telemetry did not wait for (the
        stack's ``finish``: the estimator's corrections); its time counts in ``compute_us``."""
        if self._unfinished_us is None:
            return
        started = time.perf_counter()
        self.stack.finish()
        self.stats.compute_us.append(self._unfinished_us
                                     + (time.perf_counter() - started) * 1e6)
        self._unfinished_us = None

    def _vehicle_messages(self, msgs: list) -> None:
        """The plant sends each frame as one datagram, HIGHRES_IMU first: the messages after an
        IMU belong to its frame, so the frame closes at the next IMU or at the end of the read
        (closing it at the IMU itself put that frame's AHRS and ESC reports a frame late)."""
        takeovers = self.vehicle.stats.peer_takeovers
        if takeovers != self._takeovers:  # another sender took the udpin link over
            self._takeovers = takeovers
            self.vehicle_time.reset()  # its clock is its own
            peer = self.vehicle.peer_address
            self._new_vehicle("" if peer is None else f" at {peer[0]}:{peer[1]}")
        imu = None
        for msg in msgs:
            if (msg.get_srcSystem(), msg.get_srcComponent()) != VEHICLE:
                self.stats.not_for_us += 1  # another system's, or a stray sender's
                continue
            if msg.get_type() == "HIGHRES_IMU":
                if imu is not None:
                    self._sensor_frame(imu)
                imu = msg
            else:
                self._vehicle_message(msg)
        if imu is not None:
            self._sensor_frame(imu)

    def _housekeeping(self) -> None:
        self._battery_watch()
        self._link_notes()
        now = self.now()
        if self.ground is not None:
            self.ground.housekeeping(self.wall())
            for text in self.rejections.poll(self.wall()):
                self.ground.text(4, text)
            if self._param_notice and self.ground.last_heard is not None:
                self.ground.text(4, self._param_notice)
                self._param_notice = None
        self.supervisor.update(self.status(now))
        self._flush_notices()

    # ------------------------------------------------------------ vehicle side

    def _vehicle_message(self, msg) -> None:
        """A vehicle message other than the frame's IMU; one whose values may not be used is
        refused (counted, reported, the last good value kept)."""
        try:
            self._vehicle_value(msg)
        except wire.Refused as exc:
            self._refuse_vehicle(f"{msg.get_type()} refused: {exc}")

    def _vehicle_value(self, msg) -> None:
        kind = msg.get_type()
        if kind == "ATTITUDE_QUATERNION":
            self._latest["attitude"] = wire.decode_attitude_quaternion(msg)
        elif kind == "DISTANCE_SENSOR":
            self._latest["range"] = wire.decode_distance_sensor(msg)
        elif kind == "GPS_RAW_INT":
            self._latest["gps"] = wire.decode_gps_raw_int(msg, wire.Home())
        elif kind == "BATTERY_STATUS":
            bat = wire.decode_battery_status(msg, self._plant_t)
            self._check_pack(bat.voltage)
            self._latest["battery"] = bat
            self._battery_v, self._battery_at = bat.voltage, self.wall()
        elif kind == "RAW_RPM":
            rpm = self._latest.setdefault("rpm", [0.0] * self.stack.airframe.n_rotors)
            index, omega = wire.decode_raw_rpm(msg)
            if self._check_rotor_speed(index, omega) and 0 <= index < len(rpm):
                rpm[index] = omega
                self._latest["rpm_new"] = True
        elif kind == "NAMED_VALUE_FLOAT" and msg.name.rstrip("\0") == LOOP_MS:
            self.latency.report(msg.value * 1e-3, msg.time_boot_ms * 1e-3)
        elif kind == "STATUSTEXT" and self.ground is not None:
            # passed on as text (the console shows controls as their pictures); a severity
            # past DEBUG (7) is no MAV_SEVERITY, and read as the least severe
            self.ground.text(min(msg.severity, 7), msg.text)
        elif kind == "RADIO_STATUS" and self.ground is not None:
            self.ground.radio(msg)

    def _check_pack(self, volts: float) -> None:
        """Refused unless the pack could read this: between half its cells' empty voltage and
        a tenth above full (a corrupt report must not scale every motor command, nor land)."""
        spec = self.stack.airframe.battery
        lo, hi = 0.5 * spec.cells * spec.cell_empty_v, 1.1 * spec.cells * spec.cell_full_v
        if not lo <= volts <= hi:
            raise wire.Refused(f"{volts:.1f} V not a {spec.cells}S pack")

    def _check_rotor_speed(self, index: int, omega: float) -> bool:
        """True to use the report. Refused: a speed over OVERSPEED × the motor's top speed, or
        a motor that reads stopped (under half its idle speed) while it is commanded above
        idle: ESC telemetry that drops to 0 would otherwise teach the motor-gain estimator a
        dead motor, and the mixer would drive it to full throttle. False: it reads stopped
        within its spin-up after the commands went above idle (the loop latency and
        SPIN_UP_TAUS of its lag: a 650's rotors take half a second), as a real rotor does: not
        used, and no fault to report."""
        motor = self.stack.airframe.motor
        if omega > OVERSPEED * motor.omega_max:
            raise wire.Refused(f"{omega:.0f} rad/s is over {OVERSPEED * motor.omega_max:.0f}")
        out = self.last_output
        commanded = (out is not None and 0 <= index < len(out.commands)
                     and out.commands[index] > 0.05)
        if not (commanded and omega < 0.5 * max(motor.omega_min, 0.05 * motor.omega_max)):
            return True
        since = self._commanded_since.get(index)
        spin_up = self.stack.latency + SPIN_UP_TAUS * motor.tau + SPIN_UP_MARGIN_S
        if since is not None and self._plant_t - since <= spin_up:
            return False
        raise wire.Refused(f"motor {index + 1} reads stopped while commanded")

    def _note_commanded(self, t: float, commands) -> None:
        """Since when (plant time) each motor has been commanded above idle, for the spin-up
        of :meth:`_check_rotor_speed`."""
        since = self._commanded_since
        for i, u in enumerate(commands):
            if u > 0.05:
                since.setdefault(i, t)
            else:
                since.pop(i, None)

    def _battery_watch(self) -> None:
        """No battery report for BATTERY_STALE_S: fly without voltage compensation (the
        nominal voltage) and without the battery failsafe, and say so once."""
        at = self._battery_at
        if at is not None and self.wall() - at > BATTERY_STALE_S:
            self._battery_v = self._battery_at = None
            self.stack.battery_lost()
            if self.ground is not None:
                self.ground.text(4, "Battery reading lost: no voltage compensation")

    def _refuse_vehicle(self, reason: str) -> None:
        text = self.refused.refuse(reason, self.wall())
        if text is not None and self.ground is not None:
            self.ground.text(4, text)

    def _judge_time(self, msg) -> bool:
        """True to fly this frame: its sample time is plausible (companion/vehicle_time.py);
        a frame from a new vehicle (restarted, or back after long) starts the flight afresh."""
        verdict = self.vehicle_time.judge(msg.time_usec * 1e-6, self.wall())
        if verdict == STALE:
            self.stats.stale_frames += 1
            return False
        if verdict == AHEAD:
            ahead = msg.time_usec * 1e-6 - self.vehicle_time.t
            self._refuse_vehicle(f"Sensor frame refused: {ahead:.0f} s ahead")
            return False
        if verdict == BACK:  # a restart once the next frames confirm it
            self._refuse_vehicle("Sensor frame refused: its time went back")
            return False
        if verdict == NEW:
            self._new_vehicle("")
        return True

    def _new_vehicle(self, where: str) -> None:
        """The vehicle restarted (its clock went back), was gone long, or another took the
        link over (mavhil/link/peers.py): never resume a flight on it. Disarm, forget what was
        learned of the old one, wait to be armed again."""
        sup = self.supervisor
        if sup.armed:
            sup.disarm(force=True, why=f"New vehicle{where}: disarmed, arm again"[:50])
        elif self.ground is not None:
            self.ground.text(5, f"New vehicle{where}: starting afresh")
        self.stack.reset()
        self._latest.clear()
        self._newest.clear()  # the old vehicle's reports say nothing of this one
        self._commanded_since.clear()
        self._frame_in = None
        self._last_usec = -1
        self._last_frame_t = None

    def _sensor_frame(self, msg) -> None:
        self.finish_frame()  # an earlier frame of the same read
        started = time.perf_counter()
        try:
            imu, baro = wire.decode_highres_imu(msg)
        except wire.Refused as exc:  # before its time is judged: it must not set the clock
            self._refuse_vehicle(f"Sensor frame refused: {exc}")
            return
        if not self._judge_time(msg):
            return
        self._last_usec = msg.time_usec
        frame = self._frame(imu, baro)
        t = frame.t
        self._plant_t, self._plant_wall = t, self.wall()
        # when the frame was there to read: the wall time after the work of reading it (and
        # after any late wake-up) would move the next spin window later each frame
        self._frame_wall = self._woke if self._woke is not None else self._plant_wall
        self._last_sensor = t
        dt = 0.02 if self._last_frame_t is None else min(0.1, max(1e-3, t - self._last_frame_t))
        self._frame_interval = None if self._last_frame_t is None else dt
        self._last_frame_t = t
        sup = self.supervisor
        mode = sup.update(self.status(t))
        latency = self.latency.frame(t, mode != Mode.DISARMED)  # None: no source yet
        if latency is not None:
            self.stack.latency = latency
        out = self.last_output = self.stack.step(frame, mode, self._pilot_command(t), dt)
        if not sup.vehicle_failsafe:
            self._send_setpoint(msg.time_usec, out, mode)
        self._unfinished_us = (time.perf_counter() - started) * 1e6
        self.stats.answer_us.append(self._unfinished_us)
        self._keep_newest(frame)
        self._note_commanded(t, out.commands)
        # the setpoint did not wait for it: it flew this frame's mode (the hand-over counts
        # from the next frame, and the telemetry below tells it)
        if sup.mode == Mode.TAKEOFF:  # the only mode it acts in: no status built otherwise
            sup.takeoff_progress(out.estimate.altitude, self.stack.config.takeoff_altitude,
                                 self.status(t))
        self.stats.frames += 1
        if self.ground is not None:
            compute = self.stats.compute_us
            self.ground.telemetry(self.stats.frames, out, compute[-1] if compute else 0.0,
                                  self._battery_v)

    def _frame(self, imu, baro) -> SensorFrame:
        """The sensor frame an IMU closes: the IMU and what else arrived since the last one."""
        latest = self._latest
        rpm = tuple(latest["rpm"]) if latest.pop("rpm_new", False) else None
        frame = SensorFrame(imu.t, imu, latest.pop("attitude", None), baro,
                            latest.pop("range", None), latest.pop("gps", None),
                            latest.pop("battery", None), rpm)
        self._frame_in = frame
        return frame

    def _keep_newest(self, frame: SensorFrame) -> None:
        """The newest sample of each kind, in whichever frame it came (the GCS side's): after
        the setpoint, as nothing before it reads them."""
        for kind, sample in (("baro", frame.baro), ("range", frame.range), ("gps", frame.gps),
                             ("battery", frame.battery)):
            if sample is not None:
                self._newest[kind] = sample

    def _pilot_command(self, now: float):
        if self.ground is None:
            return PilotCommand(z=0.5) if self.supervisor.gcs_failsafe else PilotCommand()
        return self.ground.pilot_command(now, self.supervisor.gcs_failsafe)

    def _send_setpoint(self, usec: int, out, mode: Mode) -> None:
        armed = mode != Mode.DISARMED
        if self.output == "motors" or not armed:
            msg = wire.actuator_controls(self.vehicle.mav, usec, out.commands, armed)
        else:
            t = out.target
            thrust = max(0.0, min(1.0, t.thrust / self.stack.airframe.max_thrust()))
            msg = wire.set_attitude_target(self.vehicle.mav, usec, t.q_d, t.omega_ff_b, thrust)
        self.vehicle.send_many([msg, *self.latency.probe(usec)])  # a TIMESYNC when due
        self.stats.setpoints += 1

    def cut_motors(self) -> None:
        """Disarmed: zero motor commands to the vehicle now, not at the next sensor frame (up
        to a frame later); it carries the newest frame's time_usec, so the plant applies it."""
        if self._last_usec < 0 or self.supervisor.vehicle_failsafe:
            return
        self.vehicle.send(wire.actuator_controls(self.vehicle.mav, self._last_usec, (), False))
        self.stats.setpoints += 1

    # ------------------------------------------------------------ shared

    def status(self, now: float) -> VehicleStatus:
        out = self.last_output
        est = out.estimate if out is not None else None
        converged = est is not None and est.health.converged
        ground = self.ground
        frame = self._frame_in
        f = frame.imu.accel_b if frame is not None else None
        # positional, in VehicleStatus's field order: this runs a few times a frame, once
        # before the setpoint
        return VehicleStatus(
            now, self._last_sensor,
            ground.last_heard if ground is not None else None,  # last_gcs
            converged, est is not None and est.p_w is not None,  # has_position
            self._battery_v,
            ground.pilot.z if ground is not None and ground.pilot.live else 0.0,  # throttle
            est is None or self.stack.landed(est),  # landed
            0.0 if out is None else tilt_between(est.q_wb, out.target.q_d),  # tilt_error
            GRAVITY if f is None or not (math.isfinite(f[0]) and math.isfinite(f[1])
                                         and math.isfinite(f[2]))
            else math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]))  # specific_force

    def _link_notes(self) -> None:
        """A link lost or back (a TCP peer, a serial device): on stderr and to the GCS."""
        for link in (self.vehicle, self.gcs):
            for note in link.take_notes() if link is not None else ():
                print(f"companion: {note}", file=sys.stderr)
                if self.ground is not None:
                    self.ground.text(4, note)

    def _report_param_file(self, problems: list[str]) -> None:
        """The start-up problems of the parameter file: each a log line now, and one
        STATUSTEXT once a ground station is heard (:meth:`_housekeeping`)."""
        self._param_notice = None
        if not problems:
            return
        for problem in problems:
            log.warning("companion: %s", problem)
        kept = self.param_file.loaded_from == self.param_file.backup
        self._param_notice = "Params file bad: " + ("last good copy loaded" if kept
                                                    else "defaults in force")

    def _flush_notices(self) -> None:
        for n in self.supervisor.take_notices() + self.latency.take_notices():
            if self.ground is not None:
                self.ground.text(n.severity, n.text)


def _signing_state(links: list) -> int:
    """−1 if none of ``links`` signs, else the packets their signing refused so far."""
    signed = [link for link in links if link.codec.signing is not None]
    if not signed:
        return UNSIGNED
    return min(sum(link.stats.signature_errors for link in signed), INT32_MAX)
