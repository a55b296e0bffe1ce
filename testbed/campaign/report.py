"""What a campaign found: pass rates per axis value, the worst flights and how to fly each
again, the kinds of failure, and a chart.

From the rows of the results table (testbed/campaign/table.py, one per flight):

- **pass rates** per value of the family and of every axis (and the seed): flights, passed,
  crashed, errors, pass %; an axis of numbers with more than :data:`MAX_LEVELS` distinct
  values (a uniform draw) in :data:`BINS` equal bins ``[lo, hi)`` (the last closed);
- **worst flights**: errors first, then crashes, then failures, each group by its worst
  criterion's margin (testbed/campaign/fly.py ``margin``: −∞ for a settling never reached),
  each with its failed criteria (value against limit) and the command that flies it alone;
- **failure kinds**: per family, how many flights failed each criterion;
- **chart** (matplotlib, PNG): the pass rate over two axes as a grid of cells (flights and
  pass % in each), and the distribution of the most often failed criteria's metrics over
  every flight that has them (within the limit and beyond it, stacked), with the limit drawn
  and the flights that never reached a value (a settling never reached) counted.
"""

from __future__ import annotations

import json
import math
from collections import Counter, defaultdict
from typing import Any

__all__ = ["pass_rates", "worst_flights", "failure_kinds", "axis_names", "report_text",
           "report_json", "draw", "MAX_LEVELS", "BINS"]

MAX_LEVELS = 8
BINS = 5
SEVERITY = {"error": 0, "crash": 1, "fail": 2, "pass": 3}


def axis_names(rows: list[dict]) -> list[str]:
    """``family``, every axis the rows name (in first-seen order), then ``seed``."""
    names: list[str] = []
    for r in rows:
        for name in json.loads(r.get("axes") or "{}"):
            if name not in names:
                names.append(name)
    return ["family", *names, "seed"]


def _levels(rows: list[dict], axis: str) -> tuple[list, Any]:
    """The axis's levels in order and a function row → level (None when the row has none)."""
    values = [r.get(axis) for r in rows if r.get(axis) is not None]
    numeric = axis != "seed" and values and all(isinstance(v, (int, float)) for v in values)
    distinct = sorted(set(values), key=lambda v: (str(type(v)), v))
    if not numeric or len(distinct) <= MAX_LEVELS:
        return distinct, lambda r: r.get(axis)
    lo, hi = min(values), max(values)
    width = (hi - lo) / BINS
    edges = [lo + i * width for i in range(BINS + 1)]
    labels = [f"[{edges[i]:.3g}, {edges[i + 1]:.3g}{']' if i == BINS - 1 else ')'}"
              for i in range(BINS)]

    def level(r):
        v = r.get(axis)
        if v is None:
            return None
        return labels[min(BINS - 1, int((v - lo) / width))]
    return labels, level


def pass_rates(rows: list[dict], axis: str) -> list[dict]:
    """Per level of ``axis``: flights, passed, crashed, errors and the pass rate (%)."""
    levels, level = _levels(rows, axis)
    out = []
    for lv in levels:
        group = [r for r in rows if level(r) == lv]
        n = len(group)
        passed = sum(r["verdict"] == "pass" for r in group)
        out.append({"axis": axis, "value": lv, "flights": n, "passed": passed,
                    "crashed": sum(r["verdict"] == "crash" for r in group),
                    "errors": sum(r["verdict"] == "error" for r in group),
                    "pass_pct": 100.0 * passed / n if n else math.nan})
    return out


def _badness(r: dict) -> tuple:
    m = r.get("worst_margin")
    return (SEVERITY.get(r["verdict"], 3), m if m is not None else math.inf, r["flight_id"])


def worst_flights(rows: list[dict], n: int = 10) -> list[dict]:
    """The ``n`` worst flights that did not pass (see the module docstring)."""
    bad = [r for r in rows if r["verdict"] != "pass"]
    return sorted(bad, key=_badness)[:n]


def failure_kinds(rows: list[dict]) -> list[tuple[str, str, int, int]]:
    """(family, criterion metric, flights that failed it, flights of the family), most
    failed first; errors as the metric ``error``."""
    failed: Counter = Counter()
    flights = Counter(r["family"] for r in rows)
    for r in rows:
        if r["verdict"] == "error":
            failed[(r["family"], "error")] += 1
        for metric in filter(None, (r.get("failed") or "").split(",")):
            failed[(r["family"], metric)] += 1
    return [(fam, metric, k, flights[fam]) for (fam, metric), k in
            sorted(failed.items(), key=lambda kv: (-kv[1], kv[0]))]


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _failed_text(r: dict) -> str:
    if r["verdict"] == "error":
        return (r.get("error") or "").splitlines()[-1] if r.get("error") else "error"
    parts = [f"{c['metric']} = {_fmt(c['value'])} (want {c['limit']})"
             for c in json.loads(r.get("criteria") or "[]") if not c["passed"]]
    return "; ".join(parts)


def _axes_text(r: dict) -> str:
    axes = json.loads(r.get("axes") or "{}")
    return ", ".join(f"{k}={json.dumps(v) if not isinstance(v, str) else v}"
                     for k, v in axes.items())


def report_text(rows: list[dict], worst: int = 10, kinds: int = 15) -> str:
    """The report as text (module docstring)."""
    if not rows:
        return "no flights recorded"
    total = len(rows)
    verdicts = Counter(r["verdict"] for r in rows)
    names = ", ".join(sorted({r["campaign"] for r in rows}))
    versions = ", ".join(sorted({r["code_version"] for r in rows}))
    lines = [f"campaign {names}: {total} flights, {verdicts['pass']} passed "
             f"({100.0 * verdicts['pass'] / total:.1f} %), {verdicts['fail']} failed, "
             f"{verdicts['crash']} crashed, {verdicts['error']} errors (code {versions})", ""]
    for axis in axis_names(rows):
        rates = pass_rates(rows, axis)
        if len(rates) < 2 and axis != "family":
            continue
        if len(rates) > 4 * MAX_LEVELS:  # a drawn vector: no two alike
            lines += [f"{axis}: {len(rates)} values, each its own (a drawn vector): see the "
                      f"table", ""]
            continue
        lines.append(f"{axis:<28}{'flights':>8}{'pass %':>8}{'crash':>7}{'error':>7}")
        for x in rates:
            lines.append(f"  {_fmt(x['value'])[:26]:<26}{x['flights']:>8}"
                         f"{x['pass_pct']:>8.1f}{x['crashed']:>7}{x['errors']:>7}")
        lines.append("")
    found = failure_kinds(rows)
    if found:
        lines.append("failure kinds (family, criterion: flights that failed it / flights)")
        for fam, metric, k, n in found[:kinds]:
            lines.append(f"  {fam:<16} {metric:<44} {k:>5} / {n}")
        lines.append("")
    bad = worst_flights(rows, worst)
    if bad:
        lines.append(f"worst {len(bad)} flights")
        for i, r in enumerate(bad, 1):
            lines.append(f"{i:>3}. {r['verdict'].upper()} {r['family']} (seed {r['seed']}, "
                         f"{r['flight_id']}): {_axes_text(r)}")
            lines.append(f"     {_failed_text(r)}")
            lines.append(f"     {r['command']}")
    return "\n".join(lines)


def report_json(rows: list[dict], worst: int = 10) -> dict:
    """The report's figures as one JSON-able object."""
    verdicts = Counter(r["verdict"] for r in rows)
    return {"flights": len(rows), "verdicts": dict(verdicts),
            "pass_pct": 100.0 * verdicts["pass"] / len(rows) if rows else None,
            "pass_rates": {axis: pass_rates(rows, axis) for axis in axis_names(rows)},
            "failure_kinds": [{"family": f, "metric": m, "failed": k, "flights": n}
                              for f, m, k, n in failure_kinds(rows)],
            "worst": [{"flight_id": r["flight_id"], "verdict": r["verdict"],
                       "family": r["family"], "seed": r["seed"],
                       "axes": json.loads(r["axes"]), "failed": _failed_text(r),
                       "command": r["command"]} for r in worst_flights(rows, worst)]}


def _grid(rows: list[dict], x: str, y: str):
    xs, xlevel = _levels(rows, x)
    ys, ylevel = _levels(rows, y)
    cells = defaultdict(lambda: [0, 0])
    for r in rows:
        cell = cells[(xlevel(r), ylevel(r))]
        cell[0] += 1
        cell[1] += r["verdict"] == "pass"
    return xs, ys, cells


def _limit(rows: list[dict], metric: str) -> float | None:
    """The numeric limit of a criterion as the rows state it (``≤ 2.5`` → 2.5)."""
    for r in rows:
        for c in json.loads(r.get("criteria") or "[]"):
            if c["metric"] == metric:
                for token in c["limit"].replace("and", " ").split():
                    try:
                        return float(token)
                    except ValueError:
                        continue
    return None


def draw(rows: list[dict], path: str, x: str = "controller", y: str = "airframe",
         metrics: int = 5) -> None:
    """The chart (module docstring): ``x`` × ``y`` pass rate, then the distributions of the
    ``metrics`` most often failed numeric criteria."""
    from testbed.fly_cli import require_matplotlib

    plt = require_matplotlib("campaign report")
    kinds = Counter()
    for fam, metric, k, _ in failure_kinds(rows):
        if metric not in ("error", "flight.crashed"):
            kinds[metric] += k
    shown = [m for m, _ in kinds.most_common(metrics)]
    n = 1 + len(shown)
    cols = min(3, n)
    rows_n = math.ceil(n / cols)
    fig = plt.figure(figsize=(5.5 * cols, 4.5 * rows_n))
    ax = fig.add_subplot(rows_n, cols, 1)
    xs, ys, cells = _grid(rows, x, y)
    import numpy as np

    rate = np.full((len(ys), len(xs)), np.nan)
    for i, yv in enumerate(ys):
        for j, xv in enumerate(xs):
            total, passed = cells.get((xv, yv), (0, 0))
            if total:
                rate[i, j] = 100.0 * passed / total
                ax.text(j, i, f"{rate[i, j]:.0f} %\n{total}", ha="center", va="center",
                        fontsize=8)
    im = ax.imshow(rate, vmin=0, vmax=100, cmap="RdYlGn", aspect="auto")
    ax.set_xticks(range(len(xs)), [_fmt(v) for v in xs], rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(len(ys)), [_fmt(v) for v in ys], fontsize=8)
    ax.set(title=f"pass rate (%), flights: {x} × {y}", xlabel=x, ylabel=y)
    fig.colorbar(im, ax=ax, fraction=0.046)
    for k, metric in enumerate(shown, start=2):
        ax = fig.add_subplot(rows_n, cols, k)
        def failed(r):
            return metric in (r.get("failed") or "").split(",")

        def finite(r):
            return isinstance(r.get(metric), (int, float)) and math.isfinite(r[metric])

        ok = [r[metric] for r in rows if finite(r) and not failed(r)]
        bad = [r[metric] for r in rows if finite(r) and failed(r)]
        never = sum(1 for r in rows if failed(r) and not finite(r))
        if ok or bad:
            ax.hist([ok, bad], bins=30, stacked=True, color=["tab:green", "tab:red"],
                    label=["within the limit", "beyond it"])
        limit = _limit(rows, metric)
        if limit is not None:
            ax.axvline(limit, color="k", linestyle="--", label=f"limit {limit:g}")
        ax.set(title=f"{metric}" + (f"\n({never} never reached)" if never else ""),
               ylabel="flights")
        ax.title.set_fontsize(9)
        ax.legend(fontsize=7)
    fig.suptitle(f"campaign {', '.join(sorted({r['campaign'] for r in rows}))}: "
                 f"{len(rows)} flights")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
