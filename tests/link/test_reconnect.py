"""A TCP peer that closes and a serial device that vanishes (mavhil/link/reconnect.py): said
once, no busy descriptor to spin on, reconnected with back-off once the peer is back."""

from __future__ import annotations

import os
import select
import socket
import tty

import pytest

from mavhil.link import open_link
from mavhil.link.reconnect import Backoff


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def idle(fd: int) -> bool:
    """Nothing to read within 50 ms: select sleeps instead of returning at once."""
    return select.select([fd], [], [], 0.05)[0] == []


def test_backoff_doubles_from_a_tenth_of_a_second_to_five_seconds():
    clock = FakeClock()
    b = Backoff(clock=clock)
    assert b.next_at == pytest.approx(0.1) and not b.due()
    waits = []
    for _ in range(8):
        clock.t = b.next_at
        assert b.due()
        b.failed()
        waits.append(round(b.next_at - clock.t, 3))
    assert waits == [0.1, 0.2, 0.4, 0.8, 1.6, 3.2, 5.0, 5.0]


def test_a_tcp_server_that_closes_is_reconnected_when_it_is_back():
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    port = listener.getsockname()[1]
    link = open_link(f"tcp:127.0.0.1:{port}", source_system=1, source_component=191)
    try:
        server, _ = listener.accept()
        t = link.transport
        t.backoff = Backoff(clock=(clock := FakeClock()))
        server.close()  # the plant went away
        for _ in range(20):  # bounded: the close is seen within a read or two
            if not t.connected:
                break
            select.select([t.fileno()], [], [], 0.05)
            link.recv()
        assert not t.connected
        assert link.take_notes() == [f"tcp:127.0.0.1:{port}: TCP 127.0.0.1:{port} closed: "
                                     "reconnecting"]
        assert idle(t.fileno())
        assert not link.send_bytes(b"x")  # dropped, no exception
        clock.t = 1.0  # the back-off has passed
        for _ in range(20):
            link.recv()
            if t.connected:
                break
            select.select([], [], [], 0.01)
        assert t.connected
        assert link.take_notes()[-1].endswith("reconnected")
        again, _ = listener.accept()
        again.close()
    finally:
        link.close()
        listener.close()


def test_a_tcp_server_that_stays_away_is_tried_again_at_the_back_off_times():
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    port = listener.getsockname()[1]
    link = open_link(f"tcp:127.0.0.1:{port}", source_system=1, source_component=191)
    try:
        server, _ = listener.accept()
        t = link.transport
        t.backoff = Backoff(clock=(clock := FakeClock()))
        listener.close()
        server.close()
        for _ in range(20):
            link.recv()
            if not t.connected:
                break
            select.select([t.fileno()], [], [], 0.05)
        for k in range(6):  # each attempt refused (nobody listens)
            clock.t = t.backoff.next_at
            for _ in range(20):
                link.recv()
                if t._connecting is None:
                    break
                select.select([], [], [], 0.01)
        assert not t.connected and t.backoff.attempts >= 5
        assert idle(t.fileno())
    finally:
        link.close()


def _pty(path):
    master, slave = os.openpty()
    tty.setraw(slave)
    if os.path.lexists(path):
        os.unlink(path)
    os.symlink(os.ttyname(slave), path)
    return master, slave


def test_a_vanished_serial_device_is_said_not_spun_on_and_reopened(tmp_path):
    path = tmp_path / "radio"
    master, slave = _pty(path)
    link = open_link(f"{path},57600", source_system=1, source_component=191)
    try:
        t = link.transport
        t.backoff = Backoff(clock=(clock := FakeClock()))
        os.close(slave)
        os.close(master)  # the radio is unplugged
        link.recv()
        assert not t.connected
        assert "lost" in link.take_notes()[0]
        assert idle(t.fileno())
        os.unlink(path)
        clock.t = 1.0
        link.recv()  # its path is gone: nothing to reopen
        assert not t.connected
        master, slave = _pty(path)  # plugged in again
        clock.t = t.backoff.next_at
        link.recv()
        assert t.connected and link.take_notes()[-1].endswith("reopened")
        os.write(master, b"hello")
        assert select.select([t.fileno()], [], [], 1.0)[0]
    finally:
        link.close()
        for fd in (master, slave):
            try:
                os.close(fd)
            except OSError:
                pass
