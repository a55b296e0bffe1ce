"""``mavhil campaign SPEC.toml``: fly a campaign's flights on Dask; ``mavhil campaign report``.

``mavhil campaign SPEC.toml`` expands the campaign file (testbed/campaign/spec.py) into its
flights and flies those not yet in its results folder (``--out``, default
``campaign-results/NAME``) on an embedded LocalCluster, one single-threaded worker process
per core (``--workers N`` another count), or on the Dask cluster at ``--scheduler
tcp://HOST:8786``; a progress line shows the flights done, pass/fail counts and the time
left; rows are written batch by batch (testbed/campaign/runner.py), so Ctrl-C (or a killed
worker) loses no finished flight and the same command resumes. ``--slice NAME`` flies the
file's named slice, ``--sample N`` a spread of N flights, ``--list`` only prints the flights'
commands. Exit status 0 when every flight of the run passed, 1 when one did not (or was lost),
130 when interrupted, 2 for a bad file or flag.

``mavhil campaign report [RESULTS | SPEC.toml]`` (a campaign file: its flights only, of its
``--out`` folder; ``--slice``, ``--sample`` as when flying; a results folder: the flights of
the campaign that last ran there, as its ``campaign.json`` names it, while that file still
loads — the rows of flights whose scenario has changed since, kept from earlier runs, are left
out and counted, so a resumed campaign's figures are its own) prints the pass rates per axis
value, the failure kinds and the worst flights each with the command that flies it again alone
(testbed/campaign/report.py); ``--png FILE`` draws the pass rate over two axes (``--x``,
``--y``) and the distributions of the most failed metrics; ``--json`` prints the figures as
one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mavhil.errors import ConfigError
from testbed.outputs import output_png

__all__ = ["add_arguments", "run", "results_folder", "choose_flights"]

#: the report chart's axes by default (a campaign without one of them draws it as one level)
CHART_AXES = {"x": "controller", "y": "airframe"}

DEFAULT_ROOT = Path("campaign-results")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", metavar="SPEC.toml|report",
                   help="the campaign file to fly, or 'report' to report on one")
    p.add_argument("results", nargs="?", metavar="RESULTS",
                   help="report: a results folder or the campaign file (its --out default)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="results folder (default campaign-results/NAME)")
    p.add_argument("--scheduler", metavar="ADDR", default=None,
                   help="an existing Dask scheduler, tcp://HOST:8786 (default: an embedded "
                        "LocalCluster)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="the embedded cluster's worker processes (default: one per core)")
    p.add_argument("--slice", metavar="NAME", default=None, help="fly the file's named slice")
    p.add_argument("--sample", type=int, default=None, metavar="N",
                   help="fly a spread of N flights of the campaign (or of the slice)")
    p.add_argument("--list", action="store_true", help="print the flights' commands, fly none")
    p.add_argument("--batch", type=int, default=25, metavar="N",
                   help="write the results every N flights (and every 5 s)")
    p.add_argument("--png", metavar="FILE", default=None, help="report: draw the chart here")
    p.add_argument("--x", default=CHART_AXES["x"], metavar="AXIS", help="report: the chart's x")
    p.add_argument("--y", default=CHART_AXES["y"], metavar="AXIS", help="report: the chart's y")
    p.add_argument("--worst", type=int, default=10, metavar="N",
                   help="report: the N worst flights")
    p.add_argument("--json", action="store_true", help="report: the figures as JSON")


def results_folder(name: str, out: str | None) -> Path:
    return Path(out) if out else DEFAULT_ROOT / name


def choose_flights(spec, flights: list, slice_name: str | None, n: int | None) -> list:
    """The run's flights: all, the named slice (its includes, then its sample), then a
    spread of ``n`` of those."""
    from testbed.campaign.spec import sample, select

    if slice_name:
        sl = spec.slice(slice_name)
        chosen = {f.scenario_hash: f for f in select(flights, sl.include)}
        for f in sample(flights, spec, sl.sample) if sl.sample else ():
            chosen.setdefault(f.scenario_hash, f)
        flights = list(chosen.values())
    if n is not None:
        if n < 1:
            raise ConfigError("--sample", "sample", f"must be ≥ 1, got {n}")
        flights = sample(flights, spec, n)
    return flights


def run(args: argparse.Namespace) -> int:
    if args.spec == "report":
        return _report(args)
    if args.results:
        raise ConfigError(args.results, "results", "a second argument is only for "
                                                   "'mavhil campaign report'")
    from testbed.campaign.runner import cluster_client, run_campaign
    from testbed.campaign.spec import expand, load_campaign
    from testbed.campaign.table import ResultStore

    if args.batch < 1:
        raise ConfigError("--batch", "batch", f"must be ≥ 1, got {args.batch}")
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", "workers", f"must be ≥ 1, got {args.workers}")
    spec = load_campaign(args.spec)
    flights = choose_flights(spec, expand(spec), args.slice, args.sample)
    if args.list:
        for f in flights:
            print(f.command)
        print(f"{len(flights)} flights", file=sys.stderr)
        return 0
    folder = results_folder(spec.name, args.out)
    store = ResultStore(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "campaign.json").write_text(json.dumps(
        {"name": spec.name, "spec": str(Path(args.spec).resolve()), "slice": args.slice,
         "sample": args.sample, "flights": len(flights)}, indent=1) + "\n")
    where = args.scheduler or "an embedded LocalCluster"
    print(f"mavhil campaign: {spec.name}: {len(flights)} flights on {where}; results in "
          f"{folder}", file=sys.stderr)
    with cluster_client(args.scheduler, args.workers) as client:
        summary = run_campaign(flights, store, client, name=spec.name, batch_rows=args.batch)
    counts = summary.counts
    print(f"mavhil campaign: {summary.flown} flown now ({summary.recorded_before} recorded "
          f"before): pass {counts.get('pass', 0)}, fail {counts.get('fail', 0)}, crash "
          f"{counts.get('crash', 0)}, error {counts.get('error', 0)}, lost {len(summary.lost)}"
          f" in {summary.wall_s:.0f} s; report: mavhil campaign report {folder}",
          file=sys.stderr)
    for flight, why in summary.lost:
        print(f"  lost (flown again by the next run): {flight.command}: {why}",
              file=sys.stderr)
    if summary.interrupted:
        print("mavhil campaign: interrupted; the same command resumes", file=sys.stderr)
        return 130
    if not summary.lost and store.done() >= {f.scenario_hash for f in flights}:
        store.compact()
    bad = sum(counts.get(k, 0) for k in ("fail", "crash", "error")) + len(summary.lost)
    return 1 if bad else 0


def _report(args: argparse.Namespace) -> int:
    from testbed.campaign.report import axis_names, draw, report_json, report_text
    from testbed.campaign.table import ResultStore

    target = args.results
    if not target:
        raise ConfigError("report", "results", "give a results folder or the campaign file")
    if args.worst < 0:
        raise ConfigError("--worst", "worst", f"must be ≥ 0, got {args.worst}")
    if args.png:
        args.png = output_png(args.png, "png")
    folder = Path(target)
    wanted = None  # a campaign file: its flights only (a folder may hold others, of old runs)
    if folder.suffix == ".toml" or folder.is_file():
        spec, wanted = _flights_of(folder, args.slice, args.sample)
        folder = results_folder(spec.name, args.out)
    if not (folder / "flights").is_dir():
        raise ConfigError(str(folder), "results", "no campaign results here (a folder with "
                                                  "flights/part-*.parquet)")
    rows = ResultStore(folder).read().to_pylist()
    superseded = 0
    if wanted is None:
        wanted = _last_run_flights(folder)
        if wanted is not None:
            superseded = sum(1 for r in rows if r["scenario_hash"] not in wanted)
    if wanted is not None:
        rows = [r for r in rows if r["scenario_hash"] in wanted]
        if superseded and not args.json:
            print(f"{superseded} rows of earlier runs left out: their flights are no longer "
                  f"the campaign's (a scenario or the campaign file changed since)")
        if len(rows) != len(wanted) and not args.json:
            print(f"{len(rows)} of the campaign's {len(wanted)} flights are recorded")
    if args.png:
        for flag in ("x", "y"):  # an axis asked for; the default may be one the flights lack
            if getattr(args, flag) not in (*axis_names(rows), CHART_AXES[flag]):
                raise ConfigError(f"--{flag}", flag, f"no such axis: {getattr(args, flag)!r}; "
                                                     f"choose one of {', '.join(axis_names(rows))}")
        draw(rows, args.png, args.x, args.y)
    if args.json:
        from testbed.score import to_jsonable

        print(json.dumps(to_jsonable(report_json(rows, args.worst))))
    else:
        planned = _planned(folder)
        if wanted is None and planned is not None and planned != len(rows):
            print(f"{len(rows)} of the {planned} flights of the last run are recorded")
        print(report_text(rows, args.worst))
        if args.png:
            print(f"chart written to {args.png}")
    return 0


def _flights_of(path, slice_name: str | None, sample: int | None) -> tuple:
    """``(the campaign file at path, the scenario hashes of the flights it flies now)`` with
    that slice or sample."""
    from testbed.campaign.spec import expand, load_campaign

    spec = load_campaign(path)
    return spec, {f.scenario_hash for f in choose_flights(spec, expand(spec), slice_name, sample)}


def _last_run_flights(folder: Path) -> set[str] | None:
    """The scenario hashes of the flights the campaign that last ran in ``folder`` flies now
    (its ``campaign.json``: the file, slice and sample), or None when that cannot be said (no
    record, or its campaign file is gone or no longer loads): then every row counts."""
    try:
        run = json.loads((folder / "campaign.json").read_text())
        return _flights_of(run["spec"], run.get("slice"), run.get("sample"))[1]
    except (OSError, ValueError, KeyError, TypeError, ConfigError):
        return None


def _planned(folder: Path) -> int | None:
    try:
        return int(json.loads((folder / "campaign.json").read_text())["flights"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
