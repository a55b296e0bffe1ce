"""Issue 15's acceptance, as a person at the terminal: bench/console_tmux.py's scripted person
at ``mavhil up`` in tmux (tests/helpers/tmux_pilot.py), in real time (about 35 s a size). It
opens and closes the parameter screen 5 times, pastes 0.58 into the tilt gain and reads it back
from the vehicle, presses SPACE inside the parameter editor's field while armed and sees the
vehicle disarm, flies take-off → climb → ATTITUDE → ALT_HOLD → land with no crash, reads the
target altitude and the battery % on screen; then ``mavhil log`` on the session's three tlogs
gives a summary and a PNG each; a second session closed with ``tmux kill-session`` leaves no
process (the 2 s is the bench's figure). The script kills its tmux and every process of the
stack whatever happens.

The suite flies 80 × 24, the size that cuts things off; ``MAVHIL_TMUX_SIZES=80x24,160x48``
flies more (160 × 48's layout is a snapshot test, and ``python bench/console_tmux.py --sizes
80x24,160x48`` flies both)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from tmux_pilot import have_tmux

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.skipif(not have_tmux(), reason="tmux is not installed")
@pytest.mark.parametrize("size", os.environ.get("MAVHIL_TMUX_SIZES", "80x24").split(","))
def test_a_person_flies_a_session_in_tmux(tmp_path, size):
    try:
        r = subprocess.run([sys.executable, str(ROOT / "bench" / "console_tmux.py"), "--sizes",
                            size, "--out", str(tmp_path), "--json"], capture_output=True,
                           text=True, timeout=600, cwd=ROOT)
    finally:  # the script ends its tmux and stack itself; if it was stopped, this does
        for pid in holding(str(tmp_path)):
            os.kill(pid, signal.SIGKILL)
    got = json.loads(r.stdout.strip().splitlines()[-1])[size]
    failed = {name: s.get("error", "")[-3000:] for name, s in got["steps"].items()
              if not s["ok"]}
    assert not failed, failed
    assert got["passed"] and r.returncode == 0
    assert got["param_echo"] == pytest.approx(0.58)
    assert got["target_altitude_m"] > 1.0 and 0 < got["battery_pct"] <= 100
    assert not got["plant_crash"]
    assert got["kill_session_left"] == []  # the stack ended (the seconds are the bench's)
    assert got["mavhil_log_status"] == 0 and len(got["pngs"]) == 3
    for png in got["pngs"]:
        assert Path(png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def holding(marker: str) -> list[int]:
    """Pids of the processes with ``marker`` in their command line, tmux's server too."""
    out = []
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and marker.encode() in (d / "cmdline").read_bytes():
                out.append(int(d.name))
        except OSError:
            pass
    return [p for p in out if p != os.getpid()]
