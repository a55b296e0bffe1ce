"""Campaign benchmark: flights per minute on one worker, on the local cluster, and through a
real Dask scheduler.

The same flights every time: a spread of ``--flights`` (default 40) of the envelope campaign
(campaigns/envelope.toml, testbed/campaign/spec.py ``sample``: every family, law, airframe and
estimator), flown and recorded as ``mavhil campaign`` does (testbed/campaign/runner.py, rows
written to a temporary results folder), on:

- an embedded LocalCluster of 1 single-threaded worker process: ``flights_per_min_1_worker``;
- the embedded LocalCluster ``mavhil campaign`` starts by default, one worker per core
  (``--workers`` to choose): ``flights_per_min_local_cluster``, and
  ``scaling_efficiency`` = that / (workers × the 1-worker figure);
- a ``dask scheduler`` and ``--workers`` ``dask worker`` processes (one thread each) started
  on 127.0.0.1 and ended by the bench, the path a real cluster takes (``--scheduler``):
  ``flights_per_min_external_scheduler``.

Each cluster is started and warmed up (every worker imports the stack and flies a 0.1 s
flight) before the clock starts, and is the only one running while it is timed: the figures
are of flying, not of starting processes, and no idle cluster's heartbeats and monitors take
a share of the cores from the one flying (with all three kept up, the local cluster's
scaling efficiency read 0.83–0.84 on this 2-core host, 0.89 with each alone, in the same
hour). Each is timed ``--repeat`` times (default 3), the three in turn, and the best of each
taken: a shared machine only ever slows a run down, and a busy spell then hits each of them.
``--json``: the last line is ``{"flights", "workers", "flights_per_min_1_worker",
"flights_per_min_local_cluster", "scaling_efficiency", "flights_per_min_external_scheduler"}``.

``--whole``: the whole envelope campaign instead, on the default LocalCluster (what
``mavhil campaign campaigns/envelope.toml`` does, into a temporary folder): its flights, wall
time, flights per minute, pass rate and crashes (``{"envelope_flights", "workers",
"envelope_wall_s", "envelope_flights_per_min", "envelope_pass_pct", "envelope_crashes"}``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import tempfile
import time
from pathlib import Path

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from testbed.campaign.fly import warm_up
from testbed.campaign.processes import dask_processes
from testbed.campaign.runner import cluster_client, local_workers, run_campaign
from testbed.campaign.spec import expand, load_campaign, sample
from testbed.campaign.table import ResultStore

ENVELOPE = Path(__file__).resolve().parent.parent / "campaigns" / "envelope.toml"


def _flights_per_min(client, flights: list) -> float:
    with tempfile.TemporaryDirectory(prefix="mavhil-bench-campaign-") as folder:
        t0 = time.monotonic()
        summary = run_campaign(flights, ResultStore(folder), client, out=None)
        wall = time.monotonic() - t0
    if summary.flown != len(flights) or summary.lost:
        raise RuntimeError(f"flew {summary.flown} of {len(flights)}, lost {len(summary.lost)}")
    return len(flights) / wall * 60.0


@contextlib.contextmanager
def _cluster(name: str, n: int):
    """A client of the cluster ``name`` ("one", "local", "external"), the only one running:
    another cluster's idle processes (heartbeats, monitors) would take their share of the
    cores from the one being timed."""
    if name == "external":
        with dask_processes(n) as cluster, cluster_client(cluster.address) as client:
            yield client
        return
    with cluster_client(workers=1 if name == "one" else n) as client:
        yield client


def whole(spec, n: int, as_json: bool) -> None:
    """The whole envelope campaign on the default LocalCluster, into a temporary folder."""
    flights = expand(spec)
    with cluster_client(workers=n) as client, \
            tempfile.TemporaryDirectory(prefix="mavhil-bench-envelope-") as folder:
        client.run(warm_up)
        t0 = time.monotonic()
        summary = run_campaign(flights, ResultStore(folder), client, name=spec.name)
        wall = time.monotonic() - t0
    passed = summary.counts.get("pass", 0)
    figures = {"envelope_flights": len(flights), "workers": n, "envelope_wall_s": round(wall, 1),
               "envelope_flights_per_min": round(len(flights) / wall * 60.0, 2),
               "envelope_pass_pct": round(100.0 * passed / len(flights), 2),
               "envelope_crashes": summary.counts.get("crash", 0)}
    print(f"envelope: {len(flights)} flights in {wall:.0f} s on {n} workers, "
          f"{figures['envelope_pass_pct']} % passed, {figures['envelope_crashes']} crashed")
    if as_json:
        print(json.dumps(figures))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--flights", type=int, default=40)
    p.add_argument("--workers", type=int, default=None, help="default: one per core")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--whole", action="store_true",
                   help="fly the whole envelope campaign instead (minutes to hours)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    spec = load_campaign(ENVELOPE)
    if args.whole:
        return whole(spec, local_workers(args.workers), args.json)
    flights = sample(expand(spec), spec, args.flights)
    n = local_workers(args.workers)
    best = {"one": 0.0, "local": 0.0, "external": 0.0}
    for _ in range(args.repeat):  # in turn, so a busy spell of the machine hits all three
        for name in best:
            with _cluster(name, n) as client:
                client.run(warm_up)
                best[name] = max(best[name], _flights_per_min(client, flights))
    one, local, external = best["one"], best["local"], best["external"]
    efficiency = local / (n * one)
    print(f"1 worker:            {one:7.1f} flights/min")
    print(f"local cluster ({n}):   {local:7.1f} flights/min, scaling efficiency "
          f"{efficiency:.2f}")
    print(f"dask scheduler + {n} dask workers: {external:7.1f} flights/min")
    if args.json:
        print(json.dumps({"flights": len(flights), "workers": n,
                          "flights_per_min_1_worker": round(one, 2),
                          "flights_per_min_local_cluster": round(local, 2),
                          "scaling_efficiency": round(efficiency, 3),
                          "flights_per_min_external_scheduler": round(external, 2)}))


if __name__ == "__main__":
    main()
