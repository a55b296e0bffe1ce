"""``mavhil tune SCENARIO --controller LAW``: search a law's gains, write a parameter file.

The cost of a set of gains is a small campaign, the scenario over ``--seeds`` × the plant's
mass at ±``--mass-error`` (testbed/tune.py says how it is scored and searched), flown on an
embedded Dask LocalCluster (one single-threaded worker per core, ``--workers``) or on the
cluster at ``--scheduler tcp://HOST:8786``, as ``mavhil campaign`` flies. Each evaluation is
one line on stderr; at the end the bundled and the found gains' costs and pass counts, and
the parameter file (``--out``, default ``SCENARIO-LAW.params.toml``) for
``mavhil companion --params FILE`` / ``mavhil up --params FILE``. ``--json``: the result as
one JSON object. Exit status 0 when the found gains pass every flight, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from mavhil.errors import ConfigError
from testbed.outputs import output_file

__all__ = ["add_arguments", "run", "cluster_fly"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", metavar="SCENARIO", help="scenario TOML file or bundled name")
    p.add_argument("--controller", required=True, metavar="LAW",
                   help="the control law whose gains are searched")
    p.add_argument("--gains", default=None, metavar="NAMES",
                   help="the parameters searched: names or globs, comma-separated "
                        "(PID_ROLL_K?,PID_PITCH_K?); default every gain of the law that is "
                        "not 0 and not a limit")
    p.add_argument("--seeds", type=int, default=5, metavar="N", help="seeds 0..N-1")
    p.add_argument("--mass-error", type=float, default=0.15, metavar="E",
                   help="fly the plant's mass at 1 - E and 1 + E of the nominal")
    p.add_argument("--max-evaluations", type=int, default=60, metavar="N",
                   help="at most N costs evaluated, each a small campaign (default 60)")
    p.add_argument("--method", default="Nelder-Mead",
                   help="scipy.optimize.minimize method: Nelder-Mead (default), Powell, "
                        "COBYLA, COBYQA, L-BFGS-B, TNC, SLSQP, trust-constr")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="the parameter file written (default SCENARIO-LAW.params.toml here); "
                        "its folder must exist")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="an existing Dask scheduler (default: an embedded LocalCluster)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="the embedded LocalCluster's worker processes (default: one a core)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")


#: the scipy.optimize.minimize methods that take the search's bounds and need no gradient
#: of their own (the gradient ones estimate it by finite differences of a noisy cost)
METHODS = ("Nelder-Mead", "Powell", "COBYLA", "COBYQA", "L-BFGS-B", "TNC", "SLSQP",
           "trust-constr")


def search_method(name: str) -> str:
    """``name`` as scipy spells it (matched without regard to case), or a ConfigError."""
    for m in METHODS:
        if m.lower() == name.lower():
            return m
    raise ConfigError("--method", "method", f"unknown method {name!r}; choose one of "
                                            f"{', '.join(METHODS)}")


def cluster_fly(client):
    """``fly(flights) -> rows`` on ``client``'s cluster, each flight one task."""
    from testbed.campaign.fly import fly_flight

    def fly(flights: list) -> list:
        futures = client.map(fly_flight, flights,
                             key=[f"mavhil-tune-{f.flight_id}" for f in flights])
        try:
            return client.gather(futures)
        finally:
            for fut in futures:
                fut.release()
    return fly


def run(args: argparse.Namespace) -> int:
    from testbed.campaign.runner import cluster_client
    from testbed.tune import params_text, setup, tune

    if args.seeds < 1:
        raise ConfigError("--seeds", "seeds", f"must be ≥ 1, got {args.seeds}")
    if args.max_evaluations < 1:
        raise ConfigError("--max-evaluations", "max_evaluations",
                          f"must be ≥ 1, got {args.max_evaluations}")
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", "workers", f"must be ≥ 1, got {args.workers}")
    args.method = search_method(args.method)
    s = setup(args.scenario, args.controller, patterns=args.gains,
              seeds=tuple(range(args.seeds)), mass_error=args.mass_error)
    out = Path(output_file(args.out or f"{s.family.stem}-{args.controller}.params.toml", "out"))
    print(f"mavhil tune: {args.controller} on {s.family.base}: {', '.join(s.gains)}; "
          f"{len(s.seeds) * len(s.mass_scales)} flights a cost (seeds {list(s.seeds)} × mass "
          f"{list(s.mass_scales)})", file=sys.stderr)

    def said(ev) -> None:
        gains = " ".join(f"{v:.4g}" for v in ev.values)
        print(f"  cost {ev.cost:.4f}  {ev.passed}/{ev.flights} passed  [{gains}]",
              file=sys.stderr)

    with cluster_client(args.scheduler, args.workers) as client:
        result = tune(s, cluster_fly(client), method=args.method,
                      max_evaluations=args.max_evaluations, on_evaluation=said)
    command = shlex.join(["mavhil", "tune", *sys.argv[2:]]) if sys.argv[1:2] == ["tune"] \
        else f"mavhil tune {args.scenario} --controller {args.controller}"
    out.write_text(params_text(result, command))
    b, best = result.bundled, result.best
    if args.json:
        print(json.dumps({"scenario": s.family.base, "controller": s.controller,
                          "gains": dict(zip(s.gains, best.values)),
                          "bundled_gains": dict(zip(s.gains, s.start)),
                          "cost": best.cost, "bundled_cost": b.cost,
                          "passed": best.passed, "bundled_passed": b.passed,
                          "flights": best.flights, "evaluations": len(result.history),
                          "params_file": str(out)}))
    else:
        print(f"bundled gains: cost {b.cost:.4f}, {b.passed}/{b.flights} flights passed")
        print(f"found gains:   cost {best.cost:.4f}, {best.passed}/{best.flights} flights "
              f"passed ({len(result.history)} costs evaluated; {result.message})")
        for name, v0, v in zip(s.gains, s.start, best.values):
            print(f"  {name:<16} {v0:10.4g} → {v:.4g}")
        law = shlex.quote(args.controller)
        print(f"parameter file written to {out} (mavhil companion --controller {law} --params "
              f"{out}, mavhil up --controller {law} --params {out})")
    return 0 if best.all_passed else 1
