"""tlog recording, in the format MAVProxy writes and ``mavutil.mavlink_connection(path)`` reads:
for every packet, an 8-byte big-endian timestamp in µs since the Unix epoch, then the raw packet
bytes (both directions interleaved in the order they passed)."""

from __future__ import annotations

import os
import struct
import time
from typing import Callable

__all__ = ["TlogWriter"]

_TS = struct.Struct(">Q")


class TlogWriter:
    """Append packets to a tlog file.

    clock: seconds since the Unix epoch for the timestamps (default time.time; mavutil rejects
    nothing, but MAVProxy tools expect epoch time). autoflush: flush after every packet (one
    write syscall each); otherwise the owner calls `flush()` once per frame (a `Link` does it at
    the end of every `recv()` and on `close()`).
    """

    def __init__(self, path: str | os.PathLike, *, clock: Callable[[], float] = time.time,
                 autoflush: bool = False, append: bool = False):
        self.path = os.fspath(path)
        self._f = open(self.path, "ab" if append else "wb")
        self._clock = clock
        self.autoflush = autoflush
        self.packets = 0

    def write(self, packet) -> None:
        """Record one whole packet (bytes or bytearray) stamped with the clock's now."""
        f = self._f
        f.write(_TS.pack(int(self._clock() * 1e6)))
        f.write(packet)
        self.packets += 1
        if self.autoflush:
            f.flush()

    def flush(self) -> None:
        if not self._f.closed:
            self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    @property
    def closed(self) -> bool:
        return self._f.closed

    def __enter__(self) -> "TlogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
