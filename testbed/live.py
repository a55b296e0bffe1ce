"""The stack as real processes on 127.0.0.1, watched from outside: for the fault tests, the
fuzzer and the soak (tests/faults, bench/fuzz.py, bench/soak.py).

``mavhil companion`` and ``mavhil sitl`` run as children (testbed/up.py ``Children``: logs in
the work folder, each in its own session, always ended). One I/O thread here plays

- a **ground station** on the companion's udpin GCS port: HEARTBEAT at 1 Hz, MANUAL_CONTROL
  at ``sticks_hz`` (centred, z = 500 holds the altitude), commands on request; it records the
  companion's heartbeats, STATUSTEXTs and COMMAND_ACKs with the wall time they arrived;
- the **truth monitor**: the plant's ``--truth`` stream (LOCAL_POSITION_NED, and
  HIL_STATE_QUATERNION for the attitude), so altitude, climb rate and tilt are the vehicle's,
  not what the companion believes;
- with ``mitm``, a **man in the middle** of the vehicle link: the plant sends to us, we pass
  its frames to the companion and the companion's setpoints back. Every setpoint is checked on
  the way (``bad_commands``: a motor command not finite or outside [0, 1], a tilt servo
  outside [−1, 1]), and bytes can be put into either direction as if the other end had sent
  them (``inject_companion``, ``inject_plant``): what a fuzzer needs to reach the decoders.

Times are wall seconds (``time.monotonic``). Every wait is bounded.
"""

from __future__ import annotations

import math
import os
import select
import signal
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from pymavlink.dialects.v20 import common as mavlink2

from mavhil.contract import CUSTOM_MODE, Mode
from testbed.up import Children

__all__ = ["Live", "Sample", "free_udp_port", "tilt_deg"]

M = mavlink2
HISTORY = 20000  # records kept of each kind (a soak runs for hours)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def tilt_deg(q) -> float:
    c = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


@dataclass(frozen=True)
class Sample:
    """The vehicle's true state at wall time ``wall``."""

    wall: float
    altitude: float  # m, up
    climb: float  # m/s, up
    tilt: float  # deg
    speed: float  # m/s, horizontal


def _bound(sock: socket.socket) -> socket.socket:
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


def _parser() -> mavlink2.MAVLink:
    mav = mavlink2.MAVLink(None, 0, 0)
    mav.robust_parsing = True
    return mav


def _decode(parser, data: bytes) -> list:
    try:
        msgs = parser.parse_buffer(data) or []
    except Exception:  # noqa: BLE001 - a hostile datagram: nothing in it to record
        msgs = []
    parser.buf, parser.buf_index = bytearray(), 0  # one datagram at a time
    return [m for m in msgs if m.get_type() != "BAD_DATA"]


def _command_bad(msg) -> bool:
    controls = msg.controls
    motors, rest = controls[:4], controls[4:]
    return not (all(math.isfinite(c) and 0.0 <= c <= 1.0 for c in motors)
                and all(math.isfinite(c) and -1.0 <= c <= 1.0 for c in rest))


class Live:
    """Plant and companion as real processes; ``start()``, then ``take_off()``, ``close()``
    (also on ``with``)."""

    def __init__(self, workdir: Path, *, mitm: bool = True, sticks_hz: float = 25.0,
                 companion_args: tuple[str, ...] = (), sitl_args: tuple[str, ...] = ()):
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.mitm, self.sticks_hz = mitm, sticks_hz
        self.children = Children(self.workdir)
        self._argv: dict[str, list[str]] = {}
        self._companion_args, self._sitl_args = list(companion_args), list(sitl_args)
        self._socks: list[socket.socket] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.pilot = (0, 0, 500, 0)
        self.gcs_alive = True  # False: the ground station falls silent
        self.forward = True  # False: the man in the middle drops everything (a cut radio)
        self.samples: deque[Sample] = deque(maxlen=HISTORY)
        self.setpoints: deque[tuple[float, int, bool]] = deque(maxlen=HISTORY)  # wall, usec, armed
        self.heartbeats: deque[tuple[float, bool, int]] = deque(maxlen=HISTORY)  # wall, armed, mode
        self.texts: deque[tuple[float, str]] = deque(maxlen=HISTORY)
        self.acks: deque[tuple[float, object]] = deque(maxlen=1000)
        self.bad_commands = 0
        self.frames_forwarded = 0
        self.plant_address: tuple[str, int] | None = None

    # ------------------------------------------------------------ processes

    def start(self) -> "Live":
        self._open_sockets()
        gcs = f"udpin:127.0.0.1:{self.gcs_port}"
        self._argv["companion"] = ["companion", "--vehicle", f"udpin:127.0.0.1:{self.vehicle_port}",
                                   "--gcs", gcs, "--tlog", str(self.workdir / "companion"),
                                   *self._companion_args]
        plant_to = self.mitm_port if self.mitm else self.vehicle_port
        self._argv["sitl"] = ["sitl", "--link", f"udpout:127.0.0.1:{plant_to}",
                              "--clock", "realtime", "--truth",
                              f"udpout:127.0.0.1:{self.truth_port}", "--quiet",
                              "--tlog", str(self.workdir / "sitl.tlog"), *self._sitl_args]
        self.spawn("companion")
        self.spawn("sitl")
        self.start_io()
        return self

    def start_io(self) -> None:
        """Start the I/O thread (``start`` does; for a caller that starts its own children)."""
        self._thread = threading.Thread(target=self._loop, name="live-io", daemon=True)
        self._thread.start()

    def spawn(self, name: str) -> None:
        self.children.start(name, self._argv[name])

    def kill(self, name: str, sig: int = signal.SIGKILL) -> float:
        """Signal the child (SIGKILL: as ``kill -9``); the wall time it was sent."""
        proc = self.children.procs[name]
        proc.send_signal(sig)
        at = time.monotonic()
        proc.wait(5.0)
        return at

    def alive(self, name: str) -> bool:
        return self.children.procs[name].poll() is None

    def children_state(self) -> str:
        """Each child: running, or its exit status and the last lines of its log (why a
        command went unanswered)."""
        out = []
        for name, proc in self.children.procs.items():
            code = proc.poll()
            if code is None:
                out.append(f"{name} running")
                continue
            try:
                tail = " | ".join(self.log(name).strip().splitlines()[-3:])
            except OSError:
                tail = "no log"
            out.append(f"{name} exited {code}: {tail}")
        return "; ".join(out) + f"; {len(self.heartbeats)} heartbeats heard"

    def log(self, name: str) -> str:
        return (self.workdir / f"{name}.log").read_text(errors="replace")

    def cpu_seconds(self, name: str) -> float:
        """User + system CPU time of the child so far (from /proc)."""
        pid = self.children.procs[name].pid
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def rss_mb(self, name: str) -> float:
        pid = self.children.procs[name].pid
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
        return math.nan

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self.children.stop()
        for s in self._socks:
            s.close()

    def __enter__(self) -> "Live":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------ sockets

    def _open_sockets(self) -> None:
        def sock():
            s = _bound(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
            self._socks.append(s)
            return s

        self.vehicle_port, self.gcs_port = free_udp_port(), free_udp_port()
        self._truth = sock()
        self.truth_port = self._truth.getsockname()[1]
        self._gcs = sock()
        self._hostile_gcs = sock()
        self._plant_side = sock()  # the plant sends here (mitm)
        self.mitm_port = self._plant_side.getsockname()[1]
        self._companion_side = sock()  # we send the plant's frames to the companion from here
        self._gcs_mav = mavlink2.MAVLink(None, 255, 190)
        self._parsers = {name: _parser() for name in ("up", "down", "truth", "gcs")}

    def _send_gcs(self, msg) -> None:
        with self._lock:
            data = msg.pack(self._gcs_mav)
        self._gcs.sendto(data, ("127.0.0.1", self.gcs_port))

    def inject_companion(self, data: bytes) -> None:
        """Bytes to the companion's vehicle port as if the plant had sent them (mitm)."""
        self._companion_side.sendto(data, ("127.0.0.1", self.vehicle_port))

    def inject_plant(self, data: bytes) -> None:
        """Bytes to the plant as if the companion had sent them (mitm; once the plant spoke)."""
        if self.plant_address is not None:
            self._plant_side.sendto(data, self.plant_address)

    def inject_gcs(self, data: bytes) -> None:
        """Bytes to the companion's GCS port from a second ground station's socket."""
        self._hostile_gcs.sendto(data, ("127.0.0.1", self.gcs_port))

    # ------------------------------------------------------------ the I/O thread

    def _loop(self) -> None:
        socks = [self._truth, self._gcs, self._hostile_gcs, self._plant_side,
                 self._companion_side]
        next_beat = next_stick = time.monotonic()
        while not self._stop.is_set():
            ready, _, _ = select.select(socks, [], [], 0.005)
            for s in ready:
                self._read(s)
            now = time.monotonic()
            if self.gcs_alive and now >= next_beat:
                next_beat = now + 1.0
                self._send_gcs(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS,
                                                           M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
            if self.gcs_alive and self.sticks_hz and now >= next_stick:
                next_stick = now + 1.0 / self.sticks_hz
                self._send_gcs(M.MAVLink_manual_control_message(1, *self.pilot, 0))

    def _read(self, s: socket.socket) -> None:
        for _ in range(64):  # bounded: what is there now
            try:
                data, addr = s.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable from a peer that died
                continue
            self._datagram(s, data, addr)

    def _datagram(self, s, data: bytes, addr) -> None:
        now = time.monotonic()
        if s is self._plant_side:
            self.plant_address = addr
            if self.forward:
                self._companion_side.sendto(data, ("127.0.0.1", self.vehicle_port))
                self.frames_forwarded += 1
        elif s is self._companion_side:
            for msg in _decode(self._parsers["down"], data):
                if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
                    self.setpoints.append((now, msg.time_usec, bool(msg.mode & 128)))
                    self.bad_commands += _command_bad(msg)
            if self.forward and self.plant_address is not None:
                self._plant_side.sendto(data, self.plant_address)
        elif s is self._truth:
            self._truth_datagram(now, data)
        elif s is self._gcs:
            self._gcs_datagram(now, data)

    def _truth_datagram(self, now: float, data: bytes) -> None:
        q = None
        for msg in _decode(self._parsers["truth"], data):
            kind = msg.get_type()
            if kind == "HIL_STATE_QUATERNION":
                q = msg.attitude_quaternion
            elif kind == "LOCAL_POSITION_NED" and q is not None:
                self.samples.append(Sample(now, -msg.z, -msg.vz, tilt_deg(q),
                                           math.hypot(msg.vx, msg.vy)))

    def _gcs_datagram(self, now: float, data: bytes) -> None:
        for msg in _decode(self._parsers["gcs"], data):
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.heartbeats.append((now, bool(msg.base_mode & 128), msg.custom_mode))
            elif kind == "STATUSTEXT":
                self.texts.append((now, msg.text))
            elif kind == "COMMAND_ACK":
                self.acks.append((now, msg))

    # ------------------------------------------------------------ reading the vehicle

    def truth(self) -> Sample | None:
        return self.samples[-1] if self.samples else None

    def armed(self) -> bool:
        return bool(self.heartbeats) and self.heartbeats[-1][1]

    def mode(self) -> int | None:
        return self.heartbeats[-1][2] if self.heartbeats else None

    def texts_since(self, wall: float) -> list[tuple[float, str]]:
        return [(w, t) for w, t in list(self.texts) if w >= wall]

    def first_text(self, needle: str, since: float) -> float | None:
        """Wall time of the first STATUSTEXT containing ``needle`` since ``since``."""
        return next((w for w, t in self.texts_since(since) if needle in t), None)

    def wait_until(self, predicate, timeout: float, poll: float = 0.02) -> float | None:
        """Wall time at which ``predicate()`` first held (None: not within ``timeout``)."""
        end = time.monotonic() + timeout
        while True:
            if predicate():
                return time.monotonic()
            if time.monotonic() >= end:
                return None
            time.sleep(poll)

    def hovering(self, altitude: float, band: float = 0.3, tilt: float = 5.0) -> bool:
        """Armed in ALT_HOLD at ``altitude`` ± ``band``, level; with the man in the middle, a
        setpoint in the last 0.1 s."""
        s = self.truth()
        now = time.monotonic()
        commanded = not self.mitm or (bool(self.setpoints) and now - self.setpoints[-1][0] < 0.1)
        return (s is not None and now - s.wall < 0.1 and self.armed()
                and self.mode() == CUSTOM_MODE[Mode.ALT_HOLD]
                and abs(s.altitude - altitude) < band and s.tilt < tilt and commanded)

    # ------------------------------------------------------------ commanding

    def command(self, command: int, *params: float, timeout: float = 2.0):
        """COMMAND_LONG to the vehicle; its COMMAND_ACK (None if none came)."""
        p = list(params) + [0.0] * (7 - len(params))
        since = time.monotonic()
        self._send_gcs(M.MAVLink_command_long_message(1, 1, command, 0, *p))

        def ack():
            return next((m for w, m in list(self.acks) if w >= since and m.command == command),
                        None)

        self.wait_until(lambda: ack() is not None, timeout)
        return ack()

    def take_off(self, altitude: float = 1.5, timeout: float = 30.0) -> None:
        """Once the estimator has converged (NAV_TAKEOFF accepted), climb to ``altitude`` and
        settle in ALT_HOLD; RuntimeError with the companion's last words if not."""
        end = time.monotonic() + timeout
        self.pilot = (0, 0, 0, 0)  # throttle low to arm
        while True:
            ack = self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                               altitude, timeout=1.0)
            if ack is not None and ack.result == M.MAV_RESULT_ACCEPTED:
                break
            if time.monotonic() > end:
                raise RuntimeError(f"take-off refused: {[t for _, t in self.texts][-5:]}; "
                                   f"{self.children_state()}")
            time.sleep(0.3)
        self.pilot = (0, 0, 500, 0)  # centred: hold the altitude once TAKEOFF hands over
        left = max(1.0, end - time.monotonic())
        if self.wait_until(lambda: self.hovering(altitude, band=0.15), left) is None:
            raise RuntimeError(f"no hover at {altitude} m: {self.truth()}, "
                               f"{[t for _, t in self.texts][-5:]}; {self.children_state()}")
