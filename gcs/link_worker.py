"""MAVLink I/O for the console, off the UI thread, on the project's link layer (`mavhil.link`).

``LinkWorker`` owns the GCS `Link` (``open_link(addr, source_system=255, source_component=190,
signing=…, tlog=…, timesync_period_s=1.0)``) and, optionally, the pilot board's own `Link`. A
`Link` is not thread-safe, so each has exactly one owning thread:

- ``gcs-link`` owns the GCS link. It receives (``link.recv``: TIMESYNC is answered and our 1 Hz
  requests are sent inside it; the RTT lands in ``link.stats.rtt_s``), stamps each message with
  the worker's clock and hands it to the UI through a thread-safe queue (``drain()``). It also
  sends, at fixed rates:

  * MANUAL_CONTROL at ``rate_hz`` (40 Hz) to the vehicle (sysid 1, compid 1) while the UI keeps
    the command fresh (``set_manual`` within ``stale_s``): a stalled console stops the stream,
    so the companion's failsafe sees it;
  * HEARTBEAT at 1 Hz as MAV_TYPE_GCS (sysid 255, compid 190);
  * a `LinkReport` (a snapshot of ``link.stats``) at ``report_hz`` (5 Hz) into the same queue,
    so the telemetry model's link health never reads the link's live counters across threads;
  * commands the UI asks for (arm, mode, PARAM_SET …): the UI thread only queues them and
    wakes the worker through a pipe, so they leave within microseconds, not at the next tick.
    The emergency stop (COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM, param1 = 0,
    param2 = 21196) goes out at once and is repeated at 10 Hz until a COMMAND_ACK for
    MAV_CMD_COMPONENT_ARM_DISARM arrives.

- ``gcs-board`` owns the pilot board's link (serial, typically) and queues its ATTITUDE /
  ATTITUDE_QUATERNION messages.

The UI folds everything into ``TelemetryModel`` on its own thread, so the model is only ever
touched by one thread.
"""

from __future__ import annotations

import os
import queue
import select
import threading
import time
from typing import Any, Callable

import mavhil  # noqa: F401  (MAVLINK20 before pymavlink)
from mavhil.contract import FORCE_DISARM, GCS_COMPID, GCS_SYSID
from mavhil.errors import ConfigError, LinkError
from mavhil.link import Link, Signing, mavlink2, open_link

from gcs.telemetry import LinkReport

__all__ = ["LinkWorker", "load_signing", "MAV_CMD"]

BOARD_TYPES = ("ATTITUDE", "ATTITUDE_QUATERNION")


class MAV_CMD:  # noqa: N801  (the MAVLink names)
    COMPONENT_ARM_DISARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM  # 400
    NAV_TAKEOFF = mavlink2.MAV_CMD_NAV_TAKEOFF  # 22
    NAV_LAND = mavlink2.MAV_CMD_NAV_LAND  # 21
    DO_SET_MODE = mavlink2.MAV_CMD_DO_SET_MODE  # 176


def load_signing(key: str | os.PathLike | bytes | Signing | None) -> Signing | None:
    """A `Signing` from a key file path (`Signing.from_key_file`: 64 hex digits or 32 raw bytes;
    created with a random key if missing, as the companion does), from the 32 key bytes, or
    passed through. Raises ConfigError naming the file if it holds something else."""
    if key is None or isinstance(key, Signing):
        return key
    if isinstance(key, (bytes, bytearray)):
        return Signing(key=bytes(key))
    try:
        return Signing.from_key_file(key)
    except FileExistsError:  # the companion created it between our look and our create
        return Signing.from_key_file(key, create=False)


class LinkWorker:
    """The console's MAVLink link: its owning thread, a thread-safe inbox and a command queue.

    Parameters
    ----------
    connect : link address (``udpin:0.0.0.0:14550``, ``udpout:…``, ``tcp:…``,
        ``/dev/ttyUSB0,57600``) or an open `Link` (the worker's thread takes ownership of it).
    signing : a `Signing`, a key file path or the 32 key bytes (`load_signing`), or None.
    tlog : path of a tlog recording the GCS link.
    pilot_board : address (``/dev/ttyACM0,115200``) or open `Link` of a second device whose
        ATTITUDE(_QUATERNION) is the tilt command.
    rate_hz : MANUAL_CONTROL rate (25–50 Hz).
    clock : clock in s for the receive and report stamps (the telemetry model's clock;
        injectable for tests). The send schedule, the link's rates and TIMESYNC always run on
        ``time.monotonic``.
    stale_s : MANUAL_CONTROL stops when the UI has not refreshed the command for this long.
    report_hz : rate of `LinkReport` snapshots of the link statistics.
    """

    def __init__(self, connect: str | Link, signing: Any = None, tlog: str | None = None,
                 pilot_board: str | Link | None = None, rate_hz: float = 40.0,
                 target_system: int = 1, target_component: int = 1,
                 clock: Callable[[], float] = time.monotonic, stale_s: float = 0.5,
                 report_hz: float = 5.0):
        if not 25.0 <= rate_hz <= 50.0:
            raise ConfigError("LinkWorker", "rate_hz", f"{rate_hz} Hz outside 25..50 Hz")
        self.signing = load_signing(signing)
        if isinstance(connect, Link):
            self.link = connect
        else:
            self.link = open_link(connect, source_system=GCS_SYSID, source_component=GCS_COMPID,
                                  signing=self.signing, tlog=tlog, timesync_period_s=1.0)
        self.address = self.link.address
        self.board_link: Link | None = None
        if pilot_board is not None:
            try:
                self.board_link = pilot_board if isinstance(pilot_board, Link) else open_link(
                    pilot_board, source_system=GCS_SYSID, source_component=GCS_COMPID,
                    timesync_period_s=None)
            except LinkError:
                self.link.close()
                raise
        self.period = 1.0 / rate_hz
        self.report_period = 1.0 / report_hz
        self.target = (target_system, target_component)
        self.clock = clock
        self.stale_s = stale_s
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._stop = threading.Event()
        self._manual: tuple[int, int, int, int] = (0, 0, 0, 0)
        self._manual_t = -1e9
        self._estop_pending = False
        self._estop_next = 0.0
        self.sent: dict[str, int] = {}
        self.estop_acked = False
        self._threads: list[threading.Thread] = []
        self._closed = False
        self.cpu_s = 0.0

    # -------------------------------------------------------------- lifecycle
    def start(self) -> None:
        t = threading.Thread(target=self._run, name="gcs-link", daemon=True)
        t.start()
        self._threads.append(t)
        if self.board_link is not None:
            b = threading.Thread(target=self._run_board, name="gcs-board", daemon=True)
            b.start()
            self._threads.append(b)

    def stop(self) -> None:
        """Stop the threads and close every link (idempotent). ``cpu_s`` keeps the threads'
        CPU time (s) as they stop."""
        if self._threads:
            self.cpu_s = self.thread_cpu_s()
        self._stop.set()
        self._wake()
        for t in self._threads:
            t.join(timeout=2.0)
        self._threads.clear()
        if self._closed:
            return
        self._closed = True
        for link in (self.link, self.board_link):
            if link is not None:
                link.close()
        os.close(self._wake_r)
        os.close(self._wake_w)

    def thread_cpu_s(self) -> float:
        """CPU time (s) used so far by the worker's live threads (Linux thread clocks)."""
        total = 0.0
        for t in self._threads:
            if t.is_alive() and t.ident is not None:
                try:
                    total += time.clock_gettime(time.pthread_getcpuclockid(t.ident))
                except (OSError, AttributeError):
                    pass
        return total

    def drain(self, limit: int = 10000) -> list[tuple[str, Any, float]]:
        """Everything received since the last call: ``(source, item, t)``, source ``"vehicle"``
        (a message), ``"board"`` (a message) or ``"link"`` (a `LinkReport`)."""
        out = []
        get = self.inbox.get_nowait
        for _ in range(limit):
            try:
                out.append(get())
            except queue.Empty:
                break
        return out

    # -------------------------------------------------------------- commands (any thread)
    def _wake(self) -> None:
        try:
            os.write(self._wake_w, b"\0")
        except (BlockingIOError, OSError):
            pass  # already awake (pipe full) or closed

    def _queue(self, kind: str, *args: Any) -> None:
        self._commands.put((kind, args))
        self._wake()

    def set_manual(self, x: int, y: int, z: int, r: int) -> None:
        """The UI's current MANUAL_CONTROL command; must be refreshed within ``stale_s``."""
        self._manual = (int(x), int(y), int(z), int(r))
        self._manual_t = time.monotonic()

    def _command_long(self, command: int, *params: float) -> None:
        self._queue("COMMAND_LONG", command, *params)

    def arm(self) -> None:
        self._command_long(MAV_CMD.COMPONENT_ARM_DISARM, 1.0)

    def disarm(self) -> None:
        self._command_long(MAV_CMD.COMPONENT_ARM_DISARM, 0.0)

    def emergency_stop(self) -> None:
        """Force disarm now, and repeat at 10 Hz until a COMMAND_ACK for it arrives."""
        self.estop_acked = False
        self._queue("ESTOP")

    def takeoff(self, altitude_m: float = 1.5) -> None:
        self._command_long(MAV_CMD.NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"),
                           float("nan"), altitude_m)

    def land(self) -> None:
        self._command_long(MAV_CMD.NAV_LAND, 0, 0, 0, float("nan"), float("nan"), float("nan"))

    def set_mode(self, custom_mode: int) -> None:
        # param1 = base mode with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = custom mode
        self._command_long(MAV_CMD.DO_SET_MODE, float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                           float(custom_mode))

    def request_params(self) -> None:
        self._queue("PARAM_REQUEST_LIST")

    def param_read(self, index: int) -> None:
        """PARAM_REQUEST_READ of one parameter by its index."""
        self._queue("PARAM_REQUEST_READ", int(index))

    def param_set(self, name: str, value: float, param_type: int = 9) -> None:
        self._queue("PARAM_SET", name, float(value), int(param_type))

    # -------------------------------------------------------------- the GCS link's thread
    def _count(self, name: str) -> None:
        self.sent[name] = self.sent.get(name, 0) + 1

    def _send_command(self, kind: str, args: tuple) -> None:
        mav = self.link.mav
        ts, tc = self.target
        if kind == "COMMAND_LONG":
            command, *params = args
            p = list(params) + [0.0] * (7 - len(params))
            mav.command_long_send(ts, tc, command, 0, *p)
        elif kind == "ESTOP":
            self._estop_pending = True
            self._estop_next = time.monotonic() + 0.1
            mav.command_long_send(ts, tc, MAV_CMD.COMPONENT_ARM_DISARM, 0, 0.0,
                                  float(FORCE_DISARM), 0, 0, 0, 0, 0)
            kind = "COMMAND_LONG"
        elif kind == "PARAM_REQUEST_LIST":
            mav.param_request_list_send(ts, tc)
        elif kind == "PARAM_REQUEST_READ":
            mav.param_request_read_send(ts, tc, b"", args[0])
        elif kind == "PARAM_SET":
            name, value, ptype = args
            mav.param_set_send(ts, tc, name.encode("ascii"), value, ptype)
        self._count(kind)

    def _run(self) -> None:
        try:
            self._loop()
        except LinkError as exc:  # the link closed under us, or the network failed
            self.inbox.put(("error", str(exc), self.clock()))

    def _loop(self) -> None:
        link = self.link
        mav = link.mav
        mono = time.monotonic
        commands = self._commands
        wake_r = self._wake_r
        next_mc = next_hb = next_report = mono()
        while not self._stop.is_set():
            now = mono()
            while True:
                try:
                    kind, args = commands.get_nowait()
                except queue.Empty:
                    break
                self._send_command(kind, args)
            if now >= next_mc:
                next_mc = max(next_mc + self.period, now - self.period)
                if now - self._manual_t <= self.stale_s:
                    x, y, z, r = self._manual
                    mav.manual_control_send(self.target[0], x, y, z, r, 0)
                    self._count("MANUAL_CONTROL")
            if now >= next_hb:
                next_hb = now + 1.0
                mav.heartbeat_send(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                   mavlink2.MAV_STATE_ACTIVE)
                self._count("HEARTBEAT")
            if self._estop_pending and now >= self._estop_next:
                if self.estop_acked:
                    self._estop_pending = False
                else:
                    self._estop_next = now + 0.1
                    self._send_command("ESTOP", ())
            if now >= next_report:
                next_report = now + self.report_period
                self.inbox.put(("link", LinkReport.from_stats(link.stats, self.signing is not None),
                                self.clock()))
            timeout = min(next_mc, next_hb, next_report) - mono()
            if self._estop_pending:
                timeout = min(timeout, self._estop_next - mono())
            if timeout > 0.0:
                try:
                    ready, _, _ = select.select([link.fileno(), wake_r], [], [], timeout)
                except (OSError, ValueError):
                    ready = ()
                if wake_r in ready:
                    try:
                        os.read(wake_r, 4096)
                    except BlockingIOError:
                        pass
            self._receive(link)

    def _receive(self, link: Link) -> None:
        msgs = link.recv(0.0)
        if not msgs:
            return
        t = self.clock()
        put = self.inbox.put
        for msg in msgs:
            if msg._type == "COMMAND_ACK" and msg.command == MAV_CMD.COMPONENT_ARM_DISARM \
                    and self._estop_pending:
                self.estop_acked = True
            put(("vehicle", msg, t))

    # -------------------------------------------------------------- the pilot board's thread
    def _run_board(self) -> None:
        link = self.board_link
        put = self.inbox.put
        while not self._stop.is_set():
            try:
                msgs = link.recv(0.05)
            except (LinkError, OSError, ValueError):
                if self._stop.wait(0.05):
                    return
                continue
            if msgs:
                t = self.clock()
                for msg in msgs:
                    if msg._type in BOARD_TYPES:
                        put(("board", msg, t))
