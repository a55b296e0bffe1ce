"""``mavhil companion``: the brain — estimation, control, allocation, modes, failsafes."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING

from companion import registry
from mavhil.config import read_settings, rule
from mavhil.contract import MODE_NUMBERINGS, OUTPUTS
from mavhil.link.wait import DEFAULT_SPIN_S, SPIN_MS_PROBLEM, spin_ms_ok

if TYPE_CHECKING:
    from companion.node import CompanionNode

__all__ = ["CompanionSettings", "add_arguments", "settings", "build", "run",
           "VEHICLE_PEER_TIMEOUT_S"]

#: s, a udpin vehicle link is bound to the first vehicle that speaks MAVLink to it; another
#: sender takes it over only after this much silence of the bound one (a restarted plant, on a
#: new source port): 150 frames of a 50 Hz stream. A udpin GCS link serves every ground station
#: heard within mavhil.link.PEER_TIMEOUT_S (10 s: a GCS beats at 1 Hz).
VEHICLE_PEER_TIMEOUT_S = 3.0
GCS_PROBLEM = "must be a link address or a list of different link addresses"


def gcs_addresses_ok(value) -> bool:
    """A ``gcs`` setting: one address, or a non-empty list of different ones (strings)."""
    if isinstance(value, str):
        return bool(value.strip())
    return (isinstance(value, (list, tuple)) and bool(value)
            and all(isinstance(v, str) and v.strip() for v in value)
            and len({v.strip() for v in value}) == len(value))


@dataclass(frozen=True)
class CompanionSettings:
    """Every setting of ``mavhil companion``: each flag, and each key of its ``--config`` file.

    ``estimator`` and ``controller`` are names (None: the airframe's default), checked here
    only as non-empty strings: the registry resolves them when the companion is built, an
    error naming where the name came from (companion/registry.py).
    """

    vehicle: str = "udpin:127.0.0.1:14540"  # vehicle link address
    # ground-station link addresses: every one gets the telemetry, the commands of any are obeyed
    gcs: tuple[str, ...] = rule(("udpout:127.0.0.1:14550",), check=gcs_addresses_ok,
                                problem=GCS_PROBLEM)
    output: str = rule("motors", choices=OUTPUTS)
    mode_numbers: str = rule("arducopter", choices=MODE_NUMBERINGS)  # on the GCS links
    airframe: str = "quad-1250"  # bundled name or TOML file
    estimator: str | None = None  # a registry name; None: the airframe's default
    controller: str | None = None  # a registry name; None: the airframe's default
    params: str | None = None  # parameter file (TOML)
    signing_key: str | None = None  # key file
    tlog: str | None = None  # path prefix of the two tlogs
    duration_s: float | None = rule(None, gt=0.0, unit="s")  # wall time; None: until stopped
    delay_compensation: bool = True
    spin_ms: float = rule(DEFAULT_SPIN_S * 1e3, check=spin_ms_ok, problem=SPIN_MS_PROBLEM)


def add_arguments(p: argparse.ArgumentParser) -> None:
    S = argparse.SUPPRESS
    p.add_argument("--config", metavar="FILE", help="TOML file with any of these settings")
    p.add_argument("--vehicle", default=S, metavar="ADDR",
                   help="vehicle link (default udpin:127.0.0.1:14540)")
    p.add_argument("--gcs", action="append", default=S, metavar="ADDR",
                   help="ground-station link, repeatable: each gets the telemetry and the "
                        "commands of any are obeyed; udpin:HOST:PORT serves every ground "
                        "station that sends to it (default udpout:127.0.0.1:14550; given, it "
                        "replaces the --config file's list)")
    p.add_argument("--output", choices=OUTPUTS, default=S,
                   help="motors: HIL_ACTUATOR_CONTROLS, every loop closed here; attitude: "
                        "SET_ATTITUDE_TARGET, the vehicle closes the inner loop (default motors)")
    p.add_argument("--mode-numbers", choices=MODE_NUMBERINGS, default=S,
                   help="the HEARTBEAT custom_mode numbers the GCS links speak: arducopter, "
                        "as pymavlink, MAVProxy and QGC's generic plugin name them; px4, as "
                        "MAVSDK reads them (default arducopter; README: Another ground station)")
    p.add_argument("--airframe", default=S, metavar="NAME", help="airframe preset or TOML file")
    p.add_argument("--estimator", default=S, metavar="NAME",
                   help=f"state estimator: {', '.join(registry.estimator_names())}, an installed "
                        f"{registry.ESTIMATOR_GROUP} entry point, or module:factory (default "
                        f"complementary; a tilting airframe: nav)")
    p.add_argument("--controller", default=S, metavar="LAW",
                   help=f"control law: {', '.join(registry.ATTITUDE_LAWS)} (a tilting airframe: "
                        f"{', '.join(registry.POSE_LAWS)}), an installed "
                        f"{registry.CONTROLLER_GROUP} entry point, or module:factory (default "
                        f"quaternion, the tilt/yaw PD; a tilting airframe: backstepping)")
    p.add_argument("--params", default=S, metavar="FILE",
                   help="parameter file (TOML), loaded at start and saved on PARAM_SET (a bad "
                        "one is reported and its last good copy FILE.bak loaded)")
    p.add_argument("--signing-key", default=S, metavar="FILE", help="MAVLink 2 signing key file")
    p.add_argument("--tlog", default=S, metavar="PATH",
                   help="record the links (PATH.vehicle.tlog, PATH.gcs.tlog; a second "
                        "--gcs in PATH.gcs2.tlog, …)")
    p.add_argument("--no-delay-compensation", dest="delay_compensation", action="store_false",
                   default=S, help="do not predict the estimate forward by the loop latency")
    p.add_argument("--duration-s", type=float, default=S, metavar="S",
                   help="stop after this many seconds of wall time, > 0 (default: until "
                        "stopped)")
    p.add_argument("--spin-ms", type=float, default=S, metavar="MS",
                   help="poll instead of sleeping within MS either side of when the next "
                        "sensor frame is due: a sleeping core takes ~0.4 ms to wake on a VM; "
                        "0..20, 0 = always sleep (default 2)")


def settings(args: argparse.Namespace) -> dict:
    """Defaults, then the --config file, then the flags given (CompanionSettings); every value
    checked where it enters, a bad one raising ConfigError naming the file (or the flag) and
    the key. The estimator and controller come back as the names given."""
    return settings_and_origin(args)[0]


def settings_and_origin(args: argparse.Namespace) -> tuple[dict, dict[str, str]]:
    """:func:`settings` and, per setting given, the file or flag it came from."""
    flags = {k: v for k, v in vars(args).items() if k != "config"}
    s, origin = read_settings(CompanionSettings, getattr(args, "config", None), flags)
    out = dataclasses.asdict(s)
    gcs = out["gcs"]
    out["gcs"] = (gcs,) if isinstance(gcs, str) else tuple(gcs)  # one address, or a list
    return out, origin


def build(s: dict, origin: dict[str, str] | None = None) -> CompanionNode:
    """The node ``mavhil companion`` runs: built by the composition root on the links the
    settings name; ``origin`` says where each setting came from (the --config file or a
    flag), so that a name the registry refuses is reported there."""
    # imported here, not above: ``mavhil companion --help`` needs none of the stack
    from companion.assembly import CompanionSpec, build_node, build_stack
    from companion.param_file import ParamFile
    from mavhil.link import LinkGroup, Signing, open_link

    origin = origin or {}
    spec = CompanionSpec(airframe=s["airframe"], controller=s["controller"],
                         estimator=s["estimator"], output=s["output"],
                         mode_numbers=s["mode_numbers"],
                         delay_compensation=bool(s["delay_compensation"]))
    # a bad name fails before a port is bound, naming the file or flag it came from
    stack = build_stack(spec, sources=origin)
    if s["params"]:
        ParamFile(s["params"]).check_path()  # a directory, a missing folder: refused now
    signing = Signing.from_key_file(s["signing_key"]) if s["signing_key"] else None
    tlog = s["tlog"]
    vehicle = open_link(s["vehicle"], source_system=1, source_component=191, signing=signing,
                        tlog=f"{tlog}.vehicle.tlog" if tlog else None, timesync_period_s=1.0,
                        peers="one", peer_timeout_s=VEHICLE_PEER_TIMEOUT_S)
    links = [vehicle]
    try:
        for k, address in enumerate(s["gcs"], start=1):
            name = "gcs" if k == 1 else f"gcs{k}"
            links.append(open_link(address, source_system=1, source_component=1,
                                   signing=signing, tlog=f"{tlog}.{name}.tlog" if tlog else None,
                                   timesync_period_s=None, peers="many"))
    except BaseException:
        for link in links:
            link.close()
        raise
    gcs = links[1] if len(links) == 2 else LinkGroup(links[1:])
    try:
        return build_node(spec, vehicle, gcs, stack=stack, params_path=s["params"],
                          spin_s=s["spin_ms"] * 1e-3)
    except BaseException:
        for link in links:
            link.close()
        raise


def run(args: argparse.Namespace) -> int:
    s, origin = settings_and_origin(args)
    node = build(s, origin)
    try:
        node.run(s["duration_s"])
    except KeyboardInterrupt:
        pass
    finally:
        node.vehicle.close()
        node.gcs.close()
    med, p99 = node.stats.compute_summary()
    compute = f"compute median {med:.0f} µs p99 {p99:.0f} µs" if node.stats.compute_us \
        else "no sensor frame came"
    print(f"companion: {node.stats.frames} frames, {node.stats.setpoints} setpoints, {compute}",
          file=sys.stderr)
    refused = node.rejections.summary()
    print(f"companion: refused on the links: {refused or 'nothing'}", file=sys.stderr)
    return 0
