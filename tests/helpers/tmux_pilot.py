"""A person at a terminal, scripted: ``mavhil up`` in a detached tmux session of a given size,
keys sent with ``tmux send-keys``, the screen read with ``tmux capture-pane -p``.

``TmuxUp`` uses its own tmux server (``-L``, a socket of its own), free loopback ports and its
own session folder (its signing key there too: ``XDG_CONFIG_HOME``), so it neither sees nor
disturbs another tmux or stack, nor the user's configuration; ``close()`` kills the
session and the server and then, by pid, any process still holding the session folder in its
command line (each of the stack's programs does), so nothing outlives it even on failure.
Every wait is bounded. Used by tests/testbed/test_up_tmux.py and bench/console_tmux.py.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["TmuxUp", "free_udp_ports", "have_tmux", "stack_pids"]


def have_tmux() -> bool:
    return shutil.which("tmux") is not None


def free_udp_ports(n: int) -> list[int]:
    """``n`` UDP ports free on 127.0.0.1 now (bound and released together)."""
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def stack_pids(marker: str) -> list[int]:
    """Pids of the processes whose command line contains ``marker`` (from /proc)."""
    out = []
    me = os.getpid()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == me:
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if marker in cmd and "tmux" not in cmd.split(" ")[0]:
            out.append(int(d.name))
    return out


class TmuxUp:
    """``mavhil up`` in tmux (module docstring)."""

    def __init__(self, folder: Path, width: int = 80, height: int = 24, *up_args: str,
                 python: str = sys.executable, pace_s: float = 0.15):
        self.pace_s = pace_s  # a person's pause after each key or text (a focus change
        # takes effect after the keys already queued, as for a person typing ahead)
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.server = f"mavhil-{os.getpid()}-{id(self) & 0xFFFF}"
        self.session = "up"
        vehicle, console = free_udp_ports(2)
        # the signing key made in the session folder, never in the user's config folder
        env = (f"cd {os.getcwd()} && MAVLINK20=1 XDG_CONFIG_HOME={self.folder / 'config'} "
               f"exec {python} -m testbed.cli up")
        argv = ["--vehicle-port", str(vehicle), "--gcs-port", str(console),
                "--gcs-extra-port", "0", "--log-dir", str(self.folder), *up_args]
        self.command = f"{env} {' '.join(argv)}"
        # the pane stays when up exits, so what it printed last can be read
        self._tmux("new-session", "-d", "-s", self.session, "-x", str(width), "-y",
                   str(height), self.command, ";", "set-option", "-t", self.session,
                   "remain-on-exit", "on")

    def _tmux(self, *args: str) -> str:
        r = subprocess.run(["tmux", "-L", self.server, *args], capture_output=True, text=True,
                           timeout=10)
        return r.stdout

    # ------------------------------------------------------------ the person
    def screen(self) -> str:
        return self._tmux("capture-pane", "-p", "-t", self.session)

    def keys(self, *keys: str, pace: bool = True) -> None:
        """tmux key names ("p", "Escape", "Space", "C-a", "Enter")."""
        self._tmux("send-keys", "-t", self.session, *keys)
        if pace:
            time.sleep(self.pace_s)

    def type(self, text: str) -> None:
        self._tmux("send-keys", "-t", self.session, "-l", text)
        time.sleep(self.pace_s)

    def paste(self, text: str) -> None:
        """As a terminal pastes (bracketed paste, when the program asked for it)."""
        self._tmux("set-buffer", "--", text)
        self._tmux("paste-buffer", "-p", "-t", self.session)
        time.sleep(self.pace_s)

    def wait_for(self, pattern: str, timeout: float = 20.0, every: float = 0.1) -> re.Match:
        """The first match of the regex ``pattern`` on the screen, waiting at most
        ``timeout`` s; AssertionError with the screen when it never shows."""
        end = time.monotonic() + timeout
        screen = ""
        while time.monotonic() < end:
            screen = self.screen()
            m = re.search(pattern, screen)
            if m:
                return m
            if not self.alive():
                break
            time.sleep(every)
        raise AssertionError(f"never saw {pattern!r}; the screen:\n{screen}")

    def number(self, pattern: str) -> float:
        """A number the screen shows now (``pattern`` with one group)."""
        return float(self.wait_for(pattern, timeout=5.0).group(1))

    # ------------------------------------------------------------ the processes
    def alive(self) -> bool:
        """The pane's program (up) still runs."""
        return self._tmux("display-message", "-p", "-t", self.session,
                          "#{pane_dead}").strip() == "0"

    def pids(self) -> list[int]:
        return stack_pids(str(self.folder))

    def kill_session(self) -> None:
        self._tmux("kill-session", "-t", self.session)

    def close(self) -> None:
        try:
            self._tmux("kill-server")
        except (OSError, subprocess.SubprocessError):
            pass
        for pid in self.pids():
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
