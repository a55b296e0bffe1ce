"""``mavhil log FILE.tlog …``: what happened in a flight, from its tlogs (testbed/review.py).

Each file is a standard tlog (each message after its 8-byte µs timestamp), as the console,
the companion (``--tlog``) and the plant write, and ``mavhil up`` keeps in its session folder.
Prints a summary per file (duration, arming and modes, failsafes, take-off / landing / crash,
the maximum tilt, each sender's packet loss, the loop latency), or with ``--json`` one object
per line. ``--plot PNG`` draws each as ``mavhil fly --plot`` does: attitude against its
target, altitude against its target, motors, latency, the path; the arming and mode changes
marked on every panel, the legends outside the data. With several files, ``PNG`` gets each
file's name: ``review.png`` → ``review-console.png``. Exit status 2 for a file that cannot be
read or holds no MAVLink.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import mavhil  # noqa: F401  (MAVLINK20 before pymavlink)
from mavhil.dialect import DIALECT
from mavhil.errors import ConfigError
from testbed.fly_cli import require_matplotlib
from testbed.outputs import output_png
from testbed.plots import legend_outside, mark_times, readable_axis
from testbed.review import Review, review, summary_text, to_jsonable

__all__ = ["add_arguments", "run", "read_tlog", "plot_review", "plot_path_for"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("tlogs", nargs="+", metavar="FILE.tlog",
                   help="tlogs to review (a mavhil up session folder's *.tlog, or any)")
    p.add_argument("--json", action="store_true", help="one JSON object per file")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="draw attitude, altitude, motors, latency and the path (matplotlib); "
                        "with several files, one PNG each, named after the file")


def read_tlog(path: str | Path) -> list[tuple[float, object]]:
    """The (receive time s, message) pairs of a tlog, read in the dialect the links speak
    (mavhil/dialect.py); ConfigError when it cannot be read or holds no MAVLink message."""
    from pymavlink import mavutil

    path = Path(path)
    if path.is_dir():
        raise ConfigError(str(path), "tlog", f"is a folder: give its tlogs ({path}/*.tlog)")
    if not path.is_file():
        raise ConfigError(str(path), "tlog", "no such tlog")
    try:
        log = mavutil.mavlink_connection(str(path), dialect=DIALECT, notimestamps=False,
                                         robust_parsing=True)
    except OSError as exc:
        raise ConfigError(str(path), "tlog", f"cannot read: {exc}") from None
    out = []
    try:
        while True:
            msg = log.recv_match()
            if msg is None:
                break
            if msg.get_type() != "BAD_DATA":
                out.append((float(getattr(msg, "_timestamp", 0.0)), msg))
    finally:
        log.close()
    if not out:
        raise ConfigError(str(path), "tlog", "no MAVLink messages in it (not a tlog?)")
    return out


def plot_path_for(png: str, tlog: str, several: bool) -> str:
    if not several:
        return png
    p = Path(png)
    return str(p.with_name(f"{p.stem}-{Path(tlog).name.removesuffix('.tlog')}{p.suffix}"))


def run(args: argparse.Namespace) -> int:
    if args.plot:
        require_matplotlib("log")  # before reading anything
        args.plot = output_png(args.plot, "plot")
    several = len(args.tlogs) > 1
    for name in args.tlogs:
        r = review(read_tlog(name))
        if args.json:
            print(json.dumps(_finite(to_jsonable(r)) | {"file": name}))
        else:
            print(summary_text(r, name))
        if args.plot:
            png = plot_path_for(args.plot, name, several)
            plot_review(r, png, Path(name).name)
            if not args.json:
                print(f"  plot written to {png}")
    return 0


def _finite(obj):
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _xy(series: list) -> tuple[list, list]:
    return [t for t, _ in series], [v for _, v in series]


def mark_changes(ax, changes: list[dict], label: bool) -> None:
    """Arming and mode changes: the armed ones grey and named by the mode, disarming red."""
    mark_times(ax, [(c["t"], c["mode"]) for c in changes if c["armed"]], label)
    mark_times(ax, [(c["t"], "disarmed") for c in changes if not c["armed"]], label,
               color="#d62728")


def plot_review(r: Review, path: str, title: str = "") -> None:
    """The review's series in one figure (module docstring)."""
    plt = require_matplotlib("log")
    s = r.series
    fig = plt.figure(figsize=(13, 10))
    panels = []

    ax = fig.add_subplot(3, 2, 1)
    for name in ("roll", "pitch"):
        if name in s:
            ax.plot(*_xy(s[name]), label=name, lw=1)
        if name + "_target" in s:
            ax.plot(*_xy(s[name + "_target"]), "--", label=f"{name} target", lw=0.8)
    ax.set(title="attitude (deg)", xlabel="t (s)")
    panels.append(ax)

    ax = fig.add_subplot(3, 2, 2)
    if "altitude" in s:
        ax.plot(*_xy(s["altitude"]), label="altitude", lw=1)
    if "altitude_target" in s:
        ax.plot(*_xy(s["altitude_target"]), "--", label="target", lw=0.8)
    for e in r.events:
        ax.plot([e["t"]], [0.0], "x" if e["kind"] == "crash" else "v",
                color="red" if e["kind"] == "crash" else "green", label=e["text"])
    ax.set(title="altitude (m)", xlabel="t (s)")
    panels.append(ax)

    ax = fig.add_subplot(3, 2, 3)
    for name in sorted(k for k in s if k.startswith("motor")):
        ax.plot(*_xy(s[name]), label=name.replace("motor", "M"), lw=0.8)
    ax.set(title="motor commands (0..1)", xlabel="t (s)")
    panels.append(ax)

    ax = fig.add_subplot(3, 2, 4)
    if "latency_ms" in s:
        t, v = _xy(s["latency_ms"])
        ax.plot(t, v, lw=1, label=r.latency_name)
        readable_axis(ax, v, min_span=2.0)  # a flat latency: a 2 ms band, no 1e-11 ticks
    ax.set(title="loop latency (ms)", xlabel="t (s)")
    panels.append(ax)

    ax = fig.add_subplot(3, 2, 5)
    if "north" in s and "east" in s:
        ax.plot([v for _, v in s["east"]], [v for _, v in s["north"]], lw=1, label="path")
        ax.set_aspect("equal", adjustable="datalim")
    ax.set(title="path (m)", xlabel="east (m)", ylabel="north (m)")

    for i, ax in enumerate(panels):
        mark_changes(ax, r.changes, label=i < 2)
        legend_outside(ax)
    legend_outside(ax)
    fig.suptitle(f"{title} ({r.link} link, {r.duration_s:.0f} s, crashes {len(r.crashes)})")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
