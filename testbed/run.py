"""Running a scenario: the plant, the companion and a scripted ground station, in lockstep.

The real pieces, wired as the programs wire them:

- the plant: ``sitl.plant.Plant`` (with the scenario's wind, disturbance pulses, motor gains,
  initial state and model errors: the plant's mass and inertia are scaled, the companion flies
  the nominal airframe), ``SensorSuite``, ``Radio`` and ``PlantEndpoint`` driven by
  ``sitl.server.SitlServer`` on its lockstep clock;
- the companion: ``companion.node.CompanionNode`` around a ``FlightStack`` and ``Supervisor``
  (for a tilting airframe a ``companion.trirotor.TriRotorStack``: the scenario's pose law,
  backstepping or the study's comparison PID, tracking its ``[trajectory]``);
- the ground station: :class:`ScriptedGcs`, a MAVLink 2 peer (sysid 255, component 190) that
  plays the scenario's timeline.

Two transports: **UDP** (loopback, ephemeral ports; the plant and the ground station in the
calling process, the companion in a child process driven step by step, the two overlapped by
the link's latencies: testbed/pipeline.py) and **in-process** (the
same links over socket-free memory transports, everything in the calling thread: the plant's
read of its link runs the companion on what it was sent). Both are deterministic under the seed
and give the same flight (tests/flights/test_flights.py), because:

- the companion's clock (``CompanionNode(wall=…)``) is plant time: the ground station sets it
  to ``t_k`` at each frame ``k`` before it talks, so every failsafe timer counts plant time and
  a lockstep flight never looks silent;
- the ground station acts at frame boundaries of plant time (its events fire at the first frame
  with ``t_k ≥ t``; MANUAL_CONTROL every ``gcs_period_frames`` frames, HEARTBEAT at 1 Hz), and
  the companion handles what it sent before the sensor data the plant delivers next, in both
  transports.

Truth is recorded from ``plant.truth()`` at every frame (exact floats: HIL_STATE_QUATERNION
rounds to float32 and millimetres), the companion's ATTITUDE_TARGET, STATUSTEXT, COMMAND_ACK
and HEARTBEAT modes as the ground station receives them.
"""

from __future__ import annotations

import math
import os
import socket
import sys
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from companion.assembly import CompanionSpec, build_node
from companion.modes import Mode
from companion.params import ParamError
from mavhil import wire
from mavhil.contract import CUSTOM_MODE, FORCE_DISARM, LATENCY_MS, LATENCY_SOURCE, LATENCY_SOURCES
from mavhil.errors import ConfigError
from mavhil.geometry import euler_to_quat
from mavhil.link import Codec, Link, LinkStats, Timesync, TlogWriter, open_link, parse_address
from mavhil.link.transport import Transport
from mavhil.link.wait import DEFAULT_SPIN_S
from sitl import assembly as sitl_assembly
from sitl.assembly import PlantRig, PlantSpec
from sitl.plant import InitialState
from sitl.radio import ChannelConfig
from sitl.server import SitlServer
from testbed.pipeline import ChildSpec, CompanionChild, Gate, PipelinedServer
from testbed.scenario import Scenario

__all__ = ["FlightLog", "FlightResult", "FlightError", "ScriptedGcs", "PlantRig", "build_plant",
           "run_scenario"]

M = wire.M
HEARTBEAT_STREAM = 0x4842  # the ground station's heartbeat jitter: its own seeded stream


class FlightError(RuntimeError):
    """A scripted flight could not run (a peer stopped answering, the companion process died)."""


# ---------------------------------------------------------------- records


@dataclass
class FlightLog:
    """Per frame (plant time t_k, s): truth and what the plant held; plus what the GCS saw."""

    t: list = field(default_factory=list)
    p_w: list = field(default_factory=list)
    v_w: list = field(default_factory=list)
    q_wb: list = field(default_factory=list)
    omega_b: list = field(default_factory=list)
    motors: list = field(default_factory=list)  # commands u_i the plant holds
    latency: list = field(default_factory=list)  # s, newest loop latency (NaN before any)
    on_ground: list = field(default_factory=list)
    targets: list = field(default_factory=list)  # (t, q_d, thrust 0..1) from ATTITUDE_TARGET
    texts: list = field(default_factory=list)  # (t, severity, text)
    acks: list = field(default_factory=list)  # (t, command, result)
    modes: list = field(default_factory=list)  # (t, custom_mode) when it changes
    fired: list = field(default_factory=list)  # (t, event name, action)
    stick: list = field(default_factory=list)  # per frame: the GCS's (x, y, z, r)
    attitude_cmd: list = field(default_factory=list)  # per frame: q_d streamed, or None
    # (t, s, source) the companion's loop latency and its source, NAMED_VALUE_FLOAT lat_ms and
    # NAMED_VALUE_INT lat_src (mavhil.contract.LATENCY_SOURCES) as the GCS receives them (2 Hz)
    latency_reports: list = field(default_factory=list)
    heartbeats: list = field(default_factory=list)  # t of each HEARTBEAT the GCS sent


@dataclass
class FlightResult:
    scenario: Scenario
    transport: str  # "udp" | "in-process"
    log: FlightLog
    wall_s: float
    frames: int
    latencies: list  # s, every applied setpoint's loop latency
    compute_us: list  # µs, companion per sensor frame
    up_lost: int
    down_lost: int
    lockstep_timeouts: int
    commands_refused: int
    commands_stale: int
    motor_cuts: int
    plant_events: list  # (t, kind, text)
    setpoints: int
    # s, per setpoint: plant time its bytes reached the plant − the sample time it answers
    # (real time only: the stack's own part of the loop, no radio, no 1 ms physics step)
    arrival_latencies: list = field(default_factory=list)
    answer_us: list = field(default_factory=list)  # µs, of compute_us: up to the setpoint

    @property
    def realtime_factor(self) -> float:
        return self.log.t[-1] / self.wall_s if self.wall_s > 0 and self.log.t else math.nan


# ---------------------------------------------------------------- the plant


def plant_spec(sc: Scenario) -> PlantSpec:
    """The scenario's plant (sitl/assembly.py): its [vehicle], [link], [wind], [[disturbance]]
    and [initial] tables; an airborne start in a mode holds the hover command until the first
    setpoint."""
    v, ini = sc.vehicle, sc.initial
    return PlantSpec(
        airframe=v.airframe, motor_tau=v.motor_tau, mass_scale=v.mass_scale,
        inertia_scale=v.inertia_scale, motor_gains=v.motor_gains, sensors=v.sensors,
        gps_walk=v.gps_walk, physics_rate=v.physics_rate, rate=sc.link.rate,
        up=ChannelConfig(**sc.link.up.channel_kwargs()),
        down=ChannelConfig(**sc.link.down.channel_kwargs()), wind=sc.wind,
        disturbances=sc.disturbances,
        initial=InitialState(p_w=ini.position, v_w=ini.velocity, q_wb=ini.q_wb,
                             omega_b=ini.rates),
        hold_hover=ini.mode is not None, command_timeout_s=v.command_timeout_s, seed=sc.seed,
        report_latency=v.report_latency, on_command_loss=v.on_command_loss)


def build_plant(scenario: Scenario, codec: Codec, compiled: bool = True) -> PlantRig:
    """The scenario's plant rig, errors naming the scenario file; its flight loop compiled
    (sitl/jit.py, the same numbers: a scripted flight runs faster than real time, and its
    plant is built before the flight's clock starts)."""
    spec = replace(plant_spec(scenario), compiled=compiled)
    return sitl_assembly.build_plant(spec, codec, scenario.source_file)


# ---------------------------------------------------------------- in-process links


class MemoryTransport(Transport):
    """A socket-free transport, made in pairs (:meth:`pair`): ``write`` appends to the peer's
    inbox; ``read`` first runs ``pump`` (the in-process companion handling what it was sent),
    then takes the inbox."""

    kind = "memory"

    def __init__(self, name: str, pump=None):
        self.addr = name
        self.max_reads = 1 << 30
        self.last_source = None
        self.inbox: deque[bytes] = deque()
        self.peer: MemoryTransport | None = None
        self.pump = pump
        self._r, self._w = socket.socketpair()  # a descriptor for select (never readable)

    @classmethod
    def pair(cls, a: str, b: str, pump_a=None) -> tuple["MemoryTransport", "MemoryTransport"]:
        """Two transports, each the other's peer; ``pump_a`` runs before each read of ``a``."""
        ta, tb = cls(a, pump_a), cls(b)
        ta.peer, tb.peer = tb, ta
        return ta, tb

    def fileno(self) -> int:
        return self._r.fileno()

    def read(self) -> list[bytes]:
        if self.pump is not None:
            self.pump()
        out = list(self.inbox)
        self.inbox.clear()
        return out

    def write(self, buf) -> bool:
        self.peer.inbox.append(bytes(buf))
        return True

    def close(self) -> None:
        self._r.close()
        self._w.close()


def _memory_link(transport: MemoryTransport, sysid: int, compid: int, tlog: str | None) -> Link:
    writer = TlogWriter(tlog) if tlog else None
    stats = LinkStats(clock=time.monotonic, detailed=False)
    codec = Codec(sysid, compid, None, stats=stats, tlog=writer, datagrams=True)
    return Link(parse_address("udpin:127.0.0.1:0"), transport, codec,
                Timesync(period_s=None), clock=time.monotonic, tlog=writer,
                owns_tlog=writer is not None)


# ---------------------------------------------------------------- the ground station


class ScriptedGcs:
    """Plays the timeline at plant time. ``turn(t, k)`` once per frame: fire the events due,
    advance ramps, send MANUAL_CONTROL (every ``period_frames`` frames or when an event fired;
    HEARTBEAT at 1 Hz) and the attitude target being streamed, all in one datagram, then
    ``sync()``: the companion handles it before anything the plant sends next (in-process a
    direct call; over UDP a step of the driven child, testbed/pipeline.py).

    A stock ground station (the scenario's ``gcs.sticks = false``) sends no MANUAL_CONTROL,
    and its HEARTBEAT goes at the first frame it is due, whatever the period; with
    ``gcs.heartbeat_jitter_ms`` each interval is 1 s plus a draw from U(0, jitter), from a
    generator seeded by the scenario's seed."""

    def __init__(self, scenario: Scenario, link: Link, sync, log: FlightLog,
                 period_frames: int = 2):
        self.scenario, self.link, self.sync, self.log = scenario, link, sync, log
        self.period = period_frames
        self.events = list(scenario.timeline)
        self.next_event = 0
        self.stick = dict(zip("xyzr", scenario.initial.pilot))
        self.ramps: dict[str, tuple[float, float, float, float]] = {}
        self.attitude: tuple | None = None  # (q_d, thrust or None)
        self.alive = True
        self._last_hb = -math.inf
        self._sticks = scenario.gcs.sticks
        self._jitter_s = scenario.gcs.heartbeat_jitter_ms * 1e-3
        self._rng = np.random.default_rng([scenario.seed, HEARTBEAT_STREAM]) \
            if self._jitter_s > 0.0 else None
        self._hb_interval = self._next_interval()
        self._mode = None
        self._lat_ms = math.nan  # the last lat_ms, paired with the lat_src after it

    def turn(self, t: float, k: int) -> None:
        mav = self.link.mav
        msgs = []
        if k == 0:
            for name, value in self.scenario.companion.params:
                msgs.append(mav.param_set_encode(1, 1, name.encode(), value,
                                                 M.MAV_PARAM_TYPE_REAL32))
        fired = False
        while self.next_event < len(self.events) and self.events[self.next_event].t <= t + 1e-9:
            ev = self.events[self.next_event]
            self.next_event += 1
            msgs.extend(self._fire(ev, t))
            self.log.fired.append((t, ev.name, ev.action))
            fired = True
        for axis, (t0, v0, t1, v1) in list(self.ramps.items()):
            s = 1.0 if t >= t1 else (t - t0) / (t1 - t0)
            self.stick[axis] = v0 + s * (v1 - v0)
            if s >= 1.0:
                del self.ramps[axis]
        talk = fired or k % self.period == 0
        self.log.stick.append((self.stick["x"], self.stick["y"], self.stick["z"], self.stick["r"]))
        self.log.attitude_cmd.append(self.attitude[0] if self.attitude is not None else None)
        if self.alive and (talk or not self._sticks):
            if t - self._last_hb >= self._hb_interval - 1e-9:
                self._last_hb = t
                self._hb_interval = self._next_interval()
                self.log.heartbeats.append(t)
                msgs.append(mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                 M.MAV_STATE_ACTIVE))
        if self.alive and talk and self._sticks:
            s = self.stick
            msgs.append(wire.manual_control(mav, s["x"], s["y"], s["z"], s["r"]))
        if self.alive and talk and self.attitude is not None:
            q, thrust = self.attitude
            msgs.append(wire.set_attitude_target(mav, wire.usec(t), q, None, thrust))
        if msgs:
            self.link.send_many(msgs)
        self.sync()

    def _next_interval(self) -> float:
        """The time from this HEARTBEAT to the next: 1 s, plus the jitter's draw."""
        return 1.0 + (self._rng.uniform(0.0, self._jitter_s) if self._rng is not None else 0.0)

    def _fire(self, ev, t: float) -> list:
        mav = self.link.mav

        def command(cmd: int, *p: float):
            p = list(p) + [0.0] * (7 - len(p))
            return [mav.command_long_encode(1, 1, cmd, 0, *p)]

        a = ev.action
        if a == "arm":
            return command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        if a == "disarm":
            return command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
        if a == "kill":
            return command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE_DISARM)
        if a == "takeoff":
            self.stick["z"] = 0.5  # the stick centred: hold once TAKEOFF hands over
            return command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                           ev.altitude)
        if a == "land":
            return command(M.MAV_CMD_NAV_LAND)
        if a == "mode" and ev.mode == "DISARMED":
            return command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
        if a == "mode":
            return command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                           CUSTOM_MODE[Mode[ev.mode]])
        if a == "pilot":
            for axis, value in ev.stick:
                self.stick[axis] = value
                self.ramps.pop(axis, None)
        elif a == "ramp":
            for axis, value in ev.stick:
                self.ramps[axis] = (t, self.stick[axis], t + ev.duration, value)
        elif a == "attitude":
            r, p, y = (math.radians(x) for x in ev.attitude_deg)
            self.attitude = (tuple(euler_to_quat(r, p, y)), ev.thrust)
        elif a == "release":
            self.attitude = None
        elif a == "gcs":
            self.alive = ev.alive
        return []

    def record(self, msgs, t: float) -> int:
        """Keep what the log wants; returns the number of PARAM_VALUE among them."""
        n = 0
        log = self.log
        for m in msgs:
            kind = m.get_type()
            if kind == "PARAM_VALUE":
                n += 1
            elif kind == "ATTITUDE_TARGET":
                log.targets.append((m.time_boot_ms * 1e-3, tuple(m.q), m.thrust))
            elif kind == "STATUSTEXT":
                log.texts.append((t, m.severity, m.text))
            elif kind == "COMMAND_ACK":
                log.acks.append((t, m.command, m.result))
            elif kind == "HEARTBEAT" and m.custom_mode != self._mode:
                self._mode = m.custom_mode
                log.modes.append((t, m.custom_mode))
            elif kind == "NAMED_VALUE_FLOAT" and m.name.rstrip("\0") == LATENCY_MS:
                self._lat_ms = m.value
            elif kind == "NAMED_VALUE_INT" and m.name.rstrip("\0") == LATENCY_SOURCE:
                n = len(LATENCY_SOURCES)
                source = LATENCY_SOURCES[m.value] if 0 <= m.value < n else str(m.value)
                log.latency_reports.append((t, self._lat_ms * 1e-3, source))
        return n


# ---------------------------------------------------------------- running


class _Progress:
    """A one-line progress bar on stderr, shown once a flight has taken ``after_s`` of wall."""

    def __init__(self, name: str, duration: float, enabled: bool, after_s: float = 2.0):
        self.name, self.duration, self.enabled, self.after_s = name, duration, enabled, after_s
        self.start = time.monotonic()
        self.shown = False

    def update(self, t: float) -> None:
        wall = time.monotonic() - self.start
        if not self.enabled or wall < self.after_s:
            return
        self.shown = True
        n = 30
        done = int(n * min(1.0, t / self.duration))
        sys.stderr.write(f"\rfly {self.name} [{'#' * done}{'.' * (n - done)}] "
                         f"{t:6.1f}/{self.duration:.1f} s  {t / wall:5.1f}× real time")
        sys.stderr.flush()

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()


def run_scenario(scenario: Scenario, *, in_process: bool = False, tlog_dir: str | None = None,
                 progress: bool = False, gcs_period_frames: int = 2,
                 clock: str = "lockstep", spin_s: float = DEFAULT_SPIN_S) -> FlightResult:
    """Fly the scenario once; every socket and process it opens is closed (ended) before it
    returns, also when it fails.

    Over UDP the companion runs in a child process. In lockstep (the default) the child is
    driven step by step, told each frame as soon as its delivery is certain, while the plant
    runs on until a setpoint could be due (testbed/pipeline.py): the same flight as
    in-process, on two cores.
    ``clock="realtime"`` (UDP only; for measuring the stack's own latency in real time, e.g.
    bench/closed_loop.py) paces the plant by the wall clock instead, and the child serves its
    sockets as ``mavhil companion`` does, on its own monotonic clock: not deterministic;
    ``spin_s`` is then both sides' polling window (``mavhil sitl/companion --spin-ms``)."""
    if clock not in ("lockstep", "realtime"):
        raise ValueError(f"clock must be lockstep or realtime, got {clock!r}")
    if clock == "realtime" and in_process:
        raise ValueError("an in-process flight runs in lockstep only")
    closers: list = []
    try:
        return _run(scenario, in_process, tlog_dir, progress, gcs_period_frames, closers, clock,
                    spin_s)
    finally:
        for c in reversed(closers):
            try:
                c()
            except Exception:  # closing must not hide the flight's own error
                pass


def companion_spec(sc: Scenario, mag_w) -> CompanionSpec:
    """The scenario's companion (companion/assembly.py): its [companion] table on the nominal
    airframe, with the plant's Earth field ``mag_w`` (T, NED) for its heading."""
    c = sc.companion
    return CompanionSpec(airframe=sc.vehicle.airframe, motor_tau=sc.vehicle.motor_tau,
                         controller=c.controller, estimator=c.estimator, output=c.output,
                         delay_compensation=c.delay_compensation,
                         motor_gain_estimation=c.motor_gain_estimation,
                         mag_w=tuple(mag_w), mode=sc.initial.mode, trajectory=sc.trajectory)


class _Recorder:
    """The per-frame turn of a scripted flight (SitlServer's ``on_frame``): record the truth,
    set the companion's clock to plant time, play the ground station's turn."""

    def __init__(self, sc: Scenario, rig: PlantRig, gcs: ScriptedGcs, clock: list,
                 progress: bool):
        self.plant, self.gcs, self.log, self.clock = rig.plant, gcs, gcs.log, clock
        self.latencies = rig.endpoint.stats.latencies
        self.bar = _Progress(sc.name, sc.duration_s, progress)
        self.k = 0

    def __call__(self) -> None:
        tr, log, latencies = self.plant.truth(), self.log, self.latencies
        log.t.append(tr.t)
        log.p_w.append(tr.p_w)
        log.v_w.append(tr.v_w)
        log.q_wb.append(tr.q_wb)
        log.omega_b.append(tr.omega_b)
        log.motors.append(tuple(self.plant.command.motors))
        log.latency.append(latencies[-1] if latencies else math.nan)
        log.on_ground.append(tr.on_ground)
        k = self.k
        self.k = k + 1
        self.clock[0] = tr.t
        self.gcs.turn(tr.t, k)
        if k % 50 == 0:
            self.bar.update(tr.t)


def _run(sc: Scenario, in_process: bool, tlog_dir, progress: bool, period: int,
         closers: list, clock_kind: str = "lockstep", spin_s: float = 0.0) -> FlightResult:
    def tlog(role: str) -> str | None:
        if not tlog_dir:
            return None
        Path(tlog_dir).mkdir(parents=True, exist_ok=True)
        return os.path.join(tlog_dir, f"{sc.name}.{role}.tlog")

    def keep(link):
        closers.append(link.close)
        return link

    config = sitl_assembly.sensor_config(sc.vehicle.sensors, sc.vehicle.gps_walk)
    spec = companion_spec(sc, config.mag.earth_field())
    spin_s = spin_s if clock_kind == "realtime" else 0.0  # lockstep waits on its own terms
    clock = [0.0]  # the companion's wall clock: plant time, set by the GCS each frame
    child = None
    if in_process:
        # the plant's read of its link runs the companion on what it was sent
        plant_side, vehicle_side = MemoryTransport.pair("plant", "companion-vehicle",
                                                        pump_a=lambda: node.service())
        gcs_side, node_side = MemoryTransport.pair("gcs", "companion-gcs")
        plant_link, node_vehicle, node_gcs, gcs_link = (
            keep(_memory_link(transport, sysid, compid, tlog(transport.addr)))
            for transport, sysid, compid in ((plant_side, 1, 1), (vehicle_side, 1, 191),
                                             (node_side, 1, 1), (gcs_side, 255, 190)))
        node = build_node(spec, node_vehicle, node_gcs, wall=lambda: clock[0],
                          source=sc.source_file)
        _check_params(sc, node)
    else:
        node = build_node(spec, None, None, source=sc.source_file)  # names the parameters
        _check_params(sc, node)  # before the child starts
        tlogs = {role: path for role in ("vehicle", "gcs")
                 if (path := tlog(f"companion-{role}")) is not None}
        child = CompanionChild(ChildSpec(spec, tlogs, spin_s), FlightError,
                               driven=clock_kind == "lockstep")
        closers.append(child.close)
        ports = child.ports
        gated = Gate if clock_kind == "lockstep" else None  # the pipeline counts datagrams
        plant_link = keep(open_link(f"udpout:127.0.0.1:{ports['vehicle']}",
                                    source_system=1, source_component=1, tlog=tlog("plant"),
                                    timesync_period_s=None, stats=False, wrap=gated))
        gcs_link = keep(open_link(f"udpout:127.0.0.1:{ports['gcs']}",
                                  source_system=255, source_component=190, tlog=tlog("gcs"),
                                  timesync_period_s=None, stats=False, wrap=gated))
    rig = build_plant(sc, plant_link.codec)
    log = FlightLog()
    gcs = ScriptedGcs(sc, gcs_link, lambda: sync(), log, period)
    recorder = _Recorder(sc, rig, gcs, clock, progress)
    server_kw = dict(clock=clock_kind, lockstep_timeout_s=0.0, duration_s=sc.duration_s,
                     record_arrivals=clock_kind == "realtime", spin_s=spin_s, on_frame=recorder)
    if in_process:
        server = SitlServer(rig.endpoint, plant_link, **server_kw)

        def sync() -> None:
            node.service()
            gcs.record(gcs_link.recv(), clock[0])
    elif clock_kind == "realtime":
        server = SitlServer(rig.endpoint, plant_link, **server_kw)

        # not deterministic anyway: the ground station does not wait for the companion (a
        # wait would hold the plant's read of the setpoint, and so the measured latency)
        def sync() -> None:
            if not child.alive():
                raise FlightError("the companion process stopped")
            gcs.record(gcs_link.recv(), clock[0])
    else:
        def record_gcs(chunks: list, t: float) -> None:
            decode = gcs_link.codec.decode
            gcs.record([m for data in chunks for m in decode(data)], t)

        server = PipelinedServer(rig.endpoint, plant_link, child=child,
                                 vehicle_gate=plant_link.transport, gcs_gate=gcs_link.transport,
                                 companion_clock=lambda: clock[0], record_gcs=record_gcs,
                                 **server_kw)

        def sync() -> None:
            server.gcs_step()

    started = time.monotonic()
    try:
        server.run()
    finally:
        recorder.bar.close()
    wall = time.monotonic() - started
    if child is not None:
        final = child.finish()
        node.stats.compute_us.extend(final["compute_us"])
        node.stats.answer_us.extend(final["answer_us"])
        node.stats.setpoints = final["setpoints"]
    return _result(sc, in_process, log, wall, rig, server, node)


def _check_params(sc: Scenario, node) -> None:
    """Every ``[companion.params]`` value a parameter of this companion, within its range
    (companion/params.py), before anything flies; ConfigError naming the key."""
    known = set(node.params.names())
    for name, value in sc.companion.params:
        if name not in known:
            raise ConfigError(sc.source_file, f"companion.params.{name}",
                              f"unknown parameter (known: {', '.join(sorted(known))})")
        try:
            node.params.check(name, value)
        except ParamError as exc:
            raise ConfigError(sc.source_file, f"companion.params.{name}",
                              f"{value!r} {exc.problem}") from None


def _result(sc: Scenario, in_process: bool, log: FlightLog, wall: float, rig: PlantRig,
            server, node) -> FlightResult:
    ep = rig.endpoint
    up, down = rig.radio.up.stats, rig.radio.down.stats
    samples = {}
    for usec, t_arrival in server.stats.arrivals:
        samples.setdefault(usec, t_arrival)  # the first setpoint answering each sample
    return FlightResult(
        scenario=sc, transport="in-process" if in_process else "udp", log=log, wall_s=wall,
        frames=server.stats.frames, latencies=list(ep.stats.latencies),
        compute_us=list(node.stats.compute_us), answer_us=list(node.stats.answer_us),
        up_lost=up.lost + up.dropped_overflow,
        down_lost=down.lost + down.dropped_overflow,
        lockstep_timeouts=server.stats.lockstep_timeouts,
        commands_refused=ep.stats.commands_refused, commands_stale=ep.stats.commands_stale,
        motor_cuts=ep.stats.timeouts, plant_events=list(rig.plant.events),
        setpoints=node.stats.setpoints,
        arrival_latencies=[t - usec * 1e-6 for usec, t in samples.items()])
