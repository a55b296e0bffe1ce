"""One campaign flight on a worker: fly it in-process, score it, and make its result row.

Flights are flown in-process (testbed/run.py ``in_process=True``): in lockstep a flight is
the same bit for bit in-process as over UDP (tests/campaign checks it on a campaign flight),
and in-process it takes one core and no sockets or child process, so one single-threaded
worker per core keeps every core busy and a worker can be any process a cluster gives
(a Dask worker's process is a daemon, which may not start the UDP flight's companion child).

The row (:func:`flight_row`), one per flight, flat: the flight's identity (``flight_id``,
``campaign``, ``family``, ``base``, ``seed``, ``scenario_hash``, ``code_version``, ``worker``),
each axis's value in a column of its name (a string or a number; a list as JSON text) and
all of them as JSON (``axes``), the ``overrides`` (JSON) and the ``command`` that flies it
again alone; every scored metric (testbed/score.py) in a column named as a criterion names it
(``flight.crashed``, ``recover.tilt.settling_time_s``; a number, or a boolean); the verdict:
``passed`` (the scenario's criteria), ``verdict`` (``pass`` | ``fail`` | ``crash`` | ``error``:
a crash whatever the criteria say, an error when the flight could not run, with its message
in ``error``), ``failed`` (the failed checks' metrics, comma-separated), ``criteria``
(JSON: each check's metric, value, limit and result: the scenario's criteria, the take-off
check testbed/score.py adds to a timeline with a take-off, and :data:`UNSTABLE` with the
verdict rule's reasons when it found the flight unstable), ``worst_criterion`` and
``worst_margin`` (the criterion furthest from its limit, :func:`margin`), ``wall_s``.
"""

from __future__ import annotations

import functools
import itertools
import json
import math
import os
import socket
import subprocess
import time
import traceback
from importlib import metadata
from pathlib import Path
from typing import Any

from testbed.campaign.spec import Flight

__all__ = ["fly_flight", "flight_row", "error_row", "margin", "code_version", "warm_up",
           "VERDICTS", "IDENTITY", "UNSTABLE"]

VERDICTS = ("pass", "fail", "crash", "error")
#: the check a flight the verdict rule calls unstable fails, whatever its criteria say
UNSTABLE = "verdict.unstable"
#: the columns every row has besides its axes and metrics
IDENTITY = ("flight_id", "campaign", "family", "base", "seed", "scenario_hash", "code_version",
            "worker", "axes", "overrides", "command", "verdict", "passed", "failed", "criteria",
            "worst_criterion", "worst_margin", "error", "wall_s")


@functools.cache
def code_version() -> str:
    """``git describe --always --dirty --tags`` of the source tree this process runs, when it
    is a git checkout; else the installed package's version."""
    root = Path(__file__).resolve().parents[2]
    if (root / ".git").exists():
        try:
            out = subprocess.run(["git", "-C", str(root), "describe", "--always", "--dirty",
                                  "--tags"], capture_output=True, text=True, timeout=10)
            if out.returncode == 0 and out.stdout.strip():
                return out.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            pass
    try:
        return f"mavhil {metadata.version('mavhil')}"
    except metadata.PackageNotFoundError:
        return "unknown"


def margin(check: dict) -> float:
    """How far a criterion's value is inside its limit, relative to it: (max − v)/|max| or
    (v − min)/|min| (the smaller of both; |limit| below 1e-9 counts as 1), ≥ 0 when it passes;
    an ``equals`` criterion (or a check the scenario did not write: the take-off's, the
    verdict rule's) 0 passed, −1 failed; a value that is missing or NaN (a settling
    time never reached) −∞."""
    v, c = check["value"], check["criterion"]
    if c is None or c.equals is not None:
        return 0.0 if check["passed"] else -1.0
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return -math.inf
    out = math.inf
    if c.max is not None:
        out = min(out, (c.max - v) / max(abs(c.max), 1e-9))
    if c.min is not None:
        out = min(out, (v - c.min) / max(abs(c.min), 1e-9))
    return float(out)


def _cell(value: Any) -> Any:
    """An axis value as a table cell: a string or a number as it is, a list as JSON text."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        return value
    return json.dumps(value)


def _metric(value: Any) -> Any:
    if isinstance(value, bool) or value is None:
        return value
    if isinstance(value, (int, float)):
        return float(value)
    return None


def _metrics(report: dict) -> dict[str, Any]:
    """Every scored number as ``flight.NAME`` and ``SEGMENT.SIGNAL.METRIC``."""
    out = {f"flight.{k}": _metric(v) for k, v in report["flight"].items()}
    for seg, signals in report["segments"].items():
        for sig, metrics in signals.items():
            if isinstance(metrics, dict):
                for k, v in metrics.items():
                    out[f"{seg}.{sig}.{k}"] = _metric(v)
    return out


def _identity(flight: Flight) -> dict[str, Any]:
    row = {"flight_id": flight.flight_id, "campaign": flight.campaign, "family": flight.family,
           "base": flight.base, "seed": flight.seed, "scenario_hash": flight.scenario_hash,
           "code_version": code_version(), "worker": f"{socket.gethostname()}:{os.getpid()}",
           "axes": json.dumps(dict(flight.axes)), "overrides": json.dumps(flight.overrides),
           "command": flight.command}
    for name, value in flight.axes:
        row[name] = _cell(value)
    return row


def flight_row(flight: Flight, report: dict, criteria, wall_s: float) -> dict[str, Any]:
    """The row of a flown flight from its score (testbed/score.py) and the scenario's
    criteria (Criterion objects, in the report's order)."""
    checks = [{**c, "criterion": crit} for c, crit in
              itertools.zip_longest(report["criteria"], criteria)]
    if report.get("verdict") == "unstable":
        checks.append({"metric": UNSTABLE, "value": "; ".join(report["verdict_reasons"]),
                       "limit": "stable (testbed/verdict.py)", "passed": False,
                       "criterion": None})
    margins = [margin(c) for c in checks]
    worst = min(range(len(checks)), key=margins.__getitem__) if checks else None
    crashed = bool(report["flight"]["crashed"])
    row = _identity(flight)
    row.update({
        "verdict": "crash" if crashed else "pass" if report["passed"] else "fail",
        "passed": bool(report["passed"]),
        "failed": ",".join(c["metric"] for c in checks if not c["passed"]),
        "criteria": json.dumps([{"metric": c["metric"], "value": _json_number(c["value"]),
                                 "limit": c["limit"], "passed": c["passed"]} for c in checks]),
        "worst_criterion": checks[worst]["metric"] if worst is not None else "",
        "worst_margin": margins[worst] if worst is not None else math.inf,
        "error": "", "wall_s": wall_s})
    row.update(_metrics(report))
    return row


def _json_number(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def error_row(flight: Flight, exc: BaseException, wall_s: float) -> dict[str, Any]:
    """The row of a flight that could not run: verdict ``error``, the exception's last lines."""
    row = _identity(flight)
    text = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    row.update({"verdict": "error", "passed": False, "failed": "", "criteria": "[]",
                "worst_criterion": "", "worst_margin": -math.inf, "error": text[-2000:],
                "wall_s": wall_s})
    return row


def fly_flight(flight: Flight) -> dict[str, Any]:
    """Fly one flight in-process and return its row; never raises for the flight's own
    failure (that is an ``error`` row)."""
    from testbed.run import run_scenario
    from testbed.score import score

    t0 = time.monotonic()
    try:
        sc = flight.scenario()
        report = score(run_scenario(sc, in_process=True))
        return flight_row(flight, report, sc.criteria, time.monotonic() - t0)
    except Exception as exc:  # the flight's own failure: recorded, the campaign goes on
        return error_row(flight, exc, time.monotonic() - t0)


def warm_up() -> str:
    """Import what a flight needs and fly a 0.1 s one (``client.run(warm_up)`` before timing
    a cluster: a worker's first flight pays the imports); returns the code version."""
    from testbed.run import run_scenario
    from testbed.scenario import load_scenario
    from testbed.score import score

    score(run_scenario(load_scenario("pi4-recovery", [("duration_s", 0.1)]), in_process=True))
    return code_version()
