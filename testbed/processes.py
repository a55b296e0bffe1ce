"""Ending child processes: each signal in turn, with one deadline per step.

``end_processes(procs, steps)`` sends ``steps[0]``'s signal to every process still alive, waits
until all have ended or that step's time is up (one deadline for the whole group, not one per
process), then goes on to the next step; the last step is SIGKILL, which cannot be refused.
``mavhil up``'s children and a campaign's Dask processes end this way.
"""
from __future__ import annotations

import signal
import subprocess
import time
from typing import Iterable, Sequence

GENTLE = ((signal.SIGINT, 3.0), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0))


def end_processes(procs: Iterable[subprocess.Popen],
                  steps: Sequence[tuple[int, float]] = GENTLE) -> None:
    """Signal and wait, step by step, until every process in ``procs`` has ended."""
    procs = list(procs)
    for sig, wait_s in steps:
        alive = [p for p in procs if p.poll() is None]
        if not alive:
            return
        for p in alive:
            p.send_signal(sig)
        deadline = time.monotonic() + wait_s
        for p in alive:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
