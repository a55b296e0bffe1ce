"""``mavhil latency SCENARIO --sweep latency-ms=0:200:20``: how the loop degrades as the radio
gets worse.

Flies SCENARIO (a TOML file or a bundled name; default ``latency-hover``) once per value of one
vehicle-link impairment — ``latency-ms``, ``jitter-ms``, ``loss``, ``burst-ms``, ``baud`` (grid
``START:STOP:STEP`` or a list ``V1,V2,…``) — with the companion's delay compensation on, off or
both, in lockstep over loopback UDP (``--in-process``: without sockets), and prints a table of
max tilt, attitude RMS error, settling time, last-segment RMS, crash, measured loop latency
and frames lost against the swept value, each flight's verdict (ok / degraded / unstable:
testbed/latency.py defines them) and where the loop degrades and goes unstable.
``--json`` prints one JSON object instead; ``--plot out.png`` draws the metrics (matplotlib).
"""

from __future__ import annotations

import argparse
import math
import sys

from mavhil.config import flag_type
from testbed.fly_cli import (add_companion_arguments, check_outputs, companion_overrides,
                             report_out, require_matplotlib)
from testbed.latency import (Thresholds, parse_setting, parse_sweep, run_sweep, sweep_table,
                             to_json)
from testbed.plots import readable_axis
from testbed.scenario import load_scenario

__all__ = ["add_arguments", "run", "plot"]

COMPENSATION = {"on": (True,), "off": (False,), "both": (True, False)}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", default="latency-hover", metavar="SCENARIO",
                   help="scenario TOML file or bundled name")
    p.add_argument("--sweep", required=True, metavar="NAME=GRID",
                   help="the impairment and its values: latency-ms=0:200:20, jitter-ms=…, "
                        "loss=0:0.4:0.05, burst-ms=…, baud=9600,19200,57600,115200")
    p.add_argument("--compensation", choices=tuple(COMPENSATION), default="both",
                   help="the companion's delay compensation")
    p.add_argument("--direction", choices=("both", "up", "down"), default="both",
                   help="which way the impairment applies (both = each way)")
    p.add_argument("--with", dest="fixed", action="append", default=[], metavar="NAME=VALUE",
                   help="a fixed impairment under the sweep, e.g. --with loss=0.2 for a "
                        "burst-ms sweep (repeatable)")
    p.add_argument("--unstable-rms", type=flag_type(gt=0.0, hi=90.0, unit="deg"), default=5.0,
                   metavar="DEG", help="tilt RMS error over the hold window (the last segment's "
                                       "second half) above which a flight is unstable, deg, "
                                       "in (0, 90]")
    p.add_argument("--unstable-alt", type=flag_type(gt=0.0, hi=100.0, unit="m"), default=0.2,
                   metavar="M", help="altitude oscillation (RMS about its trend over the last "
                                     "3 s) above which a flight is unstable, m, in (0, 100]")
    p.add_argument("--json", action="store_true", help="print the sweep as one JSON object")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="draw the metrics against the swept value (matplotlib)")
    p.add_argument("--in-process", action="store_true",
                   help="no sockets: plant, companion and ground station in one thread")
    add_companion_arguments(p)


def run(args: argparse.Namespace) -> int:
    sweep = parse_sweep(args.sweep)
    fixed = tuple(parse_setting(x) for x in args.fixed)
    if any(p.name == sweep.parameter.name for p, _ in fixed):
        print(f"mavhil latency: --with {sweep.parameter.name} conflicts with the sweep",
              file=sys.stderr)
        return 2
    if args.plot:
        require_matplotlib("latency")  # fail before flying, not after
    check_outputs(args)
    sc = companion_overrides(load_scenario(args.scenario), args)
    comp = COMPENSATION[args.compensation]
    total = len(sweep.values) * len(comp)
    done = [0]
    show = sys.stderr.isatty()

    def on_point(pt) -> None:
        done[0] += 1
        if show:
            sys.stderr.write(f"\rlatency {sc.name}: {done[0]}/{total} flights "
                             f"({sweep.parameter.name}={pt.value:g}, "
                             f"compensation {'on' if pt.compensation else 'off'}: "
                             f"{pt.verdict})\033[K")
            sys.stderr.flush()

    result = run_sweep(sc, sweep, compensation=comp, direction=args.direction, fixed=fixed,
                       thresholds=Thresholds(unstable_rms_deg=args.unstable_rms,
                                             unstable_alt_m=args.unstable_alt),
                       in_process=args.in_process, on_point=on_point)
    if show:
        sys.stderr.write("\n")
    report_out(args, lambda: to_json(result), lambda: sweep_table(result),
               lambda: plot(result, args.plot))
    return 0


def plot(result, path: str) -> None:
    """Max tilt, attitude RMS, last-segment RMS and settling time, and the measured loop
    latency, against the swept value; one line per compensation setting, unstable points
    crossed, degraded ones circled."""
    plt = require_matplotlib("latency")
    p = result.sweep.parameter
    panels = [("max_tilt_deg", "max tilt (deg)"), ("attitude_rms_deg", "attitude RMS error (deg)"),
              ("last_rms_deg", "last-segment tilt RMS (deg)"), ("settle_s", "settling time (s)"),
              ("latency_ms_p50", "loop latency median (ms)"), ("frames_lost", "frames lost")]
    fig, axes = plt.subplots(3, 2, figsize=(11, 10))
    for ax, (key, title) in zip(axes.flat, panels):
        for comp in (True, False):
            pts = result.series(comp)
            if not pts:
                continue
            pts = sorted(pts, key=lambda pt: pt.value)
            xs = [pt.value for pt in pts]
            ys = [pt.metrics.get(key, math.nan) for pt in pts]
            ys = [math.nan if y is None else float(y) for y in ys]
            label = f"compensation {'on' if comp else 'off'}"
            line, = ax.plot(xs, ys, "o-" if comp else "s--", label=label, ms=4)
            for x, y, pt in zip(xs, ys, pts):
                if pt.verdict in ("unstable", "error") and math.isfinite(y):
                    ax.plot([x], [y], "x", color="red", ms=10, mew=2)
                elif pt.verdict == "degraded" and math.isfinite(y):
                    ax.plot([x], [y], "o", mfc="none", color="orange", ms=10, mew=1.5)
        if key == "last_rms_deg":
            ax.axhline(result.thresholds.unstable_rms_deg, color="red", lw=0.8, ls=":",
                       label="unstable threshold")
        ax.set(title=title, xlabel=f"{p.name} ({p.unit})" if p.unit else p.name)
        if p.name == "baud":
            ax.set_xscale("symlog", linthresh=1000)
        if key == "latency_ms_p50":  # flat in lockstep: a readable band, no 1e-11 ticks
            readable_axis(ax, [y for line in ax.get_lines() for y in line.get_ydata()], 2.0)
        ax.grid(alpha=0.3)
    handles, labels = [], []
    for ax in axes.flat:  # one legend for the figure, below the panels, over no data
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8)
    fig.suptitle(f"{result.scenario.name}: {p.name} sweep ({result.direction}; red × unstable, "
                 f"orange ○ degraded)")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)
