"""Flying a campaign's flights on Dask distributed, recording each batch as it finishes.

**Where.** By default an embedded ``LocalCluster``: one worker process per core, each with
one thread (``n_workers = cores, threads_per_worker = 1, processes = True``), since a flight
is pure Python holding the GIL and each flight takes one core; the scheduler on 127.0.0.1
with a free port, no dashboard. With ``scheduler="tcp://HOST:8786"`` the same flights go to
an existing cluster (``dask scheduler`` and ``dask worker`` processes, dask-jobqueue,
Kubernetes) with no other change: the workers need mavhil installed (the task is
``testbed.campaign.fly.fly_flight``, sent by reference) but no files, for each flight carries
its resolved scenario table.

**What is kept.** Each flight is one task, keyed by its flight id. As flights finish their
rows are collected and written as a part of the table (testbed/campaign/table.py) every
``batch_rows`` rows or ``batch_s`` seconds, and whatever was collected when the run stops
(done, Ctrl-C, an error) is written before it returns or raises: no finished flight is lost
but for a ``kill -9`` of this process itself, which loses at most one batch. A worker that
dies mid-flight (``kill -9``, a lost node) loses only that flight's work: the scheduler
gives the task to another worker (up to Dask's ``distributed.scheduler.allowed-failures``
deaths per task, then it is counted ``lost`` and flown again by the next run). Flights
already in the table are not flown again. The flights are given to the scheduler in the
order of their hashes (a fixed shuffle), so a run stopped early has flown a spread of the
whole campaign.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Iterator, TextIO

from testbed.campaign.fly import fly_flight
from testbed.campaign.progress import Progress
from testbed.campaign.spec import Flight
from testbed.campaign.table import ResultStore

__all__ = ["cluster_client", "run_campaign", "RunSummary", "local_workers"]


def local_workers(workers: int | None = None) -> int:
    """The embedded cluster's worker count: ``workers``, else the cores this process may use."""
    if workers is not None:
        return workers
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def cluster_client(scheduler: str | None = None, workers: int | None = None,
                   timeout_s: float = 30.0) -> Iterator:
    """A Dask ``Client``: of the scheduler at ``scheduler`` (tcp://HOST:PORT), or of an
    embedded LocalCluster of :func:`local_workers` single-threaded worker processes; closed
    (the cluster ended) on leaving, also on an error or Ctrl-C."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler, timeout=timeout_s)
        try:
            yield client
        finally:
            client.close()
        return
    # no dashboard; the scheduler's HTTP routes (health, metrics) on a free loopback port
    # rather than 8787, which another cluster may hold
    cluster = LocalCluster(n_workers=local_workers(workers), threads_per_worker=1,
                           processes=True, host="127.0.0.1", dashboard_address=None,
                           scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                           silence_logs=logging.ERROR)
    try:
        client = Client(cluster, timeout=timeout_s)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


@dataclass
class RunSummary:
    total: int  # flights in the campaign (or slice)
    recorded_before: int  # already in the table
    flown: int = 0  # recorded by this run
    lost: list = field(default_factory=list)  # (Flight, error text): no worker could finish it
    interrupted: bool = False
    wall_s: float = 0.0
    counts: dict = field(default_factory=dict)


class _Display:
    """Draws the progress line: redrawn in place on a terminal, else a line every ``every_s``
    or each tenth of the flights."""

    def __init__(self, out: TextIO | None, tty: bool, every_s: float = 30.0):
        self.out, self.tty, self.every_s = out, tty, every_s
        self.last_t = -float("inf")
        self.last_tenth = -1
        self.last_done = -1

    def show(self, prog: Progress, now: float, final: bool = False) -> None:
        if self.out is None:
            return
        if self.tty:
            self.out.write("\r" + prog.line(now).ljust(100) + ("\n" if final else ""))
        else:
            tenth = int(10 * prog.done / prog.total) if prog.total else 10
            if final and self.last_done == prog.done:
                return
            if not (final or tenth > self.last_tenth or now - self.last_t >= self.every_s):
                return
            self.last_tenth, self.last_t, self.last_done = tenth, now, prog.done
            self.out.write(prog.line(now) + "\n")
        self.out.flush()


def run_campaign(flights: list[Flight], store: ResultStore, client, *, name: str = "campaign",
                 out: TextIO | None = sys.stderr, tty: bool | None = None,
                 batch_rows: int = 25, batch_s: float = 5.0) -> RunSummary:
    """Fly every flight of ``flights`` not yet in ``store`` on ``client``'s cluster, writing
    the rows batch by batch; the summary says what was flown, lost or left (interrupted)."""
    from dask.distributed import as_completed

    clock = time.monotonic
    started = clock()
    recorded = store.done()
    # in the order of their hashes, a shuffle the same every time: a run stopped early has
    # flown a spread of the whole campaign, not its first families only
    todo = sorted((f for f in flights if f.scenario_hash not in recorded),
                  key=lambda f: f.scenario_hash)
    summary = RunSummary(total=len(flights), recorded_before=len(flights) - len(todo))
    prog = Progress(name, len(todo), recorded=summary.recorded_before)
    display = _Display(out, out.isatty() if tty is None and out is not None else bool(tty))
    if not todo:
        summary.counts = dict(prog.counts)
        return summary
    by_key = {f"mavhil-flight-{f.flight_id}": f for f in todo}
    futures = client.map(fly_flight, todo, key=list(by_key))
    buffer: list[dict] = []
    last_write = clock()
    pending = {fut.key: fut for fut in futures}
    try:
        for fut in as_completed(futures):
            flight = by_key[fut.key]
            try:
                row = fut.result()
            except Exception as exc:  # KilledWorker: every worker that tried it died
                summary.lost.append((flight, f"{type(exc).__name__}: {exc}"))
                prog.add("lost", clock())
            else:
                buffer.append(row)
                prog.add(row["verdict"], clock())
            pending.pop(fut.key, None)
            fut.release()
            if len(buffer) >= batch_rows or (buffer and clock() - last_write >= batch_s):
                summary.flown += len(buffer)
                store.write(buffer)
                buffer, last_write = [], clock()
            display.show(prog, clock())
    except KeyboardInterrupt:
        summary.interrupted = True
    finally:
        summary.flown += len(buffer)
        store.write(buffer)  # what finished is kept, whatever stopped the run
        if pending:
            client.cancel(list(pending.values()))
        summary.wall_s = clock() - started
        summary.counts = dict(prog.counts)
        display.show(prog, clock(), final=True)
    return summary
