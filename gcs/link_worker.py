"""MAVLink I/O for the console, off the UI thread.

``LinkWorker`` owns the GCS link (and optionally the pilot board's link). A thread receives
messages, stamps them with the worker's clock and hands them to the UI through a thread-safe
queue (``drain()``); the UI folds them into ``TelemetryModel`` on its own thread, so the model
is only ever touched by one thread. The same thread sends, at fixed rates:

- MANUAL_CONTROL at ``rate_hz`` (40 Hz) to the vehicle (sysid 1, compid 1) while the UI keeps
  the command fresh (``set_manual`` within ``stale_s``): a stalled console stops the stream,
  so the companion's failsafe sees it;
- HEARTBEAT at 1 Hz as MAV_TYPE_GCS (sysid 255, compid 190);
- TIMESYNC requests at 1 Hz (``ts1`` = worker clock in ns; answers give the RTT), and answers
  to the vehicle's TIMESYNC requests;
- the emergency stop (COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM, param1 = 0, param2 = 21196)
  is sent at once from the caller's thread and repeated at 10 Hz until a COMMAND_ACK for
  MAV_CMD_COMPONENT_ARM_DISARM arrives.

All sends go through one lock (pymavlink's sequence counter and signing are not thread-safe).
"""

from __future__ import annotations

import hashlib
import queue
import threading
import time
from typing import Any, Callable

import mavhil  # noqa: F401  (MAVLINK20 before pymavlink)
from mavhil.errors import LinkError
from pymavlink import mavutil

__all__ = ["LinkWorker", "open_connection", "load_signing_key", "MAV_CMD", "FORCE_DISARM_MAGIC"]

GCS_SYSID = 255
GCS_COMPID = 190
FORCE_DISARM_MAGIC = 21196


class MAV_CMD:  # noqa: N801  (the MAVLink names)
    COMPONENT_ARM_DISARM = 400
    NAV_TAKEOFF = 22
    NAV_LAND = 21
    DO_SET_MODE = 176


def load_signing_key(path: str) -> bytes:
    """A 32-byte MAVLink 2 signing key from a file: raw 32 bytes, 64 hex digits, or a
    passphrase (SHA-256 of its stripped text, as MAVProxy does)."""
    with open(path, "rb") as f:
        data = f.read()
    if len(data) == 32:
        return data
    text = data.strip()
    try:
        raw = bytes.fromhex(text.decode("ascii"))
        if len(raw) == 32:
            return raw
    except (ValueError, UnicodeDecodeError):
        pass
    return hashlib.sha256(text).digest()


def open_connection(address: str, signing_key: bytes | None = None, tlog: str | None = None,
                    baud: int = 57600) -> Any:
    """Open a pymavlink connection as the console (sysid 255, compid 190).

    A thin adapter over pymavlink. ``mavhil.link.open_link`` returns a ``Link`` with a different
    receive API (``recv(timeout) -> list``, TIMESYNC consumed inside); switching to it means
    changing ``LinkWorker._run``/``_receive`` and taking the RTT from ``link.timesync``.
    Raises ``LinkError`` naming the address.
    """
    try:
        conn = mavutil.mavlink_connection(address, source_system=GCS_SYSID,
                                          source_component=GCS_COMPID, baud=baud)
    except Exception as exc:  # pymavlink raises OSError, SerialException, ValueError …
        raise LinkError(address, str(exc)) from exc
    if signing_key is not None:
        conn.setup_signing(signing_key, sign_outgoing=True)
    if tlog:
        conn.setup_logfile(tlog)
    return conn


class LinkWorker:
    """The console's MAVLink link: a receiving/sending thread and a thread-safe inbox.

    Parameters
    ----------
    connect : pymavlink address (``udpin:0.0.0.0:14550``, ``udpout:…``, ``/dev/ttyUSB0,57600``),
        or an already open pymavlink connection.
    pilot_board : address of a second device whose ATTITUDE(_QUATERNION) is the tilt command.
    rate_hz : MANUAL_CONTROL rate (25–50 Hz).
    clock : clock in s for the receive stamps and TIMESYNC ts1 (the telemetry model's clock;
        injectable for tests). The send schedule always runs on ``time.monotonic``.
    stale_s : MANUAL_CONTROL stops when the UI has not refreshed the command for this long.
    """

    def __init__(self, connect: str | Any, signing_key: bytes | None = None,
                 tlog: str | None = None, pilot_board: str | Any | None = None,
                 rate_hz: float = 40.0, target_system: int = 1, target_component: int = 1,
                 clock: Callable[[], float] = time.monotonic, stale_s: float = 0.5):
        self.address = connect if isinstance(connect, str) else getattr(connect, "address", "?")
        self.conn = open_connection(connect, signing_key, tlog) if isinstance(connect, str) \
            else connect
        self.board_conn = None
        if pilot_board is not None:
            self.board_conn = open_connection(pilot_board) if isinstance(pilot_board, str) \
                else pilot_board
        self.period = 1.0 / rate_hz
        self.target = (target_system, target_component)
        self.clock = clock
        self.stale_s = stale_s
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._manual: tuple[int, int, int, int] = (0, 0, 0, 0)
        self._manual_t = -1e9
        self._estop_since: float | None = None
        self._estop_next = 0.0
        self.sent: dict[str, int] = {}
        self.estop_acked = False
        self._threads: list[threading.Thread] = []

    # -------------------------------------------------------------- lifecycle
    def start(self) -> None:
        t = threading.Thread(target=self._run, name="gcs-link", daemon=True)
        t.start()
        self._threads.append(t)
        if self.board_conn is not None:
            b = threading.Thread(target=self._run_board, name="gcs-board", daemon=True)
            b.start()
            self._threads.append(b)

    def stop(self) -> None:
        """Stop the threads and close every connection."""
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        self._threads.clear()
        for c in (self.conn, self.board_conn):
            if c is not None:
                try:
                    c.close()
                except OSError:
                    pass

    def drain(self, limit: int = 10000) -> list[tuple[str, Any, float]]:
        """Everything received since the last call: ``(source, msg, t)``, source
        ``"vehicle"`` or ``"board"``."""
        out = []
        get = self.inbox.get_nowait
        for _ in range(limit):
            try:
                out.append(get())
            except queue.Empty:
                break
        return out

    # -------------------------------------------------------------- commands (any thread)
    def set_manual(self, x: int, y: int, z: int, r: int) -> None:
        """The UI's current MANUAL_CONTROL command; must be refreshed within ``stale_s``."""
        self._manual = (int(x), int(y), int(z), int(r))
        self._manual_t = time.monotonic()

    def _count(self, name: str) -> None:
        self.sent[name] = self.sent.get(name, 0) + 1

    def _command_long(self, command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        with self._lock:
            self.conn.mav.command_long_send(self.target[0], self.target[1], command, 0, *p)
            self._count("COMMAND_LONG")

    def arm(self) -> None:
        self._command_long(MAV_CMD.COMPONENT_ARM_DISARM, 1.0)

    def disarm(self) -> None:
        self._command_long(MAV_CMD.COMPONENT_ARM_DISARM, 0.0)

    def emergency_stop(self) -> None:
        """Force disarm now, and repeat at 10 Hz until a COMMAND_ACK for it arrives."""
        now = time.monotonic()
        self._command_long(MAV_CMD.COMPONENT_ARM_DISARM, 0.0, float(FORCE_DISARM_MAGIC))
        self.estop_acked = False
        self._estop_since = now
        self._estop_next = now + 0.1

    def takeoff(self, altitude_m: float = 1.5) -> None:
        self._command_long(MAV_CMD.NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"),
                           float("nan"), altitude_m)

    def land(self) -> None:
        self._command_long(MAV_CMD.NAV_LAND, 0, 0, 0, float("nan"), float("nan"), float("nan"))

    def set_mode(self, custom_mode: int) -> None:
        # param1 = base mode with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = custom mode
        self._command_long(MAV_CMD.DO_SET_MODE, 1.0, float(custom_mode))

    def request_params(self) -> None:
        with self._lock:
            self.conn.mav.param_request_list_send(*self.target)
            self._count("PARAM_REQUEST_LIST")

    def param_set(self, name: str, value: float, param_type: int = 9) -> None:
        with self._lock:
            self.conn.mav.param_set_send(self.target[0], self.target[1], name.encode("ascii"),
                                         float(value), param_type)
            self._count("PARAM_SET")

    # -------------------------------------------------------------- the threads
    def _run(self) -> None:
        conn = self.conn
        mono = time.monotonic
        next_mc = next_hb = next_ts = mono()
        while not self._stop.is_set():
            now = mono()
            if now >= next_mc:
                next_mc = max(next_mc + self.period, now - self.period)
                if now - self._manual_t <= self.stale_s:
                    x, y, z, r = self._manual
                    with self._lock:
                        conn.mav.manual_control_send(self.target[0], x, y, z, r, 0)
                        self._count("MANUAL_CONTROL")
            if now >= next_hb:
                next_hb = now + 1.0
                with self._lock:
                    conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                            mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                            mavutil.mavlink.MAV_STATE_ACTIVE)
                    self._count("HEARTBEAT")
            if now >= next_ts:
                next_ts = now + 1.0
                with self._lock:
                    conn.mav.timesync_send(0, max(int(self.clock() * 1e9), 1))
                    self._count("TIMESYNC")
            if self._estop_since is not None and not self.estop_acked and now >= self._estop_next:
                self._estop_next = now + 0.1
                self._command_long(MAV_CMD.COMPONENT_ARM_DISARM, 0.0, float(FORCE_DISARM_MAGIC))
            timeout = max(min(next_mc, next_hb, next_ts) - mono(), 0.0)
            try:
                ready = conn.select(min(timeout, self.period))
            except (OSError, ValueError):
                ready = True
            if not ready:
                continue
            self._receive(conn)

    def _receive(self, conn: Any) -> None:
        for _ in range(1000):
            try:
                msg = conn.recv_msg()
            except (OSError, ValueError):
                return
            if msg is None:
                return
            t = self.clock()
            mtype = msg.get_type()
            if mtype == "BAD_DATA":
                continue
            if mtype == "TIMESYNC" and msg.tc1 == 0:
                with self._lock:  # answer the vehicle's request
                    conn.mav.timesync_send(int(t * 1e9), msg.ts1)
            elif mtype == "COMMAND_ACK" and msg.command == MAV_CMD.COMPONENT_ARM_DISARM \
                    and self._estop_since is not None:
                self.estop_acked = True
            self.inbox.put(("vehicle", msg, t))

    def _run_board(self) -> None:
        conn = self.board_conn
        while not self._stop.is_set():
            try:
                msg = conn.recv_match(type=["ATTITUDE", "ATTITUDE_QUATERNION"], blocking=True,
                                      timeout=0.05)
            except (OSError, ValueError):
                if self._stop.wait(0.05):
                    return
                continue
            if msg is not None:
                self.inbox.put(("board", msg, self.clock()))
