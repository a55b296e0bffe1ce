"""The start-up heap kept out of the flight loop's garbage collections.

CPython's cyclic collector walks every tracked object of the generations it collects. The
oldest generation holds what start-up built (numpy, pymavlink's dialect, the airframe, the
filters), so a full collection walks all of it whenever enough objects have outlived the
young collections: one stall of tens of milliseconds in whichever frame allocated at that
moment, two to four frames of a 50 Hz loop. Measured here: a full collection of the
companion's start-up heap takes 26 ms (32 000 objects); a 30 s in-process flight (plant,
companion and ground station in one process) had one of 75–84 ms in the middle of the flight.

``frozen_heap()`` freezes on entry (``gc.freeze``): what exists then moves to the permanent
generation, which no collection walks, so the flight's collections walk only what the flight
makes (the same 30 s flight: no full collection at all). It does not collect first: that would
be the same stall, once per flight. On exit it unfreezes (``gc.unfreeze``), so a process that
flies flight after flight (a campaign worker, a test run) collects each one's leftovers later.
Reference counting frees frozen objects as usual; only reference cycles among them wait for
the exit. Nothing a flight computes depends on when the collector runs. Nested uses (a plant
and a companion in one process) freeze once, at the outermost.
"""

from __future__ import annotations

import gc
from contextlib import contextmanager
from typing import Iterator

__all__ = ["frozen_heap"]


_depth = 0


@contextmanager
def frozen_heap() -> Iterator[None]:
    global _depth
    if _depth == 0:
        gc.freeze()
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0:
            gc.unfreeze()
