"""Tuning a control law's gains over the radio: each cost evaluation a small campaign.

``mavhil tune SCENARIO --controller LAW`` searches the law's gains (its parameters, named as
the companion names them: ``PID_ROLL_KP``…; companion/params.py) for the lowest cost of the
scenario flown over a set of conditions: every seed of ``seeds`` × every plant mass of
``mass_scales`` (``--mass-error 0.15``: 0.85 and 1.15 of nominal, the companion flying the
nominal model), each flight the whole stack over its radio link, in lockstep, set by
overrides (``companion.controller``, ``companion.params.NAME``, ``vehicle.mass_scale``,
``seed``: testbed/overrides.py) and flown on the same Dask cluster as a campaign
(testbed/campaign/runner.py: an embedded LocalCluster or ``--scheduler``).

**The cost** of one flight is the mean, over the scenario's criteria, of each criterion's
use of its limit, ``u = value / max`` (or ``min / value`` for a lower limit; for an
``equals`` criterion 0 when it holds), with ``u`` capped at :data:`CAP` (a settling time
never reached counts as the cap), plus :data:`FAIL_PENALTY` for every criterion the flight
fails, and for the checks a campaign row adds when they fail (the take-off, the verdict
rule's ``verdict.unstable``: testbed/campaign/fly.py); the cost of the gains is the mean over
the flights. So gains that pass everywhere cost less than 1 + 0 penalties, and among those
the ones with more margin cost less.

**The search** is ``scipy.optimize.minimize`` (Nelder–Mead by default) over the logarithm of
each gain relative to its value in the scenario as bundled: ``g_i = g0_i · exp(x_i)``,
started at ``x = 0`` (the bundled gains, whose cost is reported with the result), the first
simplex ±``step`` (default 0.3: ±35 %), each ``x_i`` within ±``span`` (default 2: a factor
7.4), at most ``max_evaluations`` costs. A gain moved is written with 4 significant digits
(one not moved as bundled), and a point is flown only once (evaluations are cached by those
gains). The result is the lowest-cost point flown; :func:`params_text` writes it as a parameter file that
``mavhil companion --params`` and ``mavhil up --params`` load.
"""

from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from companion.param_file import END_LINE
from mavhil.errors import ConfigError
from testbed.campaign.spec import Family, Flight, family_of, make_flight

__all__ = ["TuneSetup", "Evaluation", "TuneResult", "flight_cost", "law_gains", "setup",
           "evaluate", "tune", "params_text", "CAP", "FAIL_PENALTY", "LIMIT_WORDS"]

CAP = 3.0
FAIL_PENALTY = 1.0
#: words of a law's parameter names that are limits or switches, not gains (not searched by
#: default)
LIMIT_WORDS = ("MAX", "MIN", "RNG", "CUTOFF", "WEIGHT", "FF")


@dataclass(frozen=True)
class TuneSetup:
    family: Family  # the scenario
    controller: str
    gains: tuple[str, ...]  # the parameters searched
    start: tuple[float, ...]  # their bundled values
    seeds: tuple[int, ...]
    mass_scales: tuple[float, ...]

    def flights(self, values: tuple[float, ...]) -> list[Flight]:
        """The cost campaign of the gains ``values``: seeds × mass scales."""
        out = []
        for seed in self.seeds:
            for mass in self.mass_scales:
                overrides = [("companion.controller", self.controller),
                             *((f"companion.params.{n}", v) for n, v in zip(self.gains, values)),
                             ("vehicle.mass_scale", mass), ("seed", seed)]
                axes = (("mass_scale", mass), *zip(self.gains, values))
                out.append(make_flight("tune", self.family, axes, overrides, seed))
        return out


@dataclass
class Evaluation:
    values: tuple[float, ...]
    cost: float
    flights: int
    passed: int  # flights that met every criterion
    rows: list = field(default_factory=list, repr=False)

    @property
    def all_passed(self) -> bool:
        return self.passed == self.flights


@dataclass
class TuneResult:
    setup: TuneSetup
    bundled: Evaluation
    best: Evaluation
    history: list[Evaluation]
    message: str


def _use(check: dict) -> float:
    """A criterion's use of its limit (module docstring), capped."""
    c, v = check["criterion"], check["value"]
    if c.equals is not None:
        return 0.0 if check["passed"] else CAP
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return CAP
    uses = []
    if c.max is not None:
        uses.append(v / c.max if c.max > 0 else (0.0 if v <= c.max else CAP))
    if c.min is not None:
        uses.append(c.min / v if v > 0 else CAP)
    return min(CAP, max(uses)) if uses else 0.0


def flight_cost(row: dict, criteria) -> float:
    """The cost of one flight's row (testbed/campaign/fly.py) under the scenario's criteria."""
    if row["verdict"] == "error":
        return CAP + FAIL_PENALTY * max(1, len(criteria))
    import json

    checks = json.loads(row["criteria"])
    by_metric = {c.metric: c for c in criteria}
    uses, failed = [], 0
    for ch in checks:
        failed += not ch["passed"]
        crit = by_metric.get(ch["metric"])
        if crit is not None:  # not the take-off's or the verdict rule's (pass or fail only)
            uses.append(_use({"criterion": crit, "value": ch["value"], "passed": ch["passed"]}))
    return (sum(uses) / len(uses) if uses else 0.0) + FAIL_PENALTY * failed


def law_gains(scenario, controller: str) -> dict[str, float]:
    """The law's parameters (its prefix) and their values in the scenario's companion, the
    scenario's own ``companion.params`` applied."""
    from testbed.run import companion_spec
    from companion.assembly import build_node
    from testbed.scenario import with_companion

    sc = with_companion(scenario, "controller", controller)
    node = build_node(companion_spec(sc, (2.0e-5, 0.0, 4.0e-5)), None, None,
                      source=sc.source_file)
    for name, value in sc.companion.params:
        node.params.set(name, value)
    prefix = node.stack.law.param_prefix + "_"
    return {n: node.params.get(n) for n in node.params.names() if n.startswith(prefix)}


def setup(scenario: str, controller: str, *, patterns: str | None = None,
          seeds: tuple[int, ...] = (0, 1, 2, 3, 4), mass_error: float = 0.15) -> TuneSetup:
    """The tuning of ``controller`` on ``scenario`` (a path or a bundled name): the gains
    matching ``patterns`` (comma-separated names or globs, ``PID_ROLL_K?``; default: every
    parameter of the law that is not zero and not a limit, :data:`LIMIT_WORDS`)."""
    family = family_of("tune", scenario)
    sc = make_flight("tune", family, (), [], 0).scenario()
    gains = law_gains(sc, controller)
    if patterns:
        wanted = [p.strip() for p in patterns.split(",") if p.strip()]
        names = [n for n in gains if any(fnmatch.fnmatchcase(n, p) for p in wanted)]
        for p in wanted:
            if not any(fnmatch.fnmatchcase(n, p) for n in gains):
                raise ConfigError("--gains", "gains", f"{p!r} names none of {controller}'s "
                                                      f"parameters ({', '.join(gains)})")
    else:
        names = [n for n, v in gains.items()
                 if v != 0.0 and not any(w in n.split("_") for w in LIMIT_WORDS)]
    zero = [n for n in names if gains[n] <= 0.0]
    if zero:
        raise ConfigError("--gains", "gains", f"{', '.join(zero)} is 0 in the scenario: a "
                                              f"search relative to it cannot move it")
    if not 0.0 <= mass_error < 1.0:
        raise ConfigError("--mass-error", "mass_error", f"must be within [0, 1), got "
                                                        f"{mass_error!r}")
    masses = (1.0,) if mass_error == 0.0 else (round(1.0 - mass_error, 6),
                                               round(1.0 + mass_error, 6))
    return TuneSetup(family=family, controller=controller, gains=tuple(names),
                     start=tuple(gains[n] for n in names), seeds=tuple(seeds),
                     mass_scales=masses)


def evaluate(setup_: TuneSetup, values: tuple[float, ...], fly: Callable[[list], list]
             ) -> Evaluation:
    """The cost of the gains ``values``: their campaign flown by ``fly(flights) -> rows``."""
    flights = setup_.flights(values)
    rows = fly(flights)
    criteria = flights[0].scenario().criteria
    costs = [flight_cost(r, criteria) for r in rows]
    return Evaluation(values=values, cost=float(np.mean(costs)), flights=len(rows),
                      passed=sum(r["verdict"] == "pass" for r in rows), rows=rows)


def tune(setup_: TuneSetup, fly: Callable[[list], list], *, method: str = "Nelder-Mead",
         max_evaluations: int = 60, step: float = 0.3, span: float = 2.0,
         on_evaluation: Callable[[Evaluation], None] | None = None) -> TuneResult:
    """Search the gains (module docstring); ``fly`` flies a list of flights and returns their
    rows (on a Dask cluster: :func:`testbed.tune_cli.cluster_fly`)."""
    from scipy.optimize import minimize

    g0 = np.asarray(setup_.start, dtype=float)
    cache: dict[tuple, Evaluation] = {}
    history: list[Evaluation] = []

    def cost(x: np.ndarray) -> float:
        x = np.clip(x, -span, span)
        values = tuple(float(g) if xi == 0.0 else float(f"{g * math.exp(xi):.4g}")
                       for g, xi in zip(g0, x))  # a gain not moved stays as bundled
        if values not in cache:
            if len(history) >= max_evaluations:
                return math.inf  # past the budget: the search stops on its own count
            ev = evaluate(setup_, values, fly)
            cache[values] = ev
            history.append(ev)
            if on_evaluation is not None:
                on_evaluation(ev)
        return cache[values].cost

    n = len(g0)
    x0 = np.zeros(n)
    cost(x0)  # the bundled gains first: the baseline, and the search's start
    options: dict = {"maxfev": max_evaluations}
    if method == "Nelder-Mead":
        options["initial_simplex"] = np.vstack([x0] + [step * np.eye(n)[i] for i in range(n)])
        options["xatol"], options["fatol"] = 0.02, 1e-3
    res = minimize(cost, x0, method=method, bounds=[(-span, span)] * n, options=options)
    bundled = cache[tuple(float(g) for g in g0)]
    best = min(history, key=lambda e: e.cost)
    return TuneResult(setup=setup_, bundled=bundled, best=best, history=history,
                      message=str(res.message))


def params_text(result: TuneResult, command: str) -> str:
    """The parameter file of the best gains (``NAME = value``, TOML, as companion/params.py
    saves), with what was tuned and both costs in its comments."""
    s, b, best = result.setup, result.bundled, result.best
    lines = [f"# mavhil tune: {s.controller} on {s.family.base}, cost over seeds "
             f"{list(s.seeds)} x mass scale {list(s.mass_scales)} (testbed/tune.py)",
             f"# {command}",
             f"# bundled gains: cost {b.cost:.4f}, {b.passed}/{b.flights} flights passed",
             f"# these gains:   cost {best.cost:.4f}, {best.passed}/{best.flights} flights "
             f"passed ({len(result.history)} costs evaluated: {result.message})"]
    for name, v0, v in zip(s.gains, s.start, best.values):
        lines.append(f"{name} = {v!r}  # bundled {v0:.4g}")
    # the companion loads a file only whole: its end line counts the parameters above it
    lines.append(END_LINE.format(n=len(s.gains)))
    return "\n".join(lines) + "\n"
