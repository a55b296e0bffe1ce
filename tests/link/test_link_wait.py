"""wait_readable: sleeps outside its polling window, polls inside it, returns on data."""

from __future__ import annotations

import socket
import time

import pytest

from mavhil.link import wait as wait_mod
from mavhil.link.wait import wait_readable


class FakeClock:
    """monotonic() and select() on a fake clock: select with a timeout advances the clock by
    it (nothing ever becomes readable), a zero-timeout poll by 10 µs; every call is logged."""

    def __init__(self, monkeypatch):
        self.now = 100.0
        self.calls: list[float] = []
        monkeypatch.setattr(wait_mod.time, "monotonic", lambda: self.now)
        monkeypatch.setattr(wait_mod.select, "select", self.select)

    def select(self, r, w, x, timeout):
        self.calls.append(timeout)
        self.now += timeout if timeout > 0 else 10e-6
        return [], [], []


def test_without_a_window_it_is_one_sleeping_select(monkeypatch):
    clock = FakeClock(monkeypatch)
    assert wait_readable([3], 0.02) == []
    assert clock.calls == [0.02]


def test_it_sleeps_up_to_the_window_polls_through_it_and_sleeps_the_rest(monkeypatch):
    clock = FakeClock(monkeypatch)
    assert wait_readable([3], 0.02, spin_from=100.005, spin_until=100.007) == []
    sleeps = [t for t in clock.calls if t > 0]
    polls = [t for t in clock.calls if t == 0]
    assert sleeps[0] == pytest.approx(0.005)
    assert 190 <= len(polls) <= 210  # 2 ms of 10 µs polls
    assert sleeps[-1] == pytest.approx(0.013, abs=2e-5)
    assert clock.now == pytest.approx(100.02, abs=2e-5)  # never past the timeout


@pytest.mark.parametrize("window", [(99.0, 99.5), (100.03, 100.04)])
def test_a_window_outside_the_wait_changes_nothing(monkeypatch, window):
    clock = FakeClock(monkeypatch)
    wait_readable([3], 0.02, *window)
    assert clock.calls == [0.02]


def test_a_window_that_ends_with_the_wait_ends_polling_not_sleeping(monkeypatch):
    """The plant ends its waits at a delivery's due time: a sleep after the polling would
    overshoot it by a wake-up."""
    clock = FakeClock(monkeypatch)
    wait_readable([3], 0.02, spin_from=100.018, spin_until=100.03)
    assert clock.calls[0] == pytest.approx(0.018)
    assert all(t == 0 for t in clock.calls[1:])


def test_data_is_returned_at_once_inside_and_outside_the_window():
    a, b = socket.socketpair()
    try:
        b.send(b"x")
        now = time.monotonic()
        assert wait_readable([a.fileno()], 5.0) == [a.fileno()]
        assert wait_readable([a.fileno()], 5.0, now, now + 1.0) == [a.fileno()]
        assert wait_readable([a.fileno()], 5.0, now + 2.0, now + 3.0) == [a.fileno()]
    finally:
        a.close()
        b.close()
