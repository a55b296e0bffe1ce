"""The plant's composition root: one place that builds a plant from its spec.

``mavhil sitl``, ``mavhil up`` (through it), the scripted flights and the tests build their
plant here:

    nominal  = load_airframe(spec.airframe, spec.motor_tau)     what the companion flies
    frame    = nominal with mass × mass_scale, inertia × inertia_scale   (model errors)
    rng      = default_rng(spec.seed).spawn(3)                  sensors, radio, wind
    plant    = Plant(frame, wind, disturbances, sensors, motor_gains, initial)
    radio    = Radio(up, down, rng, rate)
    endpoint = PlantEndpoint | Px4HilEndpoint (plant, radio, codec)   the vehicle's MAVLink
               (px4-hil: and the UTC at plant time 0, utc_start_usec)
    server   = SitlServer | Px4HilServer (endpoint, link, clock …)     the I/O edge

A model error applies to the plant only: the companion flies the nominal airframe.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from mavhil.airframe import Airframe, load_airframe
from mavhil.errors import ConfigError
from sitl.command_loss import ON_COMMAND_LOSS
from sitl.endpoint import EndpointConfig, PlantEndpoint
from sitl.environment import Disturbance, WindSpec
from sitl.plant import InitialState, Plant
from sitl.px4hil import DEFAULT_UTC_START_USEC, Px4HilEndpoint, Px4HilServer
from sitl.radio import ChannelConfig, Radio
from sitl.sensors import SensorConfig, SensorSuite
from sitl.server import SitlServer
from sitl.state import ActuatorCommand

__all__ = ["PlantSpec", "PlantRig", "PROTOCOLS", "build_plant", "build_server",
           "sensor_config"]

PROTOCOLS = ("mavhil", "px4-hil")
Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class PlantSpec:
    """What a plant is built from (SI: s, Hz, m, rad)."""

    airframe: str = "quad-1250"  # bundled name or TOML file
    motor_tau: float | None = None  # s, replaces the motor lag (a variant, both sides)
    mass_scale: float = 1.0  # model error: the plant's mass = scale · nominal
    inertia_scale: Vec3 = (1.0, 1.0, 1.0)
    motor_gains: tuple[float, ...] | None = None  # a_i; None: the airframe's motor.gain
    sensors: str = "realistic"  # | "ideal"
    gps_walk: bool = True  # False: GPS position error white noise only
    physics_rate: float = 1000.0  # Hz
    rate: float = 50.0  # radio frames (mavhil) or HIL_SENSOR messages (px4-hil) per second
    up: ChannelConfig = field(default_factory=ChannelConfig)  # plant → companion
    down: ChannelConfig = field(default_factory=ChannelConfig)  # companion → plant
    wind: WindSpec = WindSpec()
    disturbances: tuple[Disturbance, ...] = ()
    initial: InitialState = InitialState()
    hold_hover: bool = False  # an airborne start flying: hover command until the first setpoint
    command_timeout_s: float = 0.5  # s without a valid setpoint before the motors are cut
    seed: int = 0
    protocol: str = "mavhil"  # one of PROTOCOLS
    report_latency: bool = True  # False: no NAMED_VALUE_FLOAT loop_ms (EndpointConfig)
    on_command_loss: str = "land"  # | "cut": with no setpoint (sitl/command_loss.py)
    utc_start_usec: int = DEFAULT_UTC_START_USEC  # px4-hil: UTC at plant time 0 (HIL_GPS,
    #                                               SYSTEM_TIME), µs since the Unix epoch
    compiled: bool = False  # the flight loop compiled (Plant: a lockstep plant; the same flight)


@dataclass
class PlantRig:
    plant: Plant
    endpoint: PlantEndpoint
    radio: Radio
    sensor_config: SensorConfig
    nominal: Airframe  # the airframe the companion flies


def sensor_config(sensors: str, gps_walk: bool = True) -> SensorConfig:
    """Ideal or realistic sensors; ``gps_walk=False`` keeps the GPS position error white noise
    only (its slow random walk, 0.1 m/√s over 100 s, would be scored as tracking error by a
    truth-scored position loop)."""
    config = SensorConfig.ideal() if sensors == "ideal" else SensorConfig()
    if not gps_walk:
        config = dataclasses.replace(config, gps=dataclasses.replace(config.gps, walk_h=0.0,
                                                                     walk_v=0.0))
    return config


def build_plant(spec: PlantSpec, codec, source: str = "sitl") -> PlantRig:
    """Plant, sensors, radio and endpoint (encoding with ``codec``) from the spec; a value
    the models refuse is a ConfigError naming ``source``."""
    if spec.protocol not in PROTOCOLS:
        raise ConfigError(source, "protocol", f"must be one of {', '.join(PROTOCOLS)}, "
                                              f"got {spec.protocol!r}")
    nominal = load_airframe(spec.airframe, spec.motor_tau)
    frame = dataclasses.replace(
        nominal, mass=nominal.mass * spec.mass_scale,
        inertia=tuple(i * s for i, s in zip(nominal.inertia, spec.inertia_scale)))
    rng_sensors, rng_radio, rng_wind = np.random.default_rng(spec.seed).spawn(3)
    config = sensor_config(spec.sensors, spec.gps_walk)
    sensors = SensorSuite(frame, config, rng_sensors, 1.0 / spec.physics_rate)
    try:
        plant = Plant(frame, physics_rate=spec.physics_rate, wind=spec.wind.make(rng_wind),
                      disturbances=list(spec.disturbances), sensors=sensors,
                      motor_gains=spec.motor_gains, initial=spec.initial,
                      compiled=spec.compiled)
    except ValueError as exc:
        raise ConfigError(source, "initial", str(exc)) from None
    if spec.hold_hover:
        plant.set_command(ActuatorCommand(_hover_command(plant, frame, spec.motor_gains), (), True))
    try:
        radio = Radio(spec.up, spec.down, rng_radio, spec.rate)
    except ConfigError as exc:
        raise ConfigError(source, "link", exc.problem) from None
    if spec.on_command_loss not in ON_COMMAND_LOSS:
        raise ConfigError(source, "on_command_loss", f"must be one of "
                          f"{', '.join(ON_COMMAND_LOSS)}, got {spec.on_command_loss!r}")
    ep_config = EndpointConfig(command_timeout_s=spec.command_timeout_s, frame_rate=spec.rate,
                               report_latency=spec.report_latency,
                               on_command_loss=spec.on_command_loss)
    if spec.protocol == "px4-hil":
        endpoint = Px4HilEndpoint(plant, radio, codec, ep_config,
                                  utc_start_usec=spec.utc_start_usec)
    else:
        endpoint = PlantEndpoint(plant, radio, codec, ep_config)
    return PlantRig(plant, endpoint, radio, config, nominal)


def build_server(rig: PlantRig, link, **kwargs) -> SitlServer:
    """The I/O edge around the rig's endpoint on ``link`` (SitlServer's keyword arguments:
    clock, truth, speed, lockstep_timeout_s, duration_s, spin_s, on_frame …)."""
    server_class = Px4HilServer if isinstance(rig.endpoint, Px4HilEndpoint) else SitlServer
    return server_class(rig.endpoint, link, **kwargs)


def _hover_command(plant: Plant, frame: Airframe, motor_gains) -> tuple[float, ...]:
    gains = motor_gains or (frame.motor.gain,) * frame.n_rotors
    vb, vn = plant.battery.voltage, frame.battery.nominal_v
    return tuple(frame.motor.command(frame.hover_omega() / a, vb, vn) for a in gains)
