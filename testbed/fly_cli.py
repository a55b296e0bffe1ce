"""``mavhil fly SCENARIO``: a scripted, deterministic flight, scored against its criteria.

SCENARIO is a TOML file or the name of a bundled one (``mavhil fly --list``); ``--override
PATH=VALUE`` sets any of its fields first (testbed/overrides.py: how a campaign's flight is
flown again alone). The plant, the
companion and a scripted ground station run in lockstep over loopback UDP (``--in-process``:
the same without sockets); the flight is scored from the plant's truth (testbed/
score.py) and printed as a table, or with ``--json`` as one JSON object whose top-level
``"passed"`` is the verdict. Exit status 0 when the criteria pass, 1 when they fail.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from companion import registry
from mavhil.errors import ConfigError
from mavhil.geometry import quat_to_euler
from testbed.outputs import output_png
from testbed.overrides import parse_override
from testbed.plots import legend_outside, mark_times, readable_axis
from testbed.run import run_scenario
from testbed.scenario import bundled_scenarios, load_scenario, with_companion
from testbed.score import (altitude_targets, references, score, segments, summary_table,
                           to_jsonable)

__all__ = ["add_arguments", "run", "plot", "check_outputs", "add_override_argument",
           "overrides_of"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", metavar="SCENARIO",
                   help="scenario TOML file or bundled name")
    p.add_argument("--list", action="store_true", help="list the bundled scenarios and exit")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--in-process", action="store_true",
                   help="no sockets: plant, companion and ground station in one thread")
    p.add_argument("--tlog", metavar="DIR", default=None,
                   help="keep the MAVLink logs of every link in DIR")
    add_override_argument(p)
    add_companion_arguments(p)
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="draw attitude, altitude, motors, latency and the path (matplotlib)")


def run(args: argparse.Namespace) -> int:
    if args.list:
        scenarios = [(name, load_scenario(name)) for name in bundled_scenarios()]
        if args.json:  # one object: name → duration, description, airframe, law, estimator
            print(json.dumps({name: {"duration_s": sc.duration_s, "description": sc.description,
                                     "airframe": sc.vehicle.airframe,
                                     "controller": sc.companion.controller,
                                     "estimator": sc.companion.estimator}
                              for name, sc in scenarios}))
            return 0
        for name, sc in scenarios:
            print(f"{name:<24} {sc.duration_s:>5g} s  {sc.description}")
        return 0
    if not args.scenario:
        print("mavhil fly: give a SCENARIO (file or bundled name) or --list", file=sys.stderr)
        return 2
    if args.plot:
        require_matplotlib()  # fail before flying, not after
    check_outputs(args)
    sc = companion_overrides(load_scenario(args.scenario, overrides_of(args)), args)
    result = run_scenario(sc, in_process=args.in_process, tlog_dir=args.tlog,
                          progress=sys.stderr.isatty())
    report = score(result)
    report_out(args, lambda: to_jsonable(report), lambda: summary_table(report),
               lambda: plot(result, args.plot))
    return 0 if report["passed"] else 1


def add_override_argument(p: argparse.ArgumentParser) -> None:
    """``--override PATH=VALUE``, repeatable: set a field of the scenario file first."""
    p.add_argument("--override", action="append", default=[], metavar="PATH=VALUE",
                   help="set a field of the scenario before it is read, e.g. "
                        "vehicle.mass_scale=1.2, link.up.latency_ms=60, seed=3, "
                        "'disturbance[0].axis=[0, 1, 0]' (TOML values; a bare word is a "
                        "string); repeatable, applied in order (testbed/overrides.py)")


def overrides_of(args: argparse.Namespace) -> list:
    """The (PATH, value) pairs of the ``--override`` flags; ConfigError for a malformed one."""
    return [parse_override(text) for text in getattr(args, "override", None) or ()]


def add_companion_arguments(p: argparse.ArgumentParser) -> None:
    """``--controller`` and ``--estimator``: another law or estimator than the scenario's."""
    p.add_argument("--controller", metavar="LAW", default=None,
                   help="fly with another control law: a bundled name (a quadrotor: "
                        f"{', '.join(registry.ATTITUDE_LAWS)}; the tri-rotor: "
                        f"{', '.join(registry.POSE_LAWS)}), an installed "
                        f"{registry.CONTROLLER_GROUP} entry point, or module:factory")
    p.add_argument("--estimator", metavar="NAME", default=None,
                   help=f"fly with another estimator: {', '.join(registry.ESTIMATORS)}, an "
                        f"installed {registry.ESTIMATOR_GROUP} entry point, or module:factory")


def companion_overrides(sc, args: argparse.Namespace):
    """The scenario with the ``--controller`` / ``--estimator`` given, checked for its
    airframe before anything flies."""
    for key in ("controller", "estimator"):
        if getattr(args, key, None):
            sc = with_companion(sc, key, getattr(args, key))
    return sc


def check_outputs(args: argparse.Namespace) -> None:
    """``--plot PNG`` in a folder that exists, ``--tlog DIR`` a folder (made now if missing):
    a ConfigError naming the flag before anything flies, not a traceback after."""
    if getattr(args, "plot", None):
        args.plot = output_png(args.plot, "plot")
    tlog = getattr(args, "tlog", None)
    if tlog:
        try:
            Path(tlog).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            problem = ("is a file, not a folder" if isinstance(exc, FileExistsError)
                       else (exc.strerror or str(exc)).lower())
            raise ConfigError(tlog, "tlog", problem) from None


def report_out(args: argparse.Namespace, jsonable, table, draw) -> None:
    """What ``mavhil fly`` and ``mavhil latency`` print: with ``--json`` the object
    ``jsonable()`` as one line, else the text ``table()``; with ``--plot PATH`` ``draw()``
    makes the chart there, and (without --json) it says so."""
    print(json.dumps(jsonable()) if args.json else table())
    if args.plot:
        try:
            draw()
        except OSError as exc:  # the folder went away, the disk filled: said, not a traceback
            raise ConfigError(args.plot, "plot", (exc.strerror or str(exc)).lower()) from None
        if not args.json:
            print(f"plot written to {args.plot}")


def require_matplotlib(command: str = "fly"):
    """matplotlib.pyplot on the Agg back end, or a SystemExit that says how to install it."""
    try:
        import matplotlib
    except ImportError:
        raise SystemExit(f"mavhil {command} --plot needs matplotlib: "
                         "pip install 'mavhil[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot(result, path: str) -> None:
    """Attitude and altitude against their targets, motor commands, latency, the 3-D path
    (with a ``[trajectory]``, its reference path and attitude dashed); the segments marked on
    every time axis, the legends beside the data (testbed/plots.py)."""
    plt = require_matplotlib()
    log = result.log
    t = np.asarray(log.t)
    eul = np.degrees([quat_to_euler(q) for q in log.q_wb])
    p = np.asarray(log.p_w)
    refs = references(result, t)
    fig = plt.figure(figsize=(13, 10))
    marks = [(t0, name) for name, t0, _ in segments(result)][1:]  # not "start" at 0
    timed = []
    ax = fig.add_subplot(3, 2, 1)
    for i, name in enumerate(("roll", "pitch", "yaw")):
        ax.plot(t, eul[:, i], label=name)
    if log.targets:
        tt = np.asarray([x[0] for x in log.targets])
        te = np.degrees([quat_to_euler(x[1]) for x in log.targets])
        for i, name in enumerate(("roll", "pitch", "yaw")):
            ax.plot(tt, te[:, i], "--", label=f"{name} target")
    if refs is not None:
        for i, name in enumerate(("roll", "pitch", "yaw")):
            ax.plot(t, np.degrees(refs[1][:, i]), ":", label=f"{name} reference")
    ax.set(title="attitude (deg)", xlabel="t (s)")
    timed.append(ax)
    ax = fig.add_subplot(3, 2, 2)
    ax.plot(t, -p[:, 2], label="altitude")
    ax.plot(t, altitude_targets(result, t), "--", label="target")
    ax.set(title="altitude (m)", xlabel="t (s)")
    timed.append(ax)
    ax = fig.add_subplot(3, 2, 3)
    m = np.asarray(log.motors)
    for i in range(m.shape[1]):
        ax.plot(t, m[:, i], label=f"u{i}")
    ax.set(title="motor commands", xlabel="t (s)")
    timed.append(ax)
    ax = fig.add_subplot(3, 2, 4)
    lat = np.asarray(log.latency) * 1e3
    ax.plot(t, lat)
    readable_axis(ax, lat.tolist(), min_span=2.0)  # a lockstep latency is flat: a 2 ms band
    ax.set(title="loop latency (ms)", xlabel="t (s)")
    timed.append(ax)
    ax = fig.add_subplot(3, 2, 5, projection="3d")
    ax.plot(p[:, 1], p[:, 0], -p[:, 2], label="flown")
    if refs is not None:
        r = refs[0]
        ax.plot(r[:, 1], r[:, 0], -r[:, 2], "--", label="reference")
        ax.legend(fontsize=7)
    ax.set(title="path", xlabel="east (m)", ylabel="north (m)", zlabel="up (m)")
    for i, a in enumerate(timed):
        mark_times(a, marks, label=i < 2)
        legend_outside(a)
    fig.suptitle(f"{result.scenario.name} ({result.transport})")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
