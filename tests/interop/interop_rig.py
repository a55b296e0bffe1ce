"""Real processes for the tests with the stock ground stations (tests/interop).

- :class:`Stack`: ``mavhil sitl --clock realtime`` and ``mavhil companion`` as the user runs
  them (``python -m testbed.cli …``), on loopback ports picked by :func:`free_port`, the
  plant's ground truth (``--truth``) read by a :class:`TruthMonitor`, the companion's GCS link
  recorded (``--tlog``) and read back as it grows (:meth:`Stack.said`): what the companion
  sent, with no client in between;
- :class:`Peer`: a pymavlink ground station on a UDP socket (its own socket and parser: no
  ``mavutil`` globals), one thread receiving and beating;
- :class:`Mavproxy`: ``mavproxy.py`` driven through its standard input, its output kept line
  by line with the prompts stripped;
- :class:`Child`: a started process, its output in a log file, ended by :meth:`Child.stop`
  (SIGINT, which each program handles by closing its links; then SIGTERM, then SIGKILL, each
  after a bound), always called from a ``finally``.

Every wait is bounded; nothing here sleeps longer than a poll.
"""

from __future__ import annotations

import math
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from pymavlink.dialects.v20 import all as dialect

__all__ = ["M", "SETTLE_S", "free_port", "Child", "Stack", "TruthMonitor", "Peer", "Rx",
           "Mavproxy", "read_tlog", "TlogTail", "wait_until"]

M = dialect  # the `all` dialect: AVAILABLE_MODES, CURRENT_MODE (not in common) decode too
LOOPBACK = "127.0.0.1"
SETTLE_S = 2.5  # plant time s after which the companion's estimator has converged (arms)
_taken: set[int] = set()  # ports handed out in this test session


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port on 127.0.0.1 that is free now: the OS's choice for a socket bound to port 0
    (UDP, or TCP with ``socket.SOCK_STREAM``), then closed. Linux picks such ports at random
    over the ephemeral range, so another program's next one is unlikely to be it in the
    moment before our child binds it; this session never hands the same port out twice."""
    for _ in range(50):
        with socket.socket(socket.AF_INET, kind) as s:
            s.bind((LOOPBACK, 0))
            port = s.getsockname()[1]
        if port not in _taken:
            _taken.add(port)
            return port
    raise RuntimeError("no free port after 50 tries")


def wait_until(pred, timeout: float, poll: float = 0.05):
    """``pred()`` until it is truthy (returned) or ``timeout`` s pass (None)."""
    deadline = time.monotonic() + timeout
    while True:
        value = pred()
        if value:
            return value
        if time.monotonic() >= deadline:
            return None
        time.sleep(poll)


def child_env(**extra: str) -> dict:
    return dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1", **extra)


# ---------------------------------------------------------------- processes


class Child:
    """A started process in its own session, its output in ``log_dir/NAME.log`` (and, with
    ``keep_lines``, in :attr:`lines` as ``(wall, text)``, read by a thread)."""

    def __init__(self, name: str, argv: list[str], log_dir: Path, *, stdin: bool = False,
                 env: dict | None = None, cwd: Path | None = None, keep_lines: bool = False):
        self.name = name
        self.log_path = Path(log_dir) / f"{name}.log"
        self._log = open(self.log_path, "w", encoding="utf-8")
        self.lines: list[tuple[float, str]] = []
        self._reader = None
        out = subprocess.PIPE if keep_lines else self._log
        self.proc = subprocess.Popen(
            argv, stdin=subprocess.PIPE if stdin else subprocess.DEVNULL, stdout=out,
            stderr=subprocess.STDOUT, env=env or child_env(), cwd=cwd or log_dir,
            start_new_session=True, text=True, bufsize=1)
        if keep_lines:
            self._reader = threading.Thread(target=self._read, name=f"{name}-out", daemon=True)
            self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self._log.write(line)
            self._log.flush()
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def write(self, text: str) -> None:
        self.proc.stdin.write(text)
        self.proc.stdin.flush()

    def stop(self, grace_s: float = 5.0) -> int | None:
        """End the process (SIGINT, then SIGTERM, then SIGKILL to its own process group, each
        after a bound) and close its log; returns its exit status."""
        for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0),
                            (signal.SIGKILL, 2.0)):
            if self.proc.poll() is not None:
                break
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(wait_s)
            except subprocess.TimeoutExpired:
                continue
        if self._reader is not None:
            self._reader.join(2.0)
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                try:
                    stream.close()
                except OSError:
                    pass
        self._log.close()
        return self.proc.returncode

    def text(self) -> str:
        try:
            return self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""


def mavhil_argv(program: str, *args: str) -> list[str]:
    return [sys.executable, "-m", "testbed.cli", program, *args]


# ---------------------------------------------------------------- MAVLink on a socket


@dataclass
class Rx:
    wall: float  # time.monotonic() at receipt
    msg: object  # a pymavlink message of the `all` dialect (MAVLink_unknown if not in it)
    v2: bool  # the frame's magic was MAVLink 2's (0xFD)

    @property
    def kind(self) -> str:
        return self.msg.get_type()

    @property
    def src(self) -> tuple[int, int]:
        return self.msg.get_srcSystem(), self.msg.get_srcComponent()


def _packets(data: bytes):
    """The MAVLink 1 and 2 frames in a datagram (one or more), whole ones only."""
    i = 0
    while i < len(data):
        magic = data[i]
        if magic == 0xFD and i + 10 <= len(data):
            n = 10 + data[i + 1] + 2 + (13 if data[i + 2] & 1 else 0)
        elif magic == 0xFE and i + 6 <= len(data):
            n = 6 + data[i + 1] + 2
        else:
            i += 1
            continue
        if i + n > len(data):
            return
        yield data[i:i + n]
        i += n


def _decoder():
    mav = M.MAVLink(None)
    mav.robust_parsing = True
    return mav


def _decode(mav, packet: bytes):
    """The message in a whole frame, or None if it does not check. A message of no bundled
    dialect (PROTOCOL_VERSION 300, COMPONENT_METADATA 397) comes back as pymavlink's
    MAVLink_unknown, given the frame's header here (pymavlink leaves its ids 0), so that its
    sender and id can be read (``get_msgbuf()`` is the frame)."""
    try:
        msg = mav.decode(bytearray(packet))
    except Exception:  # noqa: BLE001  (a bad CRC or length: not a message, skipped)
        return None
    if isinstance(msg, M.MAVLink_unknown) and packet[0] == 0xFD:
        msgid = packet[7] | packet[8] << 8 | packet[9] << 16
        msg._header = M.MAVLink_header(msgid, packet[2], packet[3], packet[1], packet[4],
                                       packet[5], packet[6])
    return msg


class Peer:
    """A MAVLink 2 ground station on a UDP socket: ``udpin:H:P`` binds and answers whoever
    sent last; ``udpout:H:P`` sends there (from an ephemeral port). One thread receives
    (everything kept in :attr:`received`) and, unless ``heartbeat`` is None, sends HEARTBEAT
    ``(type, autopilot, base_mode, custom_mode, system_status)`` every ``period_s``."""

    def __init__(self, address: str, sysid: int = 255, compid: int = 190, *,
                 heartbeat: tuple | None = (6, 8, 0, 0, 4), period_s: float = 1.0):
        kind, host, port = address.split(":")
        self.sysid, self.compid = sysid, compid
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._bound = kind == "udpin"
        if self._bound:
            self.sock.bind((host, int(port)))
            self.dest = None
        else:
            self.sock.bind((LOOPBACK, 0))
            self.dest = (host, int(port))
        self.sock.settimeout(0.05)
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self._rx = _decoder()
        self.received: list[Rx] = []
        self.sent: list[tuple[float, object]] = []
        self.heartbeat, self.period_s = heartbeat, period_s
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=f"peer-{sysid}-{compid}",
                                        daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        next_beat = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if self.heartbeat is not None and now >= next_beat:
                next_beat += self.period_s  # on the 1 Hz grid: no drift
                self.send(self.mav.heartbeat_encode(*self.heartbeat))
            # wake in time for the next beat (within a millisecond of it)
            until_beat = next_beat - time.monotonic() if self.heartbeat is not None else 0.05
            self.sock.settimeout(max(0.001, min(0.05, until_beat)))
            try:
                data, src = self.sock.recvfrom(65536)
            except (socket.timeout, BlockingIOError):
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            if self._bound:
                self.dest = src  # udpin: answer whoever sent last
            now = time.monotonic()
            for packet in _packets(data):
                msg = _decode(self._rx, packet)
                if msg is not None:
                    self.received.append(Rx(now, msg, packet[0] == 0xFD))

    def send(self, msg) -> bool:
        """Pack and send ``msg`` (an encoded pymavlink message); False when no peer is known
        yet (udpin before anything arrived) or the send failed."""
        with self._lock:
            if self.dest is None:
                return False
            buf = msg.pack(self.mav)
            self.sent.append((time.monotonic(), msg))
            try:
                self.sock.sendto(buf, self.dest)
                return True
            except OSError:
                return False

    def command_long(self, command: int, *params: float, target=(1, 1),
                     confirmation: int = 0) -> bool:
        p = list(params) + [0.0] * (7 - len(params))
        return self.send(self.mav.command_long_encode(*target, command, confirmation, *p))

    def wait(self, pred, timeout: float, since: int = 0) -> Rx | None:
        """The first received message from index ``since`` on with ``pred(rx)``, waiting up
        to ``timeout`` s for it (None)."""
        deadline = time.monotonic() + timeout
        i = since
        while True:
            while i < len(self.received):
                rx = self.received[i]
                i += 1
                if pred(rx):
                    return rx
            if time.monotonic() >= deadline:
                return None
            time.sleep(0.01)

    def of(self, kind: str, since: int = 0, src=(1, 1)) -> list[Rx]:
        return [r for r in self.received[since:] if r.kind == kind and r.src == src]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


# ---------------------------------------------------------------- the companion's own record


def read_tlog(path: Path | str, since_byte: int = 0) -> tuple[list[tuple[float, object]], int]:
    """The messages of a tlog (mavhil/link/tlog.py: an 8-byte big-endian µs epoch stamp, then
    the packet) from byte ``since_byte``: ``([(epoch s, message)], the byte after the last
    whole record)``."""
    try:
        with open(path, "rb") as f:
            f.seek(since_byte)
            data = f.read()
    except OSError:
        return [], since_byte
    mav = _decoder()
    out, i = [], 0
    while i + 8 + 8 <= len(data):
        stamp = struct.unpack(">Q", data[i:i + 8])[0] * 1e-6
        j = i + 8
        magic = data[j]
        if magic == 0xFD:
            n = 10 + data[j + 1] + 2 + (13 if data[j + 2] & 1 else 0)
        elif magic == 0xFE:
            n = 6 + data[j + 1] + 2
        else:  # not a record boundary: the file is not a tlog we wrote
            raise ValueError(f"{path}: no MAVLink frame at byte {since_byte + j}")
        if j + n > len(data):
            break
        msg = _decode(mav, data[j:j + n])
        if msg is not None:
            out.append((stamp, msg))
        i = j + n
    return out, since_byte + i


class TlogTail:
    """A tlog read as it grows: :meth:`update` adds the new whole records to :attr:`records`
    (epoch s, message)."""

    def __init__(self, path: Path):
        self.path = path
        self.records: list[tuple[float, object]] = []
        self._pos = 0

    def update(self) -> list[tuple[float, object]]:
        new, self._pos = read_tlog(self.path, self._pos)
        self.records.extend(new)
        return self.records


# ---------------------------------------------------------------- the plant's truth


@dataclass
class TruthSample:
    wall: float  # monotonic s at receipt
    t: float  # plant time, s
    altitude: float  # m up (−z of LOCAL_POSITION_NED truth)
    climb: float  # m/s up
    tilt_deg: float  # from level, HIL_STATE_QUATERNION


class TruthMonitor:
    """The plant's ``--truth`` stream (HIL_STATE_QUATERNION and LOCAL_POSITION_NED every
    frame) on a bound UDP port, kept as :class:`TruthSample`."""

    def __init__(self, port: int):
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK, port))
        self.sock.settimeout(0.05)
        self.samples: list[TruthSample] = []
        self._tilt = 0.0
        self._mav = _decoder()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="truth", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except (socket.timeout, BlockingIOError):
                continue
            except OSError:
                return
            now = time.monotonic()
            for packet in _packets(data):
                msg = _decode(self._mav, packet)
                if msg is None:
                    continue
                kind = msg.get_type()
                if kind == "HIL_STATE_QUATERNION":
                    w, x, y, _ = msg.attitude_quaternion
                    c = max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))
                    self._tilt = math.degrees(math.acos(c))
                elif kind == "LOCAL_POSITION_NED":
                    self.samples.append(TruthSample(now, msg.time_boot_ms * 1e-3, -msg.z,
                                                    -msg.vz, self._tilt))

    def latest(self) -> TruthSample | None:
        return self.samples[-1] if self.samples else None

    def between(self, wall0: float, wall1: float = math.inf) -> list[TruthSample]:
        return [s for s in self.samples if wall0 <= s.wall <= wall1]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


# ---------------------------------------------------------------- plant + companion


class Stack:
    """``mavhil companion --vehicle udpin:127.0.0.1:V --gcs G… --tlog DIR/companion`` and
    ``mavhil sitl --link udpout:127.0.0.1:V --clock realtime --truth udpout:127.0.0.1:T``,
    started in that order (the companion's port is bound before the plant sends), each bounded
    by ``--duration-s``. ``gcs`` is one address or several (one ``--gcs`` each). Use as a
    context manager: both processes and the truth monitor are ended on the way out, and their
    logs printed (pytest shows them with a failure)."""

    def __init__(self, workdir: Path, gcs: str | list[str], *, companion_args=(),
                 sitl_args=(), duration_s: float = 240.0):
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.gcs = [gcs] if isinstance(gcs, str) else list(gcs)
        self.vehicle_port, self.truth_port = free_port(), free_port()
        self.companion_args, self.sitl_args = list(companion_args), list(sitl_args)
        self.duration_s = duration_s
        self.tlog_path = self.workdir / "companion.gcs.tlog"
        self.tlog = TlogTail(self.tlog_path)
        self.companion: Child | None = None
        self.sitl: Child | None = None
        self.truth: TruthMonitor | None = None
        self.started = math.nan

    def __enter__(self) -> "Stack":
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> None:
        gcs_flags = [a for g in self.gcs for a in ("--gcs", g)]
        self.truth = TruthMonitor(self.truth_port)
        self.companion = Child("companion", mavhil_argv(
            "companion", "--vehicle", f"udpin:{LOOPBACK}:{self.vehicle_port}", *gcs_flags,
            "--tlog", str(self.workdir / "companion"), "--duration-s", f"{self.duration_s:g}",
            *self.companion_args), self.workdir)
        self.sitl = Child("sitl", mavhil_argv(
            "sitl", "--link", f"udpout:{LOOPBACK}:{self.vehicle_port}", "--clock", "realtime",
            "--truth", f"udpout:{LOOPBACK}:{self.truth_port}",
            "--duration-s", f"{self.duration_s:g}", *self.sitl_args), self.workdir)
        self.started = time.monotonic()

    def stop(self) -> None:
        for child in (self.sitl, self.companion):
            if child is not None and child.proc.returncode is None:
                child.stop()
        if self.truth is not None:
            self.truth.close()
            self.truth = None
        for child in (self.companion, self.sitl):
            if child is not None:
                print(f"----- {child.name} (exit {child.proc.returncode})\n{child.text()[-3000:]}")

    # -- what the companion said on its GCS link (its own tlog: no client in between)

    def said(self, kind: str | None = None) -> list[tuple[float, object]]:
        """The companion's messages (from 1/1) on its GCS link so far, of ``kind`` if given."""
        return [(t, m) for t, m in self.tlog.update()
                if (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)
                and (kind is None or m.get_type() == kind)]

    def heard(self, kind: str | None = None) -> list[tuple[float, object]]:
        """What the companion received on its GCS link so far (not from 1/1)."""
        return [(t, m) for t, m in self.tlog.update()
                if (m.get_srcSystem(), m.get_srcComponent()) != (1, 1)
                and (kind is None or m.get_type() == kind)]

    def heartbeat(self) -> object | None:
        beats = self.said("HEARTBEAT")
        return beats[-1][1] if beats else None

    def modes_since(self, wall: float) -> list[str]:
        """The companion's HEARTBEAT modes since monotonic ``wall``, each change once, as
        ``custom_mode`` with ``*`` when armed (``65*, 2*, 0``)."""
        epoch0 = time.time() - (time.monotonic() - wall)
        out: list[str] = []
        for t, hb in self.said("HEARTBEAT"):
            name = f"{hb.custom_mode}{'*' if armed(hb) else ''}"
            if t >= epoch0 and (not out or out[-1] != name):
                out.append(name)
        return out

    def texts_since(self, wall: float) -> list[str]:
        """The companion's STATUSTEXT since monotonic ``wall``."""
        epoch0 = time.time() - (time.monotonic() - wall)
        return [m.text for t, m in self.said("STATUSTEXT") if t >= epoch0]

    def texts(self) -> list[str]:
        return [m.text for _, m in self.said("STATUSTEXT")]

    def wait_heartbeat(self, pred, timeout: float):
        """The companion's newest HEARTBEAT once ``pred(hb)`` holds for it (None after
        ``timeout`` s)."""
        def check():
            hb = self.heartbeat()
            return hb if hb is not None and pred(hb) else None
        return wait_until(check, timeout, poll=0.1)

    def wait_settled(self, timeout: float = 15.0) -> bool:
        """Until the plant has flown :data:`SETTLE_S` (the companion's estimator has converged:
        arming is allowed), as a GCS user waits before arming."""
        return bool(wait_until(lambda: self.truth.latest() is not None
                               and self.truth.latest().t >= SETTLE_S, timeout))

    def altitude(self) -> float:
        s = self.truth.latest() if self.truth else None
        return s.altitude if s else math.nan

    def wait_altitude(self, pred, timeout: float) -> TruthSample | None:
        def check():
            s = self.truth.latest()
            return s if s is not None and pred(s.altitude) else None
        return wait_until(check, timeout)


def armed(hb) -> bool:
    return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


# ---------------------------------------------------------------- MAVProxy


_PROMPT = re.compile(r"^(?:[A-Za-z0-9_()]+> )+")


class Mavproxy:
    """``mavproxy.py --master=MASTER --no-state`` with its standard input a pipe (a test
    writes commands to it, one a line) and its output kept, prompts stripped. HOME is an
    empty folder, so no ``~/.pymavlink/custom_mode_map.json`` or ``~/.mavinit.scr`` of the
    host changes what it does."""

    def __init__(self, workdir: Path, master: str, *extra: str):
        home = Path(workdir) / "mavproxy-home"
        home.mkdir(parents=True, exist_ok=True)
        script = Path(sys.executable).with_name("mavproxy.py")
        self.child = Child("mavproxy", [sys.executable, str(script), f"--master={master}",
                                        "--no-state", *extra],
                           Path(workdir), stdin=True, keep_lines=True,
                           env=child_env(HOME=str(home)), cwd=home)

    @property
    def lines(self) -> list[tuple[float, str]]:
        return [(t, _PROMPT.sub("", text)) for t, text in self.child.lines]

    def send(self, command: str) -> int:
        """Type ``command``; returns the output index it follows (for :meth:`wait_line`)."""
        n = len(self.child.lines)
        self.child.lines.append((time.monotonic(), f">>> {command}"))
        self.child.write(command + "\n")
        return n + 1

    def wait_line(self, pattern: str, timeout: float, since: int = 0) -> re.Match | None:
        """The first output line from index ``since`` on that matches ``pattern`` (re.search),
        waiting up to ``timeout`` s."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        i = since
        while True:
            lines = self.lines
            while i < len(lines):
                m = rx.search(lines[i][1])
                i += 1
                if m:
                    return m
            if time.monotonic() >= deadline or not self.child.alive:
                return None
            time.sleep(0.05)

    def when(self, pattern: str) -> float | None:
        """The time (monotonic) of the first output line that matches ``pattern``."""
        rx = re.compile(pattern)
        return next((t for t, text in self.lines if rx.search(text)), None)

    def output(self, since: int = 0) -> list[str]:
        return [text for _, text in self.lines[since:]]

    def stop(self) -> None:
        self.child.stop(grace_s=3.0)
