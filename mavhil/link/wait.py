"""Waiting for descriptors to become readable, polling instead of sleeping near an expected
arrival.

``select`` with a timeout sleeps, and a sleeping process's core goes idle. On a virtual
machine an idle virtual CPU is halted by the hypervisor, and waking it for a datagram sent
from the other core costs far more than the send: on this project's 2-core VM about 0.4 ms
a wake-up, on each side of the loop (``bench/closed_loop.py``, traced: the companion read
a frame 0.5 ms after the plant sent it, 0.04 ms with both sides polling; ``--spin-ms 0``
there sleeps as before).
Where the arrival time is known to within a millisecond or two — the next 50 Hz frame, the
setpoint that answers a frame just delivered — polling (``select`` with a zero timeout, in a
loop, yielding the core to any other runnable task between polls: two pollers put on one
core would otherwise hold each other up by a time slice) through that window keeps the core
running, and the datagram is read within microseconds. Outside the window the wait sleeps as
before, so the cost is the window's CPU.

Times are ``time.monotonic()`` seconds.
"""

from __future__ import annotations

import os
import select
import time
from typing import Sequence

__all__ = ["DEFAULT_SPIN_S", "SPIN_MS_PROBLEM", "spin_ms_ok", "wait_readable"]

#: s, the polling window ``mavhil sitl`` and ``mavhil companion`` use by default (``--spin-ms``):
#: at 1 ms a sleep before the window sometimes overslept into it here, and the frame was read
#: a wake-up late (traced: one frame in ten, 0.6 ms late; at 2 ms none)
DEFAULT_SPIN_S = 2e-3
#: what a bad ``--spin-ms`` is told (``spin_ms_ok`` False)
SPIN_MS_PROBLEM = "must be a number of ms in [0, 20]"


def spin_ms_ok(value) -> bool:
    """A valid ``--spin-ms``: a finite number of ms in [0, 20] (a window past a 50 Hz frame's
    20 ms would never sleep)."""
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and 0.0 <= value <= 20.0)


def wait_readable(fds: Sequence[int], timeout: float, spin_from: float | None = None,
                  spin_until: float | None = None) -> list[int]:
    """The descriptors of ``fds`` readable within ``timeout`` s (an empty list when none).

    Between the monotonic times ``spin_from`` and ``spin_until`` (both given, clipped to the
    timeout) it polls instead of sleeping; before and after that it sleeps in ``select``.
    Returns as soon as one descriptor is readable."""
    now = time.monotonic()
    deadline = now + max(0.0, timeout)
    if spin_from is None or spin_until is None or spin_until <= now or spin_from >= deadline:
        return select.select(fds, [], [], max(0.0, timeout))[0]
    start, stop = max(now, spin_from), min(deadline, spin_until)
    if start > now:
        ready = select.select(fds, [], [], start - now)[0]
        if ready:
            return ready
    while True:
        ready = select.select(fds, [], [], 0.0)[0]
        if ready:
            return ready
        os.sched_yield()
        now = time.monotonic()
        if now >= stop:
            break
    return select.select(fds, [], [], max(0.0, deadline - now))[0]
