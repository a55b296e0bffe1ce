"""The companion's composition root: one place that builds a companion from its spec.

``mavhil companion``, ``mavhil up`` (through it), the scripted flights (in-process, or a
lockstep child process that receives the spec as JSON) and the tests all build their
companion here, so every entry gets the same one:

    airframe  = load_airframe(spec.airframe, spec.motor_tau)        the nominal airframe
    law       = registry.make_controller(spec.controller, airframe)  an AttitudeLaw, or the
    estimator = registry.make_estimator(spec.estimator, airframe)     tri-rotor's PoseLaw
    stack     = FlightStack(airframe, FlightConfig(…), law, estimator)     (multirotor)
              | TriRotorStack(airframe, …, trajectory, law, estimator)     (tilting)
    node      = CompanionNode(vehicle_link, gcs_link, stack, Supervisor(), output=…)

The links are opened by the caller (the program's I/O edge). Any bad name or value is a
:class:`~mavhil.errors.ConfigError` naming ``source`` and the field.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from companion import registry
from companion.flight import FlightConfig, FlightStack
from companion.modes import Mode, Supervisor
from companion.node import CompanionNode
from companion.trajectory import TrajectorySpec, pose_function
from companion.trirotor import TriRotorStack
from mavhil.airframe import Airframe, load_airframe
from mavhil.contract import OUTPUTS
from mavhil.errors import ConfigError

__all__ = ["CompanionSpec", "OUTPUTS", "build_stack", "build_node"]


@dataclass(frozen=True)
class CompanionSpec:
    """What a companion is built from (picklable: a lockstep flight hands it to a child)."""

    airframe: str = "quad-1250"  # bundled name or TOML file
    motor_tau: float | None = None  # s, replaces the airframe's motor lag (a variant)
    controller: str | None = None  # registry name; None: the airframe's default
    estimator: str | None = None  # registry name; None: the airframe's default
    output: str = "motors"
    delay_compensation: bool = True
    motor_gain_estimation: bool = True
    mag_w: tuple[float, float, float] | None = None  # T, NED: the Earth field for heading
    mode: str | None = None  # start armed in this mode (an airborne start)
    trajectory: TrajectorySpec | None = None  # the tri-rotor's reference in POSITION
    mode_numbers: str = "arducopter"  # the custom_mode numbers its GCS links speak


def build_stack(spec: CompanionSpec, airframe: Airframe | None = None,
                source: str = "companion", sources: dict[str, str] | None = None):
    """The flight stack ``spec`` names: a FlightStack, or a TriRotorStack for a tilting
    airframe (which flies its pose law along ``spec.trajectory`` in POSITION). An error names
    ``sources[field]`` (where that setting came from: a file, a flag) or else ``source``."""
    def origin(key: str) -> str:
        return (sources or {}).get(key, source)

    af = airframe or load_airframe(spec.airframe, spec.motor_tau)
    law = registry.make_controller(spec.controller or registry.default_controller(af), af,
                                   origin("controller"))
    estimator = registry.make_estimator(spec.estimator or registry.default_estimator(af), af,
                                        spec.mag_w, origin("estimator"))
    if spec.output not in OUTPUTS:
        raise ConfigError(origin("output"), "output", f"must be one of {', '.join(OUTPUTS)}, "
                                                      f"got {spec.output!r}")
    if af.tilting:
        if spec.output != "motors":
            raise ConfigError(origin("output"), "output", f"the tilting {af.name} needs motor "
                                                          f"and tilt commands: output must be "
                                                          f"motors")
        trajectory = None if spec.trajectory is None else pose_function(spec.trajectory)
        return TriRotorStack(af, trajectory=trajectory, law=law, estimator=estimator)
    config = FlightConfig(delay_compensation=spec.delay_compensation,
                          motor_gain_estimation=spec.motor_gain_estimation)
    return FlightStack(af, config, law, estimator)


def build_node(spec: CompanionSpec, vehicle, gcs, *, airframe: Airframe | None = None,
               stack=None, wall=time.monotonic, spin_s: float = 0.0,
               params_path: str | None = None, source: str = "companion") -> CompanionNode:
    """The companion on its two links (either may be None: a node that only names its
    parameters); ``stack`` one :func:`build_stack` made already; ``wall`` the node's clock,
    ``spin_s`` its polling window (mavhil/link/wait.py)."""
    stack = stack or build_stack(spec, airframe, source)
    supervisor = Supervisor()
    if spec.mode is not None:
        try:
            supervisor.mode = Mode[spec.mode]
        except KeyError:
            raise ConfigError(source, "mode", f"unknown mode {spec.mode!r} (one of "
                                              f"{', '.join(m.name for m in Mode)})") from None
    return CompanionNode(vehicle, gcs, stack, supervisor, output=spec.output, wall=wall,
                         spin_s=spin_s, params_path=params_path, mode_numbers=spec.mode_numbers)
