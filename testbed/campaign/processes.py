"""A Dask cluster of real processes on loopback: ``dask scheduler`` and ``dask worker``s.

What a cluster a campaign is sent to with ``--scheduler`` runs, started here as separate
processes on 127.0.0.1 (for the tests and bench/campaign.py): the scheduler on a free port
(its address read from its own log line ``Scheduler at: tcp://…``), then ``workers``
single-threaded workers (``--nthreads 1``; ``nanny=False``: the worker is the process
itself, so a SIGKILL of it is the loss of a worker mid-flight). :func:`dask_processes`
yields once every worker has joined, and ends every process it started on leaving
(SIGTERM, then SIGKILL), also on an error.
"""

from __future__ import annotations

import contextlib
import re
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from typing import Iterator

from testbed.processes import end_processes

__all__ = ["DaskProcesses", "dask_processes", "executing"]

_ADDRESS = re.compile(r"Scheduler at:\s+(tcp://\S+)")


@dataclass
class DaskProcesses:
    address: str  # the scheduler's, tcp://127.0.0.1:PORT
    scheduler: subprocess.Popen
    workers: list[subprocess.Popen] = field(default_factory=list)
    logs: dict[str, list[str]] = field(default_factory=dict)  # process name → its lines


class _Drain(threading.Thread):
    """Reads a process's output to the end (so its pipe never fills), keeping the lines and
    setting ``found`` when a line matches ``pattern``."""

    def __init__(self, proc: subprocess.Popen, lines: list[str], pattern=None):
        super().__init__(daemon=True)
        self.proc, self.lines, self.pattern = proc, lines, pattern
        self.found = threading.Event()
        self.match: str | None = None

    def run(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())
            if self.pattern is not None and self.match is None:
                m = self.pattern.search(line)
                if m:
                    self.match = m.group(1)
                    self.found.set()
        self.found.set()  # the process ended (with or without the line)


def _start(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
                            start_new_session=True)


def _end(procs: list[subprocess.Popen]) -> None:
    end_processes(procs, ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)))
    for p in procs:
        if p.poll() is not None and p.stdout is not None:
            p.stdout.close()


@contextlib.contextmanager
def dask_processes(workers: int = 2, *, nanny: bool = False, timeout_s: float = 60.0
                   ) -> Iterator[DaskProcesses]:
    """A scheduler and ``workers`` worker processes on 127.0.0.1, all ended on leaving."""
    from dask.distributed import Client

    procs: list[subprocess.Popen] = []
    try:
        # no dashboard; the HTTP routes (health, metrics) on a free loopback port
        sched = _start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                        "--dashboard-address", "127.0.0.1:0"])
        procs.append(sched)
        logs: dict[str, list[str]] = {"scheduler": []}
        drain = _Drain(sched, logs["scheduler"], _ADDRESS)
        drain.start()
        if not drain.found.wait(timeout_s) or drain.match is None:
            raise RuntimeError("dask scheduler did not start: "
                               + " | ".join(logs["scheduler"][-5:]))
        cluster = DaskProcesses(drain.match, sched, logs=logs)
        for k in range(workers):
            w = _start(["worker", cluster.address, "--nthreads", "1", "--host", "127.0.0.1",
                        "--no-dashboard", "--dashboard-address", "127.0.0.1:0",
                        "--name", f"worker-{k}",
                        "--nanny" if nanny else "--no-nanny"])
            procs.append(w)
            cluster.workers.append(w)
            logs[f"worker-{k}"] = []
            _Drain(w, logs[f"worker-{k}"]).start()
        with Client(cluster.address, timeout=timeout_s) as client:
            client.wait_for_workers(workers, timeout=timeout_s)
        yield cluster
    finally:
        _end(procs)


def executing(dask_worker) -> list[str]:
    """The keys of the tasks a worker is running now (``client.run(executing)``: per worker;
    here, importable by every worker, since a function is sent to them by reference)."""
    return [ts.key for ts in dask_worker.state.executing]
