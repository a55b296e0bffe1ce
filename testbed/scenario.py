"""Scenario files: a scripted, deterministic flight described in TOML, read into dataclasses.

A scenario names the vehicle (airframe and deliberate model errors), the companion's estimator,
controller and output, the radio per direction, wind and disturbance pulses, the initial state,
a timeline of ground-station actions at plant times, the duration, the seed, and the criteria
the flight must meet. Every wrong key or value raises ``ConfigError(file, field, problem)``
with a dotted field path (``timeline[2].action``, ``link.up.loss``).

Layout (every table optional except ``duration_s``)::

    name = "pi4-recovery"          # default: the file's stem
    description = "…"
    source = "the lecture: …"      # where the criteria come from
    duration_s = 4.0               # plant time
    seed = 1

    [vehicle]                      # the plant; model errors apply to the plant only
    airframe = "quad-1250"         # the companion always flies the nominal airframe
    mass_scale = 1.0               # plant mass = scale · nominal
    inertia_scale = 1.0            # a number or [x, y, z]
    motor_gains = [1, 1, 1, 0.7]   # a_i, default the airframe's motor.gain
    motor_scale = [1, 1, 1, 0.7]   # or: a_i = scale_i · the airframe's motor.gain (a weak
                                   #   motor on any airframe); not with motor_gains
    sensors = "realistic"          # | "ideal"
    physics_rate = 1000.0          # Hz
    command_timeout_s = 0.5
    gps_walk = true                # false: GPS with white noise only (no slow random walk)
    motor_tau = 0.001              # s: replaces the airframe's motor time constant (the plant's
                                   #   and the companion's: an airframe variant, not a model error)
    report_latency = true          # false: the plant sends no loop_ms (a real vehicle does not);
                                   #   the companion measures the loop latency over the link
    on_command_loss = "land"       # | "cut": what the plant does with no setpoint

    [companion]
    estimator = "complementary"    # a companion/registry.py name, entry point or module:factory
                                   #   (tilting airframe: one with a position, default "nav")
    controller = "quaternion"      # likewise (tilting airframe: a pose law, "backstepping"
                                   #   | "pid", default "backstepping": companion/trirotor.py)
    output = "motors"              # | "attitude"
    delay_compensation = true
    motor_gain_estimation = true
    params = { ALT_V_UP = 3.0 }    # PARAM_SET from the ground station at t = 0

    [gcs]                          # the scripted ground station
    sticks = true                  # false: a stock ground station (QGC, MAVProxy, MAVSDK): it
                                   #   never sends MANUAL_CONTROL, only HEARTBEAT and the
                                   #   timeline's commands; no pilot or ramp events then
    heartbeat_jitter_ms = 0.0      # each HEARTBEAT interval is 1 s plus a seeded draw from
                                   #   U(0, this), sent at the first frame it is due (never early:
                                   #   MAVProxy re-arms its 1 Hz timer when it fires)

    [link]                         # both directions; [link.up] / [link.down] override
    rate = 50.0                    # radio frames per second
    latency_ms = 20.0              # also jitter_ms, loss, burst_ms, baud, corrupt

    [wind]
    kind = "none"                  # | "constant" (mean) | "gust" (mean, sigma, tau)
                                   # | "dryden" (mean, sigma, length, airspeed)
    [[disturbance]]                # rectangular pulses (sitl/environment.py Disturbance)
    start = 5.0; duration = 0.2; torque_b = [0.05, 0, 0]; force_b = [0, 0, 0]
    # or an upset: instead of torque_b, a torque doublet (+τ for the first half, −τ for the
    # second) that alone (no control, from rest) turns the body by upset_deg about the body
    # axis `axis` and leaves it there at rest, for the plant's inertia (nominal ·
    # inertia_scale): |τ| = 4 J_n θ / duration², J_n = nᵀ J n
    start = 1.5; duration = 0.1; upset_deg = 45.0; axis = [1, 0, 0]

    [trajectory]                   # the tilting tri-rotor's reference (companion/trajectory.py)
    kind = "ellipse"               # | "zigzag" | "attitude-hover"
    start_s = 2.0                  # plant time of τ = 0; before it the start pose is held
    period_s = 40.0                # 2π/ω, the study's ω = 0.05π rad/s (ellipse, attitude-hover)
    semi_axes = [0.5, 0.5]         # ellipse: m; altitude = 3.0, altitude_amplitude = 2.0 (m, up)
    # zigzag: points = [[north, east, up], …] (m), speed = 0.25 (m/s)
    # attitude-hover: position = [north, east, up] (m), amplitude = 0.08, yaw = 0.08 (rad)

    [initial]
    position = [0, 0, -10]         # m NED (z < 0: airborne); default: the trajectory's start
    velocity = [0, 0, 0]           # m/s NED
    attitude_deg = [0, 0, 0]       # roll, pitch, yaw (ZYX)
    tilt_deg = 45.0                # or: a tilt about tilt_axis (body/world horizontal)
    tilt_axis = [1, 1, 0]
    rates = [0, 0, 0]              # rad/s body
    mode = "ALT_HOLD"              # the companion starts armed in this mode (airborne starts)
    pilot = [0, 0, 0.5, 0]         # x, y, z, r at t = 0

    [[timeline]]                   # ground-station actions at plant time t
    t = 1.0
    action = "takeoff"             # arm | disarm | kill | takeoff | land | mode | pilot |
    altitude = 2.0                 #   ramp | attitude | release | gcs
    name = "climb"                 # names the segment that starts here

    [scoring]
    tilt_band_deg = 2.0            # settling band of the tilt error
    altitude_band = 0.02           # settling band of an altitude step, fraction of the step
    altitude_band_min_m = 0.05     # … but at least this
    attitude_band = 0.05           # settling band of a roll/pitch step, fraction of the step

    [[criteria]]
    metric = "recover.tilt.settling_time_s"   # SEGMENT.SIGNAL.METRIC or flight.METRIC
    max = 2.0                                  # and/or min = …, or equals = true|false
                                               # (names: testbed/metrics.py, checked on load)

A scenario with a ``takeoff`` in its timeline also has to take off: the score adds the
criterion ``flight.took_off = true`` (testbed/score.py), so a flight whose arming was refused
fails.

Timeline actions and their fields:

- ``arm``, ``disarm``, ``kill`` (force disarm 21196), ``land``;
- ``takeoff`` (``altitude`` m; arms if disarmed; sets the pilot's z to 0.5, the hold);
- ``mode`` (``mode`` = a companion/modes.py name, e.g. "ALT_HOLD");
- ``pilot`` (any of ``x``, ``y``, ``z``, ``r``: a step of the stick; the others kept);
- ``ramp`` (the same fields reached linearly over ``duration`` s);
- ``attitude`` (``roll_deg``, ``pitch_deg``, ``yaw_deg``, optional ``thrust`` 0..1: streamed as
  SET_ATTITUDE_TARGET until ``release`` or the next ``attitude``);
- ``release`` (stop streaming the attitude target);
- ``gcs`` (``alive`` = false: the ground station goes silent; true: it talks again).

A tilting airframe (the tri-rotor) is flown by ``companion.trirotor.TriRotorStack``: full pose
control with the backstepping law or the study's comparison PID, tracking the ``[trajectory]``
in POSITION mode (in any other mode it holds the pose where the mode began). The bundled
tri-rotor scenarios start armed in POSITION at the trajectory's start, so the stack tracks from
the first frame; the trajectory holds its start pose until ``start_s``, where a ``mode``
POSITION event (a no-op for the supervisor) names the tracking segment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterable

from companion import registry
from companion.trajectory import KINDS as TRAJECTORY_KINDS
from companion.trajectory import TrajectorySpec
from mavhil.airframe import Airframe, load_airframe
from mavhil.config import Table, load_toml, rule
from mavhil.contract import MODE_NAMES
from mavhil.errors import ConfigError
from mavhil.geometry import euler_to_quat
from sitl.environment import WIND_KINDS, Disturbance, WindSpec
from testbed.metrics import metric_problem
from testbed.overrides import apply_overrides

__all__ = ["Scenario", "VehicleSpec", "CompanionSpec", "GcsSpec", "LinkSpec", "ChannelSpec",
           "InitialSpec", "Event", "ScoringSpec", "Criterion", "load_scenario",
           "bundled_scenarios", "scenario_path", "parse_scenario", "with_companion",
           "TrajectorySpec", "ACTIONS", "MODES", "plant_inertia", "upset_torque",
           "scenario_table"]

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
ACTIONS = ("arm", "disarm", "kill", "takeoff", "land", "mode", "pilot", "ramp", "attitude",
           "release", "gcs")
MODES = tuple(MODE_NAMES.values())
MIN_TRAJECTORY_UP = 0.5  # m, the lowest a reference may go (clear of the ground)
CHANNEL_KEYS = ("latency_ms", "jitter_ms", "loss", "burst_ms", "baud", "corrupt")
SENSOR_MODELS = ("realistic", "ideal")


# ---------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class VehicleSpec:
    airframe: str = "quad-1250"
    mass_scale: float = rule(1.0, gt=0.0)
    inertia_scale: tuple[float, float, float] = rule((1.0, 1.0, 1.0), gt=0.0, scalar=True)
    motor_gains: tuple[float, ...] | None = rule(None, gt=0.0)
    # a_i relative to the airframe's motor.gain; resolved into motor_gains when read
    motor_scale: tuple[float, ...] | None = rule(None, gt=0.0)
    sensors: str = rule("realistic", choices=SENSOR_MODELS)
    physics_rate: float = rule(1000.0, gt=0.0, unit="Hz")
    command_timeout_s: float = rule(0.5, gt=0.0, unit="s")
    gps_walk: bool = True  # False: the GPS position error is white noise only
    # s, replaces the airframe's motor time constant (both sides)
    motor_tau: float | None = rule(None, gt=0.0, unit="s")
    report_latency: bool = True  # False: no NAMED_VALUE_FLOAT loop_ms from the plant
    on_command_loss: str = rule("land", choices=("land", "cut"))  # sitl/command_loss.py

    def nominal_airframe(self) -> Airframe:
        """The airframe both plant and companion are built from (before model errors)."""
        return load_airframe(self.airframe, self.motor_tau)


@dataclass(frozen=True)
class CompanionSpec:
    estimator: str = "complementary"
    controller: str = "quaternion"
    output: str = "motors"
    delay_compensation: bool = True
    motor_gain_estimation: bool = True
    params: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class GcsSpec:
    """The scripted ground station: with the pilot's sticks (MANUAL_CONTROL), or a stock one
    that sends only HEARTBEAT and commands; its heartbeat intervals (1 s + jitter)."""

    sticks: bool = True
    heartbeat_jitter_ms: float = rule(0.0, lo=0.0, hi=500.0, unit="ms")


@dataclass(frozen=True)
class ChannelSpec:
    """One direction of the radio, in the units of the TOML (ms, probabilities, baud)."""

    latency_ms: float = rule(0.0, ge=0.0, unit="ms")
    jitter_ms: float = rule(0.0, ge=0.0, unit="ms")
    loss: float = rule(0.0, lo=0.0, hi=1.0)
    burst_ms: float = rule(0.0, ge=0.0, unit="ms")
    baud: int = rule(0, ge=0)  # 0 = unlimited
    corrupt: float = rule(0.0, lo=0.0, hi=1.0)

    def channel_kwargs(self) -> dict:
        """Keyword arguments of sitl.radio.ChannelConfig (SI)."""
        return {"latency_s": self.latency_ms * 1e-3, "jitter_s": self.jitter_ms * 1e-3,
                "loss": self.loss, "burst_s": self.burst_ms * 1e-3,
                "baud": self.baud or None, "corrupt": self.corrupt}


@dataclass(frozen=True)
class LinkSpec:
    rate: float = 50.0
    up: ChannelSpec = ChannelSpec()
    down: ChannelSpec = ChannelSpec()


@dataclass(frozen=True)
class InitialSpec:
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    q_wb: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    rates: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mode: str | None = None  # the companion starts armed in this mode
    pilot: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    @property
    def airborne(self) -> bool:
        return self.position[2] < 0.0


@dataclass(frozen=True)
class Event:
    t: float
    action: str
    name: str
    altitude: float | None = None
    mode: str | None = None
    stick: tuple[tuple[str, float], ...] = ()  # pilot / ramp: (axis, value)
    duration: float = 0.0  # ramp
    attitude_deg: tuple[float, float, float] | None = None  # roll, pitch, yaw
    thrust: float | None = None
    alive: bool = True


@dataclass(frozen=True)
class ScoringSpec:
    tilt_band_deg: float = rule(2.0, gt=0.0)
    altitude_band: float = rule(0.02, gt=0.0)
    altitude_band_min_m: float = rule(0.05, ge=0.0)
    attitude_band: float = rule(0.05, gt=0.0)


@dataclass(frozen=True)
class Criterion:
    metric: str  # "SEGMENT.SIGNAL.METRIC" or "flight.METRIC"
    max: float | None = None
    min: float | None = None
    equals: bool | None = None

    def check(self, value) -> bool:
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return False
        if self.equals is not None:
            return bool(value) == self.equals
        ok = True
        if self.max is not None:
            ok = ok and value <= self.max
        if self.min is not None:
            ok = ok and value >= self.min
        return ok

    def describe(self) -> str:
        if self.equals is not None:
            return f"= {str(self.equals).lower()}"
        parts = []
        if self.min is not None:
            parts.append(f"≥ {self.min:g}")
        if self.max is not None:
            parts.append(f"≤ {self.max:g}")
        return " and ".join(parts)


@dataclass(frozen=True)
class Scenario:
    name: str
    source_file: str
    duration_s: float
    seed: int = 0
    description: str = ""
    source: str = ""
    vehicle: VehicleSpec = VehicleSpec()
    companion: CompanionSpec = CompanionSpec()
    gcs: GcsSpec = GcsSpec()
    link: LinkSpec = LinkSpec()
    wind: WindSpec = WindSpec()
    disturbances: tuple[Disturbance, ...] = ()
    initial: InitialSpec = InitialSpec()
    timeline: tuple[Event, ...] = ()
    scoring: ScoringSpec = ScoringSpec()
    criteria: tuple[Criterion, ...] = ()
    trajectory: TrajectorySpec | None = None  # the tilting tri-rotor's reference


# ---------------------------------------------------------------- reading


def _euler_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    return tuple(euler_to_quat(roll, pitch, yaw))


def _vehicle(r: Table) -> VehicleSpec:
    """``[vehicle]``; the airframe must load and ``motor_gains`` has one gain per rotor."""
    spec = r.read(VehicleSpec)
    try:
        frame = load_airframe(spec.airframe)
    except ConfigError as exc:
        raise r.error("airframe", str(exc)) from None
    except (FileNotFoundError, KeyError, ValueError) as exc:
        raise r.error("airframe", f"cannot load {spec.airframe!r}: {exc}") from None
    for key in ("motor_gains", "motor_scale"):
        gains = getattr(spec, key)
        if gains is not None and len(gains) != frame.n_rotors:
            raise r.error(key, f"needs {frame.n_rotors} gains for {spec.airframe}, got "
                               f"{len(gains)}")
    if spec.motor_scale is not None:
        if spec.motor_gains is not None:
            raise r.error("motor_scale", "give motor_gains or motor_scale, not both")
        spec = replace(spec, motor_gains=tuple(frame.motor.gain * s for s in spec.motor_scale))
    return spec


def plant_inertia(vehicle: VehicleSpec) -> tuple[float, float, float]:
    """The plant's principal inertia (kg·m², body axes): the airframe's · inertia_scale."""
    nominal = vehicle.nominal_airframe().inertia
    return tuple(j * s for j, s in zip(nominal, vehicle.inertia_scale))


def upset_torque(upset_deg: float, axis, duration: float, inertia) -> tuple[float, float, float]:
    """The body torque τ (N·m, FRD) of an upset doublet, +τ for ``duration``/2 then −τ for as
    long, that alone turns a body at rest by ``upset_deg`` about the body ``axis`` and leaves
    it at rest: each half turns it by ``τ (d/2)² / (2 J_n)``, so ``τ = 4 J_n θ / d²`` along n,
    with J_n = nᵀ diag(inertia) n. A controlled vehicle fights it, so it tilts less, by as much
    as its loop reacts within the doublet (the flight's max_tilt_deg says how far it went)."""
    norm = math.sqrt(sum(a * a for a in axis))
    n = [a / norm for a in axis]
    j_n = sum(j * a * a for j, a in zip(inertia, n))
    tau = 4.0 * j_n * math.radians(upset_deg) / duration ** 2
    return tuple(tau * a for a in n)


def _companion(r: Table, airframe: Airframe) -> CompanionSpec:
    p = r.sub("params")
    params = [(key, p.number(key)) for key in p.keys()]
    estimator = _law_name(r, "estimator", registry.default_estimator(airframe), airframe)
    controller = _law_name(r, "controller", registry.default_controller(airframe), airframe)
    # the tri-rotor's stack sends motor and tilt commands: no attitude output
    output = r.text("output", "motors", ("motors",) if airframe.tilting else ("motors", "attitude"))
    spec = CompanionSpec(
        estimator=estimator, controller=controller, output=output,
        delay_compensation=r.boolean("delay_compensation", True),
        motor_gain_estimation=r.boolean("motor_gain_estimation", True),
        params=tuple(params))
    r.done()
    return spec


def _law_name(r: Table, key: str, default: str, airframe: Airframe) -> str:
    """A controller or estimator name the registry resolves for the airframe, checked now (a
    typo is found before flying, with the file and field named)."""
    name = r.text(key, default)
    check_companion_name(key, name, airframe, r.source, r.field(key))
    return name


def check_companion_name(key: str, name: str, airframe: Airframe, source: str,
                         field: str) -> None:
    """ConfigError(source, field, …) unless the registry builds ``name`` for ``airframe``."""
    if key == "controller":
        registry.make_controller(name, airframe, source, field)
    else:
        registry.make_estimator(name, airframe, None, source, field)


def _channel(r: Table, base: ChannelSpec) -> ChannelSpec:
    """``base`` with the channel keys this table gives replaced."""
    return replace(base, **r.fields(ChannelSpec, require=False))


def _link(r: Table) -> LinkSpec:
    """``[link]``: the rate (Hz) and channel keys for both directions, which ``[link.up]`` and
    ``[link.down]`` override."""
    rate = r.number("rate", 50.0, gt=0.0, unit="Hz")
    both = _channel(r, ChannelSpec())
    sides = {}
    for side in ("up", "down"):
        t = r.sub(side)
        sides[side] = _channel(t, both)
        t.done()
    r.done()
    return LinkSpec(rate=rate, **sides)


def _wind(r: Table) -> WindSpec:
    """``[wind]``: kind, mean (m/s NED), sigma (m/s), tau (s), length (m), airspeed (m/s);
    sigma and length may be one number for all three axes."""
    spec = WindSpec(kind=r.text("kind", "none", WIND_KINDS),
                    mean=r.vector("mean", (0.0, 0.0, 0.0)),
                    sigma=r.vector("sigma", (0.0, 0.0, 0.0), scalar=True, ge=0.0),
                    tau=r.number("tau", 1.0, gt=0.0),
                    length=r.vector("length", (200.0, 200.0, 50.0), scalar=True, gt=0.0),
                    airspeed=r.number("airspeed", 2.0, gt=0.0))
    r.done()
    return spec


def _pulses(r: Table, inertia) -> tuple[Disturbance, ...]:
    """One ``[[disturbance]]``: a pulse of start (s), duration (s), force_b (N) and torque_b
    (N·m); or an upset (``upset_deg`` about the body ``axis``): two pulses of ±τ, each half
    the duration (:func:`upset_torque` for the plant's ``inertia``), the force on the first."""
    start, duration = r.number("start", ge=0.0), r.number("duration", gt=0.0)
    upset = r.number("upset_deg", None, gt=0.0, hi=180.0)
    force = r.vector("force_b", (0.0, 0.0, 0.0))
    if upset is None:
        if r.has("axis"):
            raise r.error("axis", "only with upset_deg")
        pulses = (Disturbance(start=start, duration=duration, force_b=force,
                              torque_b=r.vector("torque_b", (0.0, 0.0, 0.0))),)
    else:
        if r.has("torque_b"):
            raise r.error("upset_deg", "give torque_b or upset_deg, not both")
        axis = r.vector("axis", (1.0, 0.0, 0.0))
        if math.sqrt(sum(a * a for a in axis)) < 1e-9:
            raise r.error("axis", "must not be zero")
        tau = upset_torque(upset, axis, duration, inertia)
        half = 0.5 * duration
        pulses = (Disturbance(start=start, duration=half, force_b=force, torque_b=tau),
                  Disturbance(start=start + half, duration=half,
                              torque_b=tuple(-x for x in tau)))
    r.done()
    return pulses


def _initial(r: Table, position=(0.0, 0.0, 0.0)) -> InitialSpec:
    att = r.vector("attitude_deg", None)
    tilt = r.number("tilt_deg", None, lo=0.0, hi=180.0)
    axis = r.vector("tilt_axis", None)
    if tilt is not None and att is not None:
        raise r.error("tilt_deg", "give attitude_deg or tilt_deg, not both")
    if tilt is not None:
        axis = axis or (1.0, 0.0, 0.0)
        n = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
        if n < 1e-9:
            raise r.error("tilt_axis", "must not be zero")
        s = math.sin(0.5 * math.radians(tilt))
        q = (math.cos(0.5 * math.radians(tilt)), *(s * a / n for a in axis))
    elif att is not None:
        if axis is not None:
            raise r.error("tilt_axis", "only with tilt_deg")
        q = _euler_quat(*(math.radians(a) for a in att))
    else:
        if axis is not None:
            raise r.error("tilt_axis", "only with tilt_deg")
        q = (1.0, 0.0, 0.0, 0.0)
    pilot = r.vector("pilot", (0.0, 0.0, 0.0, 0.0), 4)
    _check_stick(r, "pilot", dict(zip("xyzr", pilot)))
    spec = InitialSpec(position=r.vector("position", tuple(position)),
                       velocity=r.vector("velocity", (0.0, 0.0, 0.0)), q_wb=q,
                       rates=r.vector("rates", (0.0, 0.0, 0.0)),
                       mode=r.text("mode", None, MODES[1:]), pilot=pilot)
    if spec.mode is not None and not spec.airborne:
        raise r.error("mode", "starting armed needs an airborne start (position z < 0)")
    r.done()
    return spec


def _clear_of_the_ground(r: Table, key: str, up: float) -> None:
    if up < MIN_TRAJECTORY_UP:
        raise r.error(key, f"up must be ≥ {MIN_TRAJECTORY_UP:g} m (clear of the ground), "
                           f"got {up:g}")


def _trajectory(r: Table) -> TrajectorySpec:
    """``[trajectory]``: the kind's own parameters only (any other key is unknown), every
    reference at least MIN_TRAJECTORY_UP above the ground."""
    if not r.has("kind"):
        raise r.error("kind", f"missing (one of {', '.join(TRAJECTORY_KINDS)})")
    kind = r.text("kind", choices=TRAJECTORY_KINDS)
    d = TrajectorySpec()
    kw: dict[str, Any] = {"kind": kind, "start_s": r.number("start_s", 0.0, ge=0.0)}
    if kind in ("ellipse", "attitude-hover"):
        kw["period_s"] = r.number("period_s", d.period_s, gt=0.0)
    if kind == "ellipse":
        kw["semi_axes"] = r.vector("semi_axes", d.semi_axes, 2)
        kw["altitude"] = r.number("altitude", d.altitude)
        kw["altitude_amplitude"] = r.number("altitude_amplitude", d.altitude_amplitude, ge=0.0)
        if kw["altitude"] - kw["altitude_amplitude"] < MIN_TRAJECTORY_UP:
            raise r.error("altitude", f"altitude − altitude_amplitude must be ≥ "
                                      f"{MIN_TRAJECTORY_UP:g} m (clear of the ground), got "
                                      f"{kw['altitude'] - kw['altitude_amplitude']:g}")
    elif kind == "zigzag":
        pts = d.points
        if r.has("points"):
            points = r.array("points")
            if len(points.keys()) < 2:
                raise r.error("points", f"must be a list of at least 2 [north, east, up] "
                                        f"points, got {r.raw('points')!r}")
            pts = tuple(points.vector(k) for k in points.keys())
            for k, pt in zip(points.keys(), pts):
                _clear_of_the_ground(points, k, pt[2])
        kw["points"] = pts
        kw["speed"] = r.number("speed", d.speed, gt=0.0)
    else:
        kw["position"] = r.vector("position", d.position)
        _clear_of_the_ground(r, "position", kw["position"][2])
        kw["amplitude"] = r.number("amplitude", d.amplitude, lo=0.0, hi=0.5)
        kw["yaw"] = r.number("yaw", d.yaw, lo=-math.pi, hi=math.pi)
    r.done()
    return TrajectorySpec(**kw)


def _check_stick(r: Table, key: str, stick: dict) -> None:
    for axis, v in stick.items():
        lo = 0.0 if axis == "z" else -1.0
        if not lo <= v <= 1.0:
            raise r.error(key, f"stick {axis} must be within [{lo:g}, 1], got {v!r}")


def _event(r: Table, k: int, duration: float) -> Event:
    """One ``[[timeline]]`` event at plant time ``t`` (s), with its action's own fields."""
    t = r.number("t", ge=0.0)
    if t > duration:
        raise r.error("t", f"after the end of the flight (duration_s = {duration:g})")
    action = r.text("action", choices=ACTIONS)
    name = r.text("name", f"{k}-{action}")
    if name == "flight" or "." in name:
        raise r.error("name", f"must not be 'flight' nor contain '.', got {name!r}")
    kw: dict[str, Any] = {}
    if action == "takeoff":
        kw["altitude"] = r.number("altitude", 1.5, lo=0.3, hi=100.0)
    elif action == "mode":
        kw["mode"] = r.text("mode", choices=MODES)
    elif action in ("pilot", "ramp"):
        stick = {a: r.number(a) for a in "xyzr" if r.has(a)}
        if not stick:
            raise r.error("x", "a pilot or ramp event needs at least one of x, y, z, r")
        _check_stick(r, next(iter(stick)), stick)
        kw["stick"] = tuple(stick.items())
        if action == "ramp":
            kw["duration"] = r.number("duration", gt=0.0)
    elif action == "attitude":
        kw["attitude_deg"] = (r.number("roll_deg", 0.0, lo=-60.0, hi=60.0),
                              r.number("pitch_deg", 0.0, lo=-60.0, hi=60.0),
                              r.number("yaw_deg", 0.0, lo=-180.0, hi=180.0))
        kw["thrust"] = r.number("thrust", None, lo=0.0, hi=1.0)
    elif action == "gcs":
        kw["alive"] = r.boolean("alive", False)
    r.done()
    return Event(t=t, action=action, name=name, **kw)


def _timeline(r: Table, duration: float) -> tuple[Event, ...]:
    """The ``[[timeline]]`` events, in time order, with distinct segment names."""
    events: list[Event] = []
    for i, e in enumerate(r.tables("timeline")):
        ev = _event(e, i, duration)
        if events and ev.t < events[-1].t:
            raise e.error("t", f"events must be in time order ({ev.t:g} s after "
                               f"{events[-1].t:g} s)")
        if ev.name in (*(x.name for x in events), "start"):
            raise e.error("name", f"duplicate segment name {ev.name!r}")
        events.append(ev)
    return tuple(events)


def _check_sticks(r: Table, gcs: GcsSpec, events: tuple[Event, ...]) -> None:
    """A ground station without sticks (``gcs.sticks = false``) has no pilot or ramp event."""
    if gcs.sticks:
        return
    for i, ev in enumerate(events):
        if ev.action in ("pilot", "ramp"):
            raise r.tables("timeline")[i].error(
                "action", f"{ev.action!r} needs the pilot's sticks, and gcs.sticks = false")


def _criterion(r: Table, segments: set[str]) -> Criterion:
    c = r.read(Criterion)
    parts = c.metric.split(".")
    if parts[0] == "flight":
        if len(parts) != 2:
            raise r.error("metric", f"flight metrics are flight.METRIC, got {c.metric!r}")
    elif len(parts) != 3:
        raise r.error("metric", f"must be SEGMENT.SIGNAL.METRIC or flight.METRIC, got "
                                f"{c.metric!r}")
    elif parts[0] not in segments:
        raise r.error("metric", f"no segment {parts[0]!r} (segments: "
                                f"{', '.join(sorted(segments))})")
    problem = metric_problem(c.metric)
    if problem:
        raise r.error("metric", problem)
    if c.max is None and c.min is None and c.equals is None:
        raise r.error("max", "a criterion needs max, min or equals")
    return c


def parse_scenario(data: dict, source: str, default_name: str = "scenario") -> Scenario:
    """Build a Scenario from a parsed TOML table; ConfigError naming ``source`` and the field."""
    r = Table(data, source)
    duration = r.number("duration_s", gt=0.0, unit="s")
    name = r.text("name", default_name)
    vehicle = _vehicle(r.sub("vehicle"))
    inertia = plant_inertia(vehicle)
    pulses = tuple(d for p in r.tables("disturbance") for d in _pulses(p, inertia))
    events = _timeline(r, duration)
    gcs = r.sub("gcs").read(GcsSpec)
    _check_sticks(r, gcs, events)
    segments = {"start", *(e.name for e in events)}
    criteria = tuple(_criterion(c, segments) for c in r.tables("criteria"))
    airframe = vehicle.nominal_airframe()
    trajectory = None
    if r.has("trajectory"):
        if not airframe.tilting:
            raise r.error("trajectory", f"a trajectory needs a tilting airframe (the tri-rotor); "
                                        f"{vehicle.airframe} does not tilt")
        trajectory = _trajectory(r.sub("trajectory"))
    start = trajectory.start_position() if trajectory is not None else (0.0, 0.0, 0.0)
    scenario = Scenario(
        name=name, source_file=source, duration_s=duration, seed=r.integer("seed", 0, ge=0),
        description=r.text("description", None) or "", source=r.text("source", None) or "",
        vehicle=vehicle, companion=_companion(r.sub("companion"), airframe), gcs=gcs,
        link=_link(r.sub("link")), wind=_wind(r.sub("wind")), disturbances=pulses,
        initial=_initial(r.sub("initial"), start), timeline=events,
        scoring=r.sub("scoring").read(ScoringSpec), criteria=criteria, trajectory=trajectory)
    r.done()
    return scenario


def with_companion(scenario: Scenario, key: str, name: str) -> Scenario:
    """The scenario with another ``controller`` or ``estimator`` (a flag's value), checked by
    the registry for its airframe; a ConfigError names the flag."""
    check_companion_name(key, name, scenario.vehicle.nominal_airframe(), f"--{key}", key)
    return replace(scenario, companion=replace(scenario.companion, **{key: name}))


def scenario_path(name_or_path: str | Path) -> Path:
    """A file path as given, else the bundled ``testbed/scenarios/NAME.toml``."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in str(name_or_path):
        return p
    return SCENARIO_DIR / f"{name_or_path}.toml"


def load_scenario(name_or_path: str | Path, overrides: Iterable[tuple[str, Any]] = ()
                  ) -> Scenario:
    """A scenario file by path, or a bundled one by name (``pi4-recovery``), with the
    ``(PATH, value)`` overrides set into its table first (testbed/overrides.py)."""
    data, source, stem = scenario_table(name_or_path)
    return parse_scenario(apply_overrides(data, overrides), source, stem)


def scenario_table(name_or_path: str | Path) -> tuple[dict, str, str]:
    """The TOML table of a scenario file (path or bundled name), its source for errors and
    its stem (the default name)."""
    path = scenario_path(name_or_path)
    if not path.exists():
        known = ", ".join(bundled_scenarios())
        raise ConfigError(str(path), "scenario", f"file not found (bundled: {known})")
    data, source = load_toml(path, "scenario")
    return data, source, path.stem


def bundled_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
