"""``mavhil sitl``: the plant as a program — physics, sensors, radio emulation, MAVLink endpoint.

Every flag has a key of the same name in the ``--config`` TOML file (dashes → underscores,
e.g. ``up_latency_ms = 30``); a flag given on the command line wins over the file, the file
over the defaults. A wrong key or value names the file and the field.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from dataclasses import dataclass

from mavhil.config import read_settings, rule
from mavhil.errors import ConfigError
from mavhil.link import Signing, open_link
from mavhil.link.wait import DEFAULT_SPIN_S, SPIN_MS_PROBLEM, spin_ms_ok
from sitl import px4hil
from sitl.command_loss import ON_COMMAND_LOSS
from sitl.assembly import PlantSpec, build_plant, build_server
from sitl.radio import ChannelConfig

__all__ = ["SitlSettings", "add_arguments", "settings", "build", "run", "Sitl", "MAX_RATE_HZ"]

#: name → (radio key, unit help, scale to the ChannelConfig unit, rule of the flag's value)
IMPAIRMENTS = {
    "latency-ms": ("latency_s", "fixed one-way latency in ms, 0..10000", 1e-3,
                   {"lo": 0.0, "hi": 10_000.0, "unit": "ms"}),
    "jitter-ms": ("jitter_s", "jitter in ms: extra latency drawn uniformly from [0, MS], "
                  "0..10000", 1e-3, {"lo": 0.0, "hi": 10_000.0, "unit": "ms"}),
    "loss": ("loss", "packet loss probability, 0..1", 1.0, {"lo": 0.0, "hi": 1.0}),
    "burst-ms": ("burst_s", "mean outage length of bursty (Gilbert–Elliott) loss in ms, "
                 "0..60000; 0 = independent loss", 1e-3,
                 {"lo": 0.0, "hi": 60_000.0, "unit": "ms"}),
    "baud": ("baud", "radio bandwidth in baud (bit/s, 10 bits per byte), at most 10000000; "
             "0 = unlimited", 1.0,
             {"lo": 0, "hi": 10_000_000, "unit": "baud (0 = unlimited)"}),
    "corrupt": ("corrupt", "byte error probability, 0..1 (the receiver's CRC catches it)", 1.0,
                {"lo": 0.0, "hi": 1.0}),
}
METAVARS = {"latency-ms": "MS", "jitter-ms": "MS", "loss": "P", "burst-ms": "MS",
            "baud": "BAUD", "corrupt": "P"}
CLOCKS = ("realtime", "lockstep")
PROTOCOLS = ("mavhil", "px4-hil")
SENSOR_MODELS = ("realistic", "ideal")
MAX_RATE_HZ = 1000.0  # radio frames (or HIL_SENSOR messages) per second, at most
MAX_PHYSICS_RATE_HZ = 20_000.0  # physics steps per second, at most (0.05 ms steps)
MAX_SPEED = 100.0  # plant seconds per wall second, at most

#: what "airframe", "link" and "rate" default to (None in SitlSettings) for each protocol
PROTOCOL_DEFAULTS = {
    "mavhil": {"airframe": "quad-1250", "link": "udpout:127.0.0.1:14540", "rate": 50.0},
    # PX4's rotor order and spin; PX4's simulator port; HIL_SENSOR per second
    "px4-hil": {"airframe": px4hil.DEFAULT_AIRFRAME, "link": px4hil.DEFAULT_ADDRESS,
                "rate": px4hil.DEFAULT_RATE_HZ},
}
UTC_START_PROBLEM = ("must be now, Unix seconds or an ISO 8601 date-time (UTC unless it names "
                     "its zone) after 2009-02-13T23:31:30Z")


def _utc_start_ok(value) -> bool:
    if value is None:
        return True
    try:
        px4hil.utc_start_usec(value, 0.0)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class _PlantSettings:
    """The settings of ``mavhil sitl`` but the radio impairments (the flags without dashes)."""

    airframe: str | None = None  # bundled name or TOML file; None: the protocol's default
    link: str | None = None  # vehicle link address; None: the protocol's default
    clock: str = rule("realtime", choices=CLOCKS)
    rate: float | None = rule(None, gt=0.0, hi=MAX_RATE_HZ, unit="Hz")  # None: the protocol's
    physics_rate: float = rule(1000.0, gt=0.0, hi=MAX_PHYSICS_RATE_HZ, unit="Hz")
    seed: int = rule(0, ge=0)
    truth: str | None = None  # address of the ground-truth monitor
    protocol: str = rule("mavhil", choices=PROTOCOLS)
    tlog: str | None = None  # path
    signing_key: str | None = None  # key file
    command_timeout_s: float = rule(0.5, gt=0.0, unit="s")
    duration_s: float | None = rule(None, gt=0.0, unit="s")  # plant time; None: until interrupted
    speed: float = rule(1.0, gt=0.0, hi=MAX_SPEED)  # plant seconds per wall second
    lockstep_timeout_s: float = rule(1.0, gt=0.0, unit="s")
    sensors: str = rule("realistic", choices=SENSOR_MODELS)
    quiet: bool = False
    report_latency: bool = True  # False: no NAMED_VALUE_FLOAT loop_ms (--no-latency-report)
    on_command_loss: str = rule("land", choices=ON_COMMAND_LOSS)
    spin_ms: float = rule(DEFAULT_SPIN_S * 1e3, check=spin_ms_ok, problem=SPIN_MS_PROBLEM)
    # px4-hil: UTC at plant time 0; None: now in real time, px4hil.DEFAULT_UTC_START in lockstep
    utc_start: str | float | None = rule(None, check=_utc_start_ok, problem=UTC_START_PROBLEM)


def _impairment_fields() -> list[tuple[str, type, object]]:
    """``latency_ms``, ``up_latency_ms``, ``down_latency_ms``… for every impairment: None when
    not given (a direction falls back to the shared value, that to the perfect link)."""
    out = []
    for name, (_, _, _, checks) in IMPAIRMENTS.items():
        kind = int if name == "baud" else float
        for side in ("", "up_", "down_"):
            out.append((side + name.replace("-", "_"), kind | None, rule(None, **checks)))
    return out


#: every setting of ``mavhil sitl``: each flag, and each key of its ``--config`` file
SitlSettings = dataclasses.make_dataclass("SitlSettings", _impairment_fields(),
                                          bases=(_PlantSettings,), frozen=True)
SitlSettings.__module__ = __name__


def add_arguments(p: argparse.ArgumentParser) -> None:
    S = argparse.SUPPRESS
    p.add_argument("--config", metavar="FILE", default=S,
                   help="TOML file with any of these settings (keys as the flags, dashes → "
                        "underscores, e.g. up_latency_ms = 30); flags win over the file")
    p.add_argument("--airframe", default=S, metavar="NAME",
                   help="bundled airframe or TOML file (default quad-1250; with --protocol "
                        "px4-hil quad-x-px4, an X quad in PX4's rotor order and spin; see "
                        "`mavhil airframes`)")
    p.add_argument("--link", default=S, metavar="ADDR",
                   help="vehicle link: udpout:H:P, udpin:H:P, tcp:H:P, tcpin:H:P or DEVICE,BAUD "
                        "(default udpout:127.0.0.1:14540; with --protocol px4-hil "
                        "tcpin:0.0.0.0:4560, where PX4 connects)")
    p.add_argument("--clock", choices=CLOCKS, default=S,
                   help="realtime: paced by the wall clock; lockstep: each frame waits for its "
                        "setpoint (default realtime)")
    p.add_argument("--rate", type=float, default=S, metavar="HZ",
                   help="radio frames per second (default 50); with --protocol px4-hil, "
                        "HIL_SENSOR messages per second (default 250); at most 1000 and the "
                        "physics rate")
    p.add_argument("--physics-rate", type=float, default=S, metavar="HZ",
                   help="physics steps per second, at most 20000 (default 1000)")
    for name, (_, text, _, _) in IMPAIRMENTS.items():
        kind = int if name == "baud" else float
        mv = METAVARS[name]
        p.add_argument(f"--{name}", type=kind, default=S, metavar=mv,
                       help=f"{text}, both directions (default 0)")
        p.add_argument(f"--up-{name}", type=kind, default=S, metavar=mv,
                       help=f"{text}, plant → companion only")
        p.add_argument(f"--down-{name}", type=kind, default=S, metavar=mv,
                       help=f"{text}, companion → plant only")
    p.add_argument("--seed", type=int, default=S, metavar="N",
                   help="seed of every random draw (default 0)")
    p.add_argument("--truth", default=S, metavar="ADDR",
                   help="send HIL_STATE_QUATERNION and LOCAL_POSITION_NED truth every frame here, "
                        "e.g. udpout:127.0.0.1:14570")
    p.add_argument("--protocol", choices=PROTOCOLS, default=S,
                   help="mavhil: HIGHRES_IMU + ATTITUDE_QUATERNION stream (default); px4-hil: "
                        "PX4's simulator protocol (HIL_SENSOR, HIL_GPS, HIL_STATE_QUATERNION, "
                        "SYSTEM_TIME out, HIL_ACTUATOR_CONTROLS in; PX4's lockstep), airframe "
                        "quad-x-px4 unless --airframe says")
    p.add_argument("--utc-start", default=S, metavar="WHEN",
                   help="px4-hil: the UTC at plant time 0, for HIL_GPS and SYSTEM_TIME: now, "
                        "Unix seconds or an ISO 8601 date-time such as 2024-01-01T00:00:00Z "
                        f"(default: now in real time, {px4hil.DEFAULT_UTC_START} in lockstep, "
                        "so a lockstep flight is the same on every run)")
    p.add_argument("--tlog", default=S, metavar="PATH", help="record the vehicle link here")
    p.add_argument("--signing-key", default=S, metavar="FILE",
                   help="MAVLink 2 signing key file (created 0600 if missing)")
    p.add_argument("--command-timeout-s", type=float, default=S, metavar="S",
                   help="cut the motors after this many seconds without a valid setpoint "
                        "(default 0.5)")
    p.add_argument("--duration-s", type=float, default=S, metavar="S",
                   help="stop after this many seconds of plant time (default: until "
                        "interrupted)")
    p.add_argument("--speed", type=float, default=S, metavar="X",
                   help="real-time clock: plant seconds per wall second, at most 100 "
                        "(default 1)")
    p.add_argument("--lockstep-timeout-s", type=float, default=S, metavar="S",
                   help="lockstep: seconds of wall time to wait for a frame's setpoint, then "
                        "count it lost (default 1)")
    p.add_argument("--spin-ms", type=float, default=S, metavar="MS",
                   help="real-time clock: poll instead of sleeping within MS of an up-link "
                        "delivery and (3 MS) after one, until the answer comes: a sleeping "
                        "core takes ~0.4 ms to wake on a VM; 0 = always sleep (default 2)")
    p.add_argument("--sensors", choices=SENSOR_MODELS, default=S,
                   help="sensor noise model (default realistic)")
    p.add_argument("--no-latency-report", dest="report_latency", action="store_false",
                   default=S,
                   help="do not send the measured loop latency (NAMED_VALUE_FLOAT loop_ms), as "
                        "a real vehicle would not: the companion then measures it over the "
                        "link (TIMESYNC); config key report_latency = false")
    p.add_argument("--on-command-loss", choices=ON_COMMAND_LOSS, default=S,
                   help="with no valid setpoint for --command-timeout-s (the companion died): "
                        "land = level and descend at 0.5 m/s with the vehicle's own loops, "
                        "then stop the motors; cut = stop the motors at once (default land)")
    p.add_argument("--quiet", action="store_true", default=S, help="no summary at the end")


def settings(args: argparse.Namespace) -> dict:
    """Defaults, then the --config file, then the flags given; every value checked where it
    enters (mavhil.config.read_settings), a bad one raising ConfigError naming the file and
    key (or the flag) it came from. The airframe, link and rate default to the protocol's
    (PROTOCOL_DEFAULTS); the rate must not exceed the physics rate. Adds ``utc_start_usec``,
    the UTC at plant time 0 in µs since the Unix epoch (px4-hil's HIL_GPS and SYSTEM_TIME)."""
    flags = {k: v for k, v in vars(args).items() if k != "config"}
    plant, origin = read_settings(SitlSettings, getattr(args, "config", None), flags)
    s = dataclasses.asdict(plant)
    for key, value in PROTOCOL_DEFAULTS[s["protocol"]].items():
        if s[key] is None:
            s[key] = value
    _check_rate(s, origin)
    when = s["utc_start"]
    if when is None:
        when = "now" if s["clock"] == "realtime" else px4hil.DEFAULT_UTC_START
    s["utc_start_usec"] = px4hil.utc_start_usec(when, time.time())
    return s


def _check_rate(s: dict, origin: dict[str, str]) -> None:
    """The frame rate (Hz) must not exceed the physics rate (Hz): a ConfigError naming the one
    of the two that was given (the rate when both were)."""
    rate, physics = s["rate"], s["physics_rate"]
    if rate <= physics:
        return
    if "rate" in origin or "physics_rate" not in origin:
        raise ConfigError(origin.get("rate", "mavhil sitl"), "rate",
                          f"must be ≤ physics_rate ({physics:g} Hz), got {rate!r}")
    raise ConfigError(origin["physics_rate"], "physics_rate",
                      f"must be ≥ rate ({rate:g} Hz), got {physics!r}")


def channel_dict(s: dict, direction: str) -> dict:
    out = {}
    for name, (key, _, scale, _) in IMPAIRMENTS.items():
        flag = name.replace("-", "_")
        value = s.get(f"{direction}_{flag}")
        if value is None:
            value = s.get(flag)
        if value is None:
            continue
        if name == "baud":  # whole bit/s, 0 = unlimited (ChannelConfig wants an int or None)
            out[key] = int(value) if value else None
            continue
        out[key] = value * scale
    return out


@dataclass
class Sitl:
    """Everything ``mavhil sitl`` runs, built from settings (also used by ``mavhil up``/``fly``)."""

    server: object
    endpoint: object
    links: list

    def close(self) -> None:
        for link in self.links:
            link.close()


def build(s: dict) -> Sitl:
    """What ``mavhil sitl`` runs, from its checked settings, through the composition root."""
    spec = PlantSpec(airframe=s["airframe"], sensors=s["sensors"], physics_rate=s["physics_rate"],
                     rate=s["rate"], up=ChannelConfig(**channel_dict(s, "up")),
                     down=ChannelConfig(**channel_dict(s, "down")),
                     command_timeout_s=s["command_timeout_s"], seed=s["seed"],
                     protocol=s["protocol"], report_latency=s["report_latency"],
                     on_command_loss=s["on_command_loss"],
                     utc_start_usec=s["utc_start_usec"], compiled=s["clock"] == "lockstep")
    signing = Signing.from_key_file(s["signing_key"]) if s["signing_key"] else None
    link = open_link(s["link"], source_system=1, source_component=1, signing=signing,
                     tlog=s["tlog"], timesync_period_s=None)
    links = [link]
    try:
        rig = build_plant(spec, link.codec)
        truth = None
        if s["truth"]:
            truth = open_link(s["truth"], source_system=1, source_component=1,
                              timesync_period_s=None, stats=False)
            links.append(truth)
    except BaseException:
        for opened in links:
            opened.close()
        raise
    server = build_server(rig, link, truth=truth, clock=s["clock"], speed=s["speed"],
                          lockstep_timeout_s=s["lockstep_timeout_s"], duration_s=s["duration_s"],
                          spin_s=s["spin_ms"] * 1e-3)
    return Sitl(server, rig.endpoint, links)


def run(args: argparse.Namespace) -> int:
    s = settings(args)
    sitl = build(s)
    try:
        stats = sitl.server.run()
    except KeyboardInterrupt:
        stats = sitl.server.stats
    finally:
        sitl.close()
    if not s["quiet"]:
        print(summary(sitl, stats), file=sys.stderr)
    return 0


def summary(sitl: Sitl, stats) -> str:
    ep = sitl.endpoint.stats
    med, p99, mx = ep.latency_summary()
    t = sitl.endpoint.t
    lines = [
        f"plant time {t:.2f} s in {stats.wall_s:.2f} s wall "
        f"({t / stats.wall_s if stats.wall_s else math.inf:.1f}× real time), {stats.frames} frames",
        f"setpoints applied {ep.commands_applied}, refused {ep.commands_refused}, "
        f"stale {ep.commands_stale}, motor cuts {ep.timeouts}, lockstep timeouts "
        f"{stats.lockstep_timeouts}",
        f"loop latency median {med * 1e3:.1f} ms, p99 {p99 * 1e3:.1f} ms, max {mx * 1e3:.1f} ms",
    ]
    refused = sitl.endpoint.rejections.summary()
    lines.append(f"refused on the link: {refused.partition(': ')[2] or 'nothing'}")
    for kind, when, text in ((k, t_, x) for t_, k, x in sitl.endpoint.plant.events):
        lines.append(f"event {when:.2f} s {kind}: {text}")
    return "\n".join(lines)
