"""Coming back after a lost connection: a back-off schedule, and a descriptor to wait on.

A TCP peer that closes, or a serial device that vanishes (a USB radio unplugged, a pty whose
other end closed), is not an error the flight loop may die of, nor one it may spin on: the
transport says so once (``notes``), waits on an idle descriptor that never becomes readable
(so ``select`` sleeps its timeout instead of returning at once on a dead fd), and tries again
at the times :class:`Backoff` gives — ``first_s`` after the loss, then doubling to ``max_s``
(0.1, 0.2, 0.4 … 5 s) — until the peer is back. Each attempt is non-blocking.
"""

from __future__ import annotations

import socket
import time
from typing import Callable

__all__ = ["Backoff", "IdleFd"]


class Backoff:
    """``due()``: time for the next attempt; ``failed()`` after one that did not work;
    ``reset()`` once connected (the next loss starts again at ``first_s``)."""

    def __init__(self, first_s: float = 0.1, max_s: float = 5.0,
                 clock: Callable[[], float] = time.monotonic):
        self.first_s, self.max_s, self.clock = first_s, max_s, clock
        self.attempts = 0
        self.reset()

    def reset(self) -> None:
        self.delay_s = self.first_s
        self.next_at = self.clock() + self.first_s

    def due(self) -> bool:
        return self.clock() >= self.next_at

    def failed(self) -> None:
        self.attempts += 1
        self.next_at = self.clock() + self.delay_s
        self.delay_s = min(self.max_s, 2.0 * self.delay_s)


class IdleFd:
    """The read end of a socket pair nobody writes to: selecting on it waits the full timeout.
    Opened on first use, closed with ``close``."""

    def __init__(self) -> None:
        self._pair: tuple[socket.socket, socket.socket] | None = None

    def fileno(self) -> int:
        if self._pair is None:
            self._pair = socket.socketpair()
        return self._pair[0].fileno()

    def close(self) -> None:
        if self._pair is not None:
            for s in self._pair:
                s.close()
            self._pair = None
