"""Per-frame figures (a frame's compute time, a command's loop latency) kept for the last
``WINDOW`` frames only, so that a flight of hours holds its statistics in bounded memory: a
median or p99 is then over the last minute at 50 Hz. Counts that must cover the whole flight
(frames, commands applied) are plain counters beside them."""

from __future__ import annotations

from collections import deque

__all__ = ["WINDOW", "window"]

WINDOW = 3000  # samples: 60 s at 50 Hz


def window() -> deque:
    """An empty window of the last WINDOW samples (append, len, iterate, [-1], sorted)."""
    return deque(maxlen=WINDOW)
