"""Byte transports under a `Link`: UDP in/out, TCP client/server, serial. Non-blocking, bounded,
no sleeps; errors opening them become `LinkError` naming the address. A TCP client whose
server closes, or a serial device that vanishes, reconnects by itself with back-off
(`mavhil.link.reconnect`), saying so in ``notes`` (what the programs print and report).

Every transport has ``read() -> list[bytes]`` (what is available now, at most ``max_reads`` chunks;
for UDP one chunk per datagram), ``write(buf) -> bool`` (False: dropped), ``fileno()`` (may change
for tcpin: the listening socket until a client connects), ``close()``, ``connected`` and
``local_address``/``peer_address``. A udpin transport reads and answers only its peers
(`mavhil.link.peers`: one bound peer, or many).

Ports are exclusive: a UDP socket binds without SO_REUSEADDR, so a second process on a bound
port gets "address in use" instead of sharing (and stealing) the stream. A TCP listener keeps
SO_REUSEADDR: on Linux it only lets a port whose old connections linger in TIME_WAIT be bound
again; a port another socket listens on is refused all the same.
"""

from __future__ import annotations

import errno
import os
import select
import socket
import time
from typing import Optional

from mavhil.errors import LinkError
from mavhil.link.address import LinkAddress, parse_address
from mavhil.link.peers import Peers
from mavhil.link.reconnect import Backoff, IdleFd

__all__ = ["Transport", "UdpIn", "open_transport", "check_free", "ADDRESS_IN_USE"]

#: what a LinkError's problem says when another socket holds the port
ADDRESS_IN_USE = "address in use"

_READ_SIZE = 65536


def _resolve(addr: LinkAddress) -> tuple[str, int]:
    try:
        infos = socket.getaddrinfo(addr.host, addr.port, socket.AF_INET)
    except socket.gaierror as e:
        raise LinkError(addr.text, f"cannot resolve host {addr.host!r}: {e.strerror}") from None
    return infos[0][4][0], addr.port


class Transport:
    kind = ""
    connected = True
    local_address: Optional[tuple[str, int]] = None
    peer_address: Optional[tuple[str, int]] = None

    def __init__(self, addr: LinkAddress, max_reads: int):
        self.addr = addr
        self.max_reads = max_reads
        self.notes: list[str] = []  # what happened to the connection, for the program to say

    def take_notes(self) -> list[str]:
        out = self.__dict__.get("notes")  # a subclass need not call __init__
        if not out:  # the common case, a few times a frame: nothing to clear
            return []
        self.notes = []
        return out

    def fileno(self) -> int:
        raise NotImplementedError

    def read(self) -> list[bytes]:
        raise NotImplementedError

    def write(self, buf) -> bool:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


class _Udp(Transport):
    def __init__(self, addr: LinkAddress, max_reads: int, sock: socket.socket):
        super().__init__(addr, max_reads)
        self.sock = sock
        self.local_address = sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    def read(self) -> list[bytes]:
        chunks = []
        sock = self.sock
        for _ in range(self.max_reads):
            try:
                data, src = sock.recvfrom(_READ_SIZE)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:   # ICMP port unreachable from an earlier send
                continue
            if self._admit(src, data):
                chunks.append(data)
        return chunks

    def _admit(self, source, data: bytes) -> bool:
        return True

    def write(self, buf) -> bool:
        dest = self.peer_address
        if dest is None:
            return False
        try:
            self.sock.sendto(buf, dest)
            return True
        except OSError:     # would block, refused (ICMP), unreachable network: dropped
            return False

    def close(self) -> None:
        self.sock.close()


def _bind_udp(addr: LinkAddress) -> socket.socket:
    """A non-blocking UDP socket bound to the address's HOST:PORT, exclusively (no
    SO_REUSEADDR); LinkError "address in use" naming it when another socket holds the port."""
    host, port = _resolve(addr)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
        sock.setblocking(False)
    except OSError as e:
        sock.close()
        raise LinkError(addr.text, f"cannot bind UDP {host}:{port}: {_why(e)}") from None
    return sock


def _why(e: OSError) -> str:
    if e.errno == errno.EADDRINUSE:
        return f"{ADDRESS_IN_USE} (another program holds this port)"
    return e.strerror or type(e).__name__


class UdpIn(_Udp):
    """Bound to HOST:PORT; reads and answers its peers (`Peers`: one bound peer, or many),
    each datagram sent to all of them."""

    kind = "udpin"

    def __init__(self, addr: LinkAddress, max_reads: int, peers: Peers):
        super().__init__(addr, max_reads, _bind_udp(addr))
        self.peers = peers

    def _admit(self, source, data: bytes) -> bool:
        return self.peers.admit(source, data)

    @property
    def connected(self) -> bool:
        return bool(self.peers.targets())

    @property
    def peer_address(self):
        """The bound peer, or the newest alive one of many; None before any."""
        return self.peers.peer

    def write(self, buf) -> bool:
        """To every peer (`Peers.targets`); False (dropped) with none, or if a send failed."""
        sock, sent, ok = self.sock, False, True
        for dest in self.peers.targets():
            try:
                sock.sendto(buf, dest)
                sent = True
            except OSError:     # would block, refused (ICMP), unreachable: dropped for this one
                ok = False
        return sent and ok


class UdpOut(_Udp):
    """Sends to HOST:PORT from an ephemeral port; reads whatever comes back to that port."""

    kind = "udpout"

    def __init__(self, addr: LinkAddress, max_reads: int):
        dest = _resolve(addr)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # loopback destinations: bind to loopback, so local_address is the peer's view of us
            sock.bind(("127.0.0.1" if dest[0].startswith("127.") else "0.0.0.0", 0))
            sock.setblocking(False)
        except OSError as e:
            sock.close()
            raise LinkError(addr.text, f"cannot open UDP socket: {e.strerror}") from None
        super().__init__(addr, max_reads, sock)
        self.peer_address = dest


class _Stream(Transport):
    sock: Optional[socket.socket] = None

    def _read_sock(self) -> list[bytes]:
        chunks = []
        for _ in range(self.max_reads):
            sock = self.sock
            if sock is None:
                break
            try:
                data = sock.recv(_READ_SIZE)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._lost()
                break
            if not data:
                self._lost()
                break
            chunks.append(data)
        return chunks

    def write(self, buf) -> bool:
        sock = self.sock
        if sock is None:
            return False
        try:
            n = sock.send(buf)
        except (BlockingIOError, InterruptedError):
            return False
        except OSError:
            self._lost()
            return False
        if n < len(buf):   # kernel buffer full: the tail is lost; the receiver's CRC catches it
            return False
        return True

    def _lost(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None
        self.peer_address = None


def _tune(sock: socket.socket) -> None:
    sock.setblocking(False)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


class TcpClient(_Stream):
    """Connects at start (``connect_timeout_s``; failing then is a LinkError). A server that
    closes later is not: reads return nothing, writes are dropped (``connected`` False), and
    a non-blocking connect is tried again with back-off until the server is back."""

    kind = "tcp"

    def __init__(self, addr: LinkAddress, max_reads: int, connect_timeout_s: float):
        super().__init__(addr, max_reads)
        self.dest = dest = _resolve(addr)
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.settimeout(connect_timeout_s)
        try:
            sock.connect(dest)
            _tune(sock)
        except OSError as e:
            sock.close()
            why = e.strerror or type(e).__name__
            raise LinkError(addr.text, f"cannot connect to TCP {dest[0]}:{dest[1]}: {why}") from None
        self.sock = sock
        self.local_address = sock.getsockname()
        self.peer_address = dest
        self.backoff = Backoff()
        self._idle = IdleFd()
        self._connecting: Optional[socket.socket] = None

    @property
    def connected(self) -> bool:
        return self.sock is not None

    def fileno(self) -> int:
        return self.sock.fileno() if self.sock is not None else self._idle.fileno()

    def read(self) -> list[bytes]:
        if self.sock is None:
            self._reconnect()
            return []
        return self._read_sock()

    def _lost(self) -> None:
        if self.sock is not None:
            self.notes.append(f"TCP {self.dest[0]}:{self.dest[1]} closed: reconnecting")
            self.backoff.reset()
        super()._lost()

    def _reconnect(self) -> None:
        """One step of a non-blocking reconnect: finish a pending connect, or start one when
        the back-off says so."""
        pending = self._connecting
        if pending is None:
            if self.backoff.due():
                self._start_connect()
            return
        _, writable, _ = select.select([], [pending], [], 0.0)
        if not writable:
            return
        self._connecting = None
        if pending.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR) != 0:
            pending.close()
            self.backoff.failed()
            return
        pending.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock, self.peer_address = pending, self.dest
        self.local_address = pending.getsockname()
        self.notes.append(f"TCP {self.dest[0]}:{self.dest[1]} reconnected")

    def _start_connect(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setblocking(False)
        err = sock.connect_ex(self.dest)
        if err in (0, errno.EINPROGRESS):
            self._connecting = sock
        else:
            sock.close()
            self.backoff.failed()

    def close(self) -> None:
        if self._connecting is not None:
            self._connecting.close()
            self._connecting = None
        self.sock, sock = None, self.sock
        if sock is not None:
            sock.close()
        self._idle.close()


class TcpServer(_Stream):
    """Listens on HOST:PORT and serves one client at a time; a new client is accepted when the
    previous one has gone."""

    kind = "tcpin"

    def __init__(self, addr: LinkAddress, max_reads: int):
        super().__init__(addr, max_reads)
        host, port = _resolve(addr)
        ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            ls.bind((host, port))
            ls.listen(1)
            ls.setblocking(False)
        except OSError as e:
            ls.close()
            raise LinkError(addr.text, f"cannot listen on TCP {host}:{port}: {_why(e)}") from None
        self.listener = ls
        self.local_address = ls.getsockname()
        self.sock = None

    @property
    def connected(self) -> bool:
        return self.sock is not None

    def fileno(self) -> int:
        """The client's socket once connected; the listening socket before (readable when a
        client arrives). Ask again after each `recv`."""
        return self.sock.fileno() if self.sock is not None else self.listener.fileno()

    def accept(self) -> bool:
        if self.sock is not None:
            return True
        try:
            sock, peer = self.listener.accept()
        except (BlockingIOError, InterruptedError):
            return False
        _tune(sock)
        self.sock = sock
        self.peer_address = peer
        return True

    def read(self) -> list[bytes]:
        if self.sock is None and not self.accept():
            return []
        return self._read_sock()

    def write(self, buf) -> bool:
        if self.sock is None:
            self.accept()
        return super().write(buf)

    def close(self) -> None:
        self._lost()
        self.listener.close()


class SerialPort(Transport):
    """A serial device opened with pyserial (8N1, no flow control, non-blocking fd); reads and
    writes go straight to the fd. A pty slave works too (its 'baud rate' limits nothing). A
    device that vanishes (EIO: USB unplugged, the pty's master closed) is closed and reopened
    with back-off once its path is back; meanwhile reads return nothing and writes are
    dropped (``connected`` False)."""

    kind = "serial"

    def __init__(self, addr: LinkAddress, max_reads: int):
        super().__init__(addr, max_reads)
        if not os.path.exists(addr.device):
            raise LinkError(addr.text, f"no such serial device {addr.device!r}")
        try:
            self.port = self._open()
        except (OSError, ValueError) as e:  # serial.SerialException is an OSError
            raise LinkError(addr.text, f"cannot open serial device: {e}") from None
        self.peer_address = None
        self.closed = False
        self.backoff = Backoff()
        self._idle = IdleFd()

    def _open(self):
        import serial   # pyserial; imported here so socket-only users do not pay for it
        a = self.addr
        return serial.Serial(a.device, a.baud, timeout=0, write_timeout=0,
                             dsrdtr=False, rtscts=False, xonxoff=False)

    @property
    def connected(self) -> bool:
        return self.port is not None

    def fileno(self) -> int:
        return self.port.fileno() if self.port is not None else self._idle.fileno()

    def read(self) -> list[bytes]:
        if self.port is None:
            self._reopen()
            return []
        chunks = []
        fd = self.port.fileno()
        for _ in range(self.max_reads):
            try:
                data = os.read(fd, _READ_SIZE)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as e:   # EIO: USB unplugged
                self._lost(e.strerror or str(e))
                break
            if not data:  # no data, or (with a hang-up) the pty's master closed
                if _hung_up(fd):
                    self._lost("hung up")
                break
            chunks.append(data)
        return chunks

    def _lost(self, why: str) -> None:
        self.notes.append(f"serial device {self.addr.device} lost ({why}): reconnecting")
        try:
            self.port.close()
        except OSError:
            pass
        self.port = None
        self.backoff.reset()

    def _reopen(self) -> None:
        if not self.backoff.due():
            return
        if not os.path.exists(self.addr.device):
            self.backoff.failed()
            return
        try:
            self.port = self._open()
        except (OSError, ValueError):
            self.backoff.failed()
            return
        self.notes.append(f"serial device {self.addr.device} reopened")

    def write(self, buf) -> bool:
        if self.port is None:
            return False
        try:
            n = os.write(self.port.fileno(), buf)
        except (BlockingIOError, InterruptedError):
            return False
        except OSError:
            return False
        return n == len(buf)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            if self.port is not None:
                self.port.close()
                self.port = None
            self._idle.close()


def _hung_up(fd: int) -> bool:
    """The device's other end has gone (POLLHUP/POLLERR): a read returns nothing forever and
    select calls it readable, so waiting on it would spin."""
    poller = select.poll()
    poller.register(fd, select.POLLIN)
    return any(ev & (select.POLLHUP | select.POLLERR | select.POLLNVAL)
               for _, ev in poller.poll(0))


def open_transport(addr: LinkAddress, *, max_reads: int = 64, connect_timeout_s: float = 2.0,
                   peers: Optional[Peers] = None) -> Transport:
    """Open the transport for a parsed address; raises LinkError naming it on failure.
    ``peers``: who a udpin transport serves (None: one peer, any datagram counting as valid)."""
    if addr.kind == "udpin":
        if peers is None:
            peers = Peers("one", clock=time.monotonic)
        return UdpIn(addr, max_reads, peers)
    if addr.kind == "udpout":
        return UdpOut(addr, max_reads)
    if addr.kind == "tcp":
        return TcpClient(addr, max_reads, connect_timeout_s)
    if addr.kind == "tcpin":
        return TcpServer(addr, max_reads)
    if addr.kind == "serial":
        return SerialPort(addr, max_reads)
    raise LinkError(addr.text, f"unknown link kind {addr.kind!r}")


def check_free(address: str) -> None:
    """Bind the port a ``udpin``/``tcpin`` address would bind, and let it go at once: LinkError
    naming the address ("address in use") if another socket holds it. Other kinds bind nothing
    and pass. For a launcher that must find a busy port before it starts anything (the
    answer holds for that moment only)."""
    addr = parse_address(address)
    if addr.kind == "udpin":
        _bind_udp(addr).close()
    elif addr.kind == "tcpin":
        TcpServer(addr, 1).close()
