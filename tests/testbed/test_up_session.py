"""``mavhil up`` that cleans up and speaks up (issue 15, item 6), with real processes: a
child's start-up error printed on the terminal, the session's folder, and no process left
after the terminal closes, a SIGTERM or even a ``kill -9`` of up. The interactive runs are in
a tmux of their own (tests/helpers/tmux_pilot.py), killed at the end whatever happens."""

from __future__ import annotations

import argparse
import os
import re
import select
import signal
import socket
import time
from datetime import datetime

import pytest
from cli_run import mavhil
from tmux_pilot import TmuxUp, free_udp_ports, have_tmux

from testbed import up

needs_tmux = pytest.mark.skipif(not have_tmux(), reason="tmux is not installed")


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    up.add_arguments(p)
    return p.parse_args(list(argv))


def _ports() -> list[str]:
    vehicle, console = free_udp_ports(2)
    return ["--vehicle-port", str(vehicle), "--gcs-port", str(console), "--gcs-extra-port", "0"]


#: a backstop for the waits below, not a figure: how fast up stops its children is measured
#: outside the tests (issue 15's 2 s; the tests assert that they stop, not how fast)
STOP_BOUND_S = 20.0


def gone_within(pids_of, seconds: float = STOP_BOUND_S) -> float | None:
    """Seconds until ``pids_of()`` is empty (polled every 50 ms), None if not within."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        if not pids_of():
            return time.monotonic() - t0
        time.sleep(0.05)
    return None


def test_a_childs_start_up_error_is_printed_and_up_fails_without_a_console(tmp_path):
    """What no check before the start can find (the plant's truth port taken meanwhile):
    the plant's own words, and its status."""
    held = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        held.bind(("127.0.0.1", 0))
        port = held.getsockname()[1]
        r = mavhil("up", *_ports(), f"--sitl-arg=--truth=udpin:127.0.0.1:{port}",
                   "--log-dir", str(tmp_path))
    finally:
        held.close()
    assert r.returncode == 2, r.stderr
    assert "mavhil up: sitl stopped with exit status 2; it said:" in r.stderr
    assert (f"mavhil sitl: udpin:127.0.0.1:{port}: cannot bind UDP 127.0.0.1:{port}: "
            f"address in use") in r.stderr
    assert "Traceback" not in r.stderr


def test_a_bad_value_for_a_child_is_refused_before_anything_starts(tmp_path):
    r = mavhil("up", *_ports(), "--latency-ms", "-5", "--log-dir", str(tmp_path / "s"))
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith("mavhil up: argument --latency-ms:")
    r = mavhil("up", *_ports(), "--sitl-arg=--jitter-ms=-5", "--log-dir", str(tmp_path / "s"))
    assert r.returncode == 2 and "--jitter-ms" in r.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "s").exists()


def test_an_unknown_airframe_is_named_before_anything_starts(tmp_path):
    """The plant's own words for it (the same reader), before any child starts."""
    r = mavhil("up", *_ports(), "--airframe", "foo", "--log-dir", str(tmp_path / "s"))
    assert r.returncode == 2
    said = r.stderr.strip().splitlines()[-1]
    assert said.startswith("mavhil up: foo: airframe: no such preset; choose one of quad-1250")
    plant = mavhil("sitl", "--airframe", "foo", "--duration-s", "1")
    assert plant.returncode == 2
    assert said.removeprefix("mavhil up: ") == plant.stderr.strip().removeprefix("mavhil sitl: ")
    assert not (tmp_path / "s").exists()


def test_the_session_folder_is_named_by_the_start_time(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    when = datetime(2025, 3, 1, 14, 5, 9)
    first = up.session_dir(_args(), when)
    assert first == tmp_path / "mavhil" / "sessions" / "20250301-140509"
    first.mkdir(parents=True)
    assert up.session_dir(_args(), when).name == "20250301-140509-2"  # taken: a suffix
    assert up.session_dir(_args("--log-dir", "x"), when).name == "x"


def test_a_params_file_that_cannot_work_is_refused_by_its_flag(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("TPD_K_PH = 'high'\n")
    for path in (bad, tmp_path, tmp_path / "no" / "such" / "dir.toml"):
        with pytest.raises(up.ConfigError) as e:
            up.check_params_file(_args("--params", str(path)))
        assert e.value.source == "--params"
    up.check_params_file(_args("--params", str(tmp_path / "new.toml")))  # made at the 1st set


@needs_tmux
@pytest.mark.parametrize("size", [(80, 24), (160, 48)])
def test_kill_session_leaves_no_process(tmp_path, size):
    with TmuxUp(tmp_path, *size) as t:
        t.wait_for(r"GCS OK", timeout=60)
        pids = t.pids()
        assert len(pids) == 3, pids  # up, the plant, the companion
        t.kill_session()
        took = gone_within(t.pids)
        assert took is not None, f"left running: {t.pids()}"
    # the children closed their logs as on Ctrl-C: their summaries are there
    assert "frames" in (tmp_path / "sitl.log").read_text()
    assert "frames" in (tmp_path / "companion.log").read_text()
    for tlog in ("console.tlog", "companion.gcs.tlog", "companion.vehicle.tlog", "sitl.tlog"):
        assert (tmp_path / tlog).stat().st_size > 0, tlog


@needs_tmux
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_signalled_up_leaves_no_child(tmp_path, sig):
    """SIGTERM: up stops its children and exits 143; SIGKILL: the kernel stops them
    (PR_SET_PDEATHSIG)."""
    with TmuxUp(tmp_path, 80, 24) as t:
        t.wait_for(r"GCS OK", timeout=60)
        main = [p for p in t.pids()
                if b" up " in open(f"/proc/{p}/cmdline", "rb").read().replace(b"\0", b" ")]
        assert len(main) == 1
        os.kill(main[0], sig)
        took = gone_within(t.pids)
        assert took is not None, f"left running: {t.pids()}"
        if sig == signal.SIGTERM:
            t.wait_for(r"mavhil up: stopped \(SIGTERM\)", timeout=5)


def test_a_closed_terminal_ends_up_at_once_with_the_hang_up_status(tmp_path):
    """The terminal closes (its master side, as a terminal window does): up's last words
    could not be written (EIO) and ended it on a traceback, status 1, after a second of the
    interpreter's teardown. It exits 129 (SIGHUP), its children stopped."""
    import pty
    import subprocess
    import sys

    from tmux_pilot import stack_pids

    master, slave = pty.openpty()
    env = dict(os.environ, MAVLINK20="1", TERM="xterm-256color")
    proc = subprocess.Popen([sys.executable, "-m", "testbed.cli", "up", *_ports(),
                             "--log-dir", str(tmp_path)], stdin=slave, stdout=slave,
                            stderr=slave, env=env, start_new_session=True,
                            preexec_fn=lambda: __import__("fcntl").ioctl(
                                0, __import__("termios").TIOCSCTTY, 0))
    os.close(slave)
    try:
        ok = re.compile(rb"GCS (\x1b\[[0-9;]*m)*OK")  # the link panel, styled
        seen = b""
        end = time.monotonic() + 60.0
        while not ok.search(seen) and time.monotonic() < end and proc.poll() is None:
            r, _, _ = select.select([master], [], [], 0.2)
            if r:
                seen = (seen + os.read(master, 65536))[-200000:]
        assert ok.search(seen), seen[-2000:]
        assert len(stack_pids(str(tmp_path))) == 3
        os.close(master)  # the terminal goes: SIGHUP to up, EIO on what it writes
        master = None
        proc.wait(10.0)
        assert proc.returncode == 128 + signal.SIGHUP
        assert gone_within(lambda: stack_pids(str(tmp_path))) is not None
    finally:
        if master is not None:
            os.close(master)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in stack_pids(str(tmp_path)):
            os.kill(pid, signal.SIGKILL)
