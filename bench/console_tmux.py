"""A scripted person at the pilot console, in tmux (issue 15's acceptance), at real time.

For each terminal size (``--sizes 80x24,160x48``): ``mavhil up --params FILE`` in a detached
tmux session of that size (tests/helpers/tmux_pilot.py: its own tmux server, free ports, a
session folder under ``--out``), then, reading the screen with ``capture-pane`` and typing
with ``send-keys`` as a person would:

1. opens and closes the parameter screen 5 times (each time the list complete: "51
   parameters");
2. types 0.6 into the tilt gain TPD_K_PH, then pastes 0.58 (tmux paste-buffer: bracketed
   paste) and reads 0.58 back: the vehicle's echo, a reload (ctrl+r), and the companion's
   parameter file;
3. arms, opens the parameter editor, puts the cursor in its value field and presses SPACE:
   the vehicle disarms (the screen's "vehicle DISARMED") and the field keeps its text;
4. flies: take-off (t) to ALT_HOLD, a climb on the climb stick (R held 1.5 s, then let go:
   it holds), ATTITUDE (m 1: the throttle takes over at the hover thrust; 3 s), ALT_HOLD
   (m 2), land (l) until "Landed: disarmed", with no crash on screen or in the plant's log;
5. reads the target altitude and the battery % off the screen;

then quits (ctrl+q), runs ``mavhil log`` on the session's tlogs (the console's, the
companion's, the plant's) with ``--plot``, and kills the tmux session whatever happened.
Last, a second session of the same size is closed as a terminal is (``tmux kill-session``
once the console is up): ``kill_session_s`` is the time until no process of it is left
(issue 15: within 2 s), ``kill_session_left`` the pids still running after 20 s.
Prints a line per step and, with ``--json``, ends with one object keyed by size.

    .venv/bin/python bench/console_tmux.py [--sizes 80x24,160x48] [--out DIR] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "helpers"))

from tmux_pilot import TmuxUp  # noqa: E402

ALT = r"ALT\s+(-?\d+\.\d+) m"
TGT = r"ALT\s+-?\d+\.\d+ m tgt\s+(-?\d+\.\d+) m"
BATT = r"BATT\s+\d+\.\d+ V ≈?(\d+) %"
ARMED = r"(?<!S )A R M E D"  # the banner armed, not the "A R M E D" in "D I S A R M E D"


class Step:
    def __init__(self, report: dict, name: str, t: TmuxUp):
        self.report, self.name, self.t = report, name, t

    def __enter__(self):
        home(self.t)
        self.t0 = time.monotonic()
        return self

    def __exit__(self, kind, exc, tb):
        ok = kind is None
        self.report["steps"][self.name] = {"ok": ok, "s": round(time.monotonic() - self.t0, 1),
                                           **({} if ok else {"error": str(exc)[-6000:]})}
        print(f"  {'ok  ' if ok else 'FAIL'} {self.name} ({time.monotonic() - self.t0:.1f} s)"
              + ("" if ok else f": {str(exc)[:300]}"), flush=True)
        return kind is AssertionError  # a failed step is reported; the next ones still run


def altitude(t: TmuxUp) -> float:
    return t.number(ALT)


def hold_key(t: TmuxUp, key: str, seconds: float, rate_hz: float = 25.0) -> None:
    """A key held down: the terminal's auto-repeat, ``rate_hz`` presses a second."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        t.keys(key, pace=False)
        time.sleep(1.0 / rate_hz)


def wait_until(cond, timeout: float, every: float = 0.2) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(every)
    return False


def saved(path: Path, name: str) -> float:
    """The value of ``name`` in a parameter file (NaN while it is not there)."""
    import tomllib

    try:
        return float(tomllib.loads(path.read_text()).get(name, math.nan))
    except (OSError, ValueError):
        return math.nan


def home(t: TmuxUp) -> None:
    """Back on the flight screen, whatever a failed step left open."""
    for _ in range(4):
        if re.search(r"\^a arm", t.screen()):
            return
        t.keys("Escape")


def fields(t: TmuxUp) -> list[str]:
    """The text in the parameter screen's two fields (search, value), as shown."""
    return [f.strip() for f in re.findall(r"▊  (.*?)\s*▎", t.screen())]


def field_shows(t: TmuxUp, pattern: str, which: int, timeout: float = 5.0) -> bool:
    """Whether field ``which`` (0 search, 1 value) comes to match ``pattern`` in time."""
    def match() -> bool:
        f = fields(t)
        return len(f) > which and re.fullmatch(pattern, f[which]) is not None
    return wait_until(match, timeout, every=0.1)


def start_editing(t: TmuxUp) -> None:
    """Enter on the table's row; the value field shows the value to replace. A person who
    sees nothing happen presses again (typed ahead of a slow console, the first enter can
    still reach the search field it left)."""
    for _ in range(3):
        t.keys("Enter")
        if field_shows(t, r"-?\d[\d.e+-]*", 1):
            return
    raise AssertionError("the value field never opened:\n" + t.screen())


def enter_value(t: TmuxUp, text: str, paste: bool = False) -> None:
    """Replace the value being edited with ``text`` (typed or pasted), seen, then send it."""
    (t.paste if paste else t.type)(text)
    assert field_shows(t, re.escape(text), 1), f"the field never showed {text}: {fields(t)}"
    t.keys("Enter")


def open_params(t: TmuxUp) -> None:
    t.keys("p")
    t.wait_for(r"(?m)^ \d+ parameters", timeout=30)  # the list whole (not "loading … n of N")


def close_params(t: TmuxUp) -> None:
    t.keys("Escape")
    t.wait_for(r"\^a arm", timeout=10)


def arm(t: TmuxUp) -> None:
    for _ in range(20):  # the estimator converges within seconds of the start
        t.keys("C-a")
        t.wait_for(r"ARM\?", timeout=5)
        t.keys("y")
        if wait_until(lambda: re.search(ARMED, t.screen()) is not None, 3.0):
            return
        time.sleep(1.0)
    raise AssertionError("never armed:\n" + t.screen())


def run_size(width: int, height: int, out: Path) -> dict:
    folder = out / f"session-{width}x{height}"
    params = folder / "params.toml"
    report: dict = {"size": f"{width}x{height}", "folder": str(folder), "steps": {}}
    print(f"{width}x{height}: session {folder}", flush=True)
    with TmuxUp(folder, width, height, "--params", str(params)) as t:
        t.wait_for(r"GCS OK", timeout=90)
        t.wait_for(r"D I S A R M E D", timeout=10)

        with Step(report, "parameter screen opened and closed 5 times", t):
            for _ in range(5):
                open_params(t)
                close_params(t)

        with Step(report, "0.58 pasted into TPD_K_PH and read back from the vehicle", t):
            open_params(t)
            t.keys("/")
            t.type("tpd_k_ph")
            assert field_shows(t, "tpd_k_ph", 0), fields(t)
            t.wait_for(r"(?m)^ TPD_K_PH\s", timeout=5)  # the one row left
            t.keys("Enter")  # to the table, on the one row
            start_editing(t)  # the value selected: what comes replaces it
            enter_value(t, "0.6")
            t.wait_for(r"echo 0\.6 ✓", timeout=10)
            start_editing(t)
            enter_value(t, "0.58", paste=True)
            t.wait_for(r"echo 0\.58 ✓", timeout=10)
            t.keys("C-r")  # the list again, from the vehicle
            t.wait_for(r"TPD_K_PH\s+0\.58\b", timeout=20)
            assert wait_until(lambda: abs(saved(params, "TPD_K_PH") - 0.58) < 1e-6, 5.0), \
                "not in the parameter file"
            report["param_echo"] = 0.58
            t.keys("Escape")  # the table
            close_params(t)

        with Step(report, "SPACE in the parameter editor's field disarms", t):
            arm(t)
            open_params(t)
            t.wait_for(r"vehicle ARMED", timeout=5)
            start_editing(t)  # the highlighted parameter: the focus in its value field
            field = fields(t)
            t.keys("Space")
            t.wait_for(r"vehicle DISARMED", timeout=5)
            after = fields(t)
            assert field == after, f"the field changed: {field} → {after}"
            report["field_kept"] = after
            t.keys("Escape")
            close_params(t)

        with Step(report, "take-off to ALT_HOLD", t):
            t.keys("t")
            t.wait_for(ARMED, timeout=10)
            assert wait_until(lambda: altitude(t) > 1.3 and "ALT_HOLD" in t.screen(), 30.0), \
                t.screen()
            report["altitude_after_takeoff_m"] = altitude(t)

        with Step(report, "climb on the climb stick, let go: it holds", t):
            start = altitude(t)
            hold_key(t, "r", 1.5)
            time.sleep(1.5)
            high = altitude(t)
            assert high > start + 0.8, f"{start} → {high}"
            time.sleep(2.0)
            held = altitude(t)
            assert abs(held - high) < 0.5, f"did not hold: {high} → {held}"
            report["altitude_after_climb_m"] = held
            report["target_altitude_m"] = t.number(TGT)
            report["battery_pct"] = t.number(BATT)
            assert "hold alt" in t.screen()

        with Step(report, "ATTITUDE: the throttle takes over at the hover thrust", t):
            before = altitude(t)
            t.keys("m")
            t.wait_for(r"mode: 1", timeout=5)
            t.keys("1")
            t.wait_for(r"thrust \d+ %", timeout=5)
            time.sleep(3.0)
            after = altitude(t)
            report["attitude_mode_altitude_change_m"] = round(after - before, 2)
            assert abs(after - before) < 1.5 and after > 0.5, f"{before} → {after}"

        with Step(report, "ALT_HOLD", t):
            t.keys("m")
            t.wait_for(r"mode: 1", timeout=5)
            t.keys("2")
            t.wait_for(r"hold alt", timeout=5)
            time.sleep(2.0)
            assert altitude(t) > 0.5

        with Step(report, "land: landed and disarmed, no crash", t):
            t.keys("l")
            t.wait_for(r"D I S A R M E D", timeout=60)
            screen = t.screen()
            assert "CRASH" not in screen, screen
            report["final_altitude_m"] = altitude(t)

        t.keys("C-q")
        wait_until(lambda: not t.alive(), 15.0)
        report["up_exit"] = t.screen().strip().splitlines()[-1:] or []
    sitl_log = (folder / "sitl.log").read_text(errors="replace")
    report["plant_crash"] = "crash" in sitl_log.lower()
    report["plant_events"] = [x for x in sitl_log.splitlines() if x.startswith("plant ")]
    tlogs = [str(folder / n) for n in ("console.tlog", "companion.gcs.tlog", "sitl.tlog")]
    png = folder / "review.png"
    log = subprocess.run([sys.executable, "-m", "testbed.cli", "log", *tlogs, "--plot",
                          str(png)], capture_output=True, text=True, timeout=300, cwd=ROOT)
    report["mavhil_log"] = log.stdout
    report["mavhil_log_status"] = log.returncode
    report["pngs"] = sorted(str(p) for p in folder.glob("review-*.png"))
    report["passed"] = all(s["ok"] for s in report["steps"].values()) \
        and not report["plant_crash"]
    return report


def kill_session(width: int, height: int, folder: Path, limit_s: float = 20.0
                 ) -> tuple[float, list[int]]:
    """``tmux kill-session`` on a running stack: (seconds until its last process was gone, NaN
    if some still ran after ``limit_s``; the pids left then, which the session's close kills)."""
    with TmuxUp(folder, width, height) as t:
        t.wait_for(r"GCS OK", timeout=90)
        t.kill_session()
        start = time.monotonic()
        if wait_until(lambda: not t.pids(), limit_s, every=0.02):
            return round(time.monotonic() - start, 2), []
        return math.nan, t.pids()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="80x24,160x48")
    ap.add_argument("--out", default=None, help="folder for the sessions (default: a temp one)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="mavhil-tmux-"))
    reports = {}
    for size in args.sizes.split(","):
        w, h = map(int, size.split("x"))
        reports[size] = run_size(w, h, out)
        took, left = kill_session(w, h, out / f"killed-{size}")
        reports[size]["kill_session_s"], reports[size]["kill_session_left"] = took, left
        print(f"  tmux kill-session: no process left after {took:.2f} s", flush=True)
        print(reports[size]["mavhil_log"])
    if args.json:
        print(json.dumps({k: {x: v for x, v in r.items() if x != "mavhil_log"}
                          for k, r in reports.items()}))
    return 0 if all(r["passed"] for r in reports.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
