"""Soak: plant and companion in real time for ``--minutes``, holding altitude, watched.

The plant (``mavhil sitl --clock realtime``) and the companion run as processes on 127.0.0.1
(testbed/live.py), the plant sending to the companion directly (no man in the middle), a ground station sending HEARTBEAT at 1 Hz and centred MANUAL_CONTROL at
25 Hz (z = 500: hold). The vehicle takes off to ``--altitude`` and holds in ALT_HOLD; after
``--settle-s`` the watch begins. Every second each process's resident memory and CPU time are
read from /proc; every truth sample (the plant's own state, not the companion's estimate) is
checked against the hold altitude.

Keys (the last line with ``--json``):

- ``rss_growth_mb``: the worst process's resident memory at the end minus at the start of the
  watch (``rss_mb`` has each process's start and end);
- ``cpu_pct``: per process, CPU time over wall time (100 = one core);
- ``frames_lost``: sensor frames the plant sent during the watch that no setpoint answered,
  from the plant's own tlog (both directions, as they passed; read at the end);
- ``failsafe_trips``: failsafe STATUSTEXTs (link lost, landing) and any time the vehicle left
  ALT_HOLD or disarmed;
- ``max_altitude_error_m``: the largest |altitude − hold| of the truth during the watch.

The pack: a hover drains the airframe's own in about nine minutes (quad-1250's 2200 mAh), and
its failsafe then lands, as it should; a soak is not a battery test, so both programs fly a
copy of the airframe whose pack holds ``--minutes`` / 4 times as much (at least its own), the
same mass (``soak-airframe.toml`` in the work folder).

The run passes when no failsafe tripped, the altitude stayed within 0.2 m and every process
grew at most 5 MB (issue 14); the exit status says so.

    python bench/soak.py [--minutes 30] [--altitude 1.5] [--airframe NAME] [--json]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mavhil.contract import CUSTOM_MODE, Mode  # noqa: E402
from testbed.live import Live  # noqa: E402

PROCESSES = ("sitl", "companion")
ANSWER_WINDOW_S = 1.0  # a frame sent this close to the end may be answered after it
FAILSAFE_TEXTS = ("link lost", "still lost", "landing", "Battery")
ALTITUDE_BAND_M = 0.2
RSS_GROWTH_MB = 5.0


class Watch:
    """What the soak has seen so far; ``poll()`` takes in what the Live recorded since."""

    def __init__(self, live: Live, hold_m: float):
        self.live, self.hold_m = live, hold_m
        self.start = time.monotonic()
        self._seen = {"samples": self.start, "heartbeats": self.start, "texts": self.start}
        self.max_error = 0.0
        self.frames_lost: int | None = None  # read from the plant's tlog at the end
        self.trips: list[str] = []
        self._was_holding = True
        self.cpu0 = {p: live.cpu_seconds(p) for p in PROCESSES}
        self.rss0 = {p: live.rss_mb(p) for p in PROCESSES}

    def _new(self, kind: str, records) -> list:
        since = self._seen[kind]
        fresh = [r for r in list(records) if r[0] > since] if kind != "samples" else \
            [s for s in list(records) if s.wall > since]
        if fresh:
            last = fresh[-1]
            self._seen[kind] = last.wall if kind == "samples" else last[0]
        return fresh

    def poll(self) -> None:
        live = self.live
        for s in self._new("samples", live.samples):
            self.max_error = max(self.max_error, abs(s.altitude - self.hold_m))
        for wall, armed, mode in self._new("heartbeats", live.heartbeats):
            holding = armed and mode == CUSTOM_MODE[Mode.ALT_HOLD]
            if self._was_holding and not holding:
                self.trips.append(f"{wall - self.start:.1f} s: left ALT_HOLD "
                                  f"(armed {armed}, mode {mode})")
            self._was_holding = holding
        for wall, text in self._new("texts", live.texts):
            if any(t in text for t in FAILSAFE_TEXTS):
                self.trips.append(f"{wall - self.start:.1f} s: {text}")

    def result(self) -> dict:
        wall = time.monotonic() - self.start
        live = self.live
        rss = {p: (round(self.rss0[p], 1), round(live.rss_mb(p), 1)) for p in PROCESSES}
        return {
            "minutes": round(wall / 60.0, 2),
            "rss_growth_mb": round(max(end - start for start, end in rss.values()), 2),
            "rss_mb": rss,
            "cpu_pct": {p: round(100.0 * (live.cpu_seconds(p) - self.cpu0[p]) / wall, 1)
                        for p in PROCESSES},
            "frames_lost": self.frames_lost,
            "failsafe_trips": len(self.trips),
            "trips": self.trips[:20],
            "max_altitude_error_m": round(self.max_error, 3),
        }


def soak_airframe(work: Path, airframe: str, minutes: float) -> Path:
    """A copy of ``airframe`` (a bundled name or a TOML file) whose pack holds ``minutes`` / 4
    times its capacity, at least its own (the module docstring)."""
    source = Path(airframe) if airframe.endswith(".toml") else \
        resources.files("mavhil") / "airframes" / f"{airframe}.toml"
    text = source.read_text()
    scale = max(1.0, minutes / 4.0)
    text, n = re.subn(r"(?m)^(capacity_mah\s*=\s*)([0-9.]+)",
                      lambda m: f"{m[1]}{float(m[2]) * scale:.0f}", text)
    if n != 1:
        raise SystemExit(f"{source}: no single capacity_mah to scale")
    work.mkdir(parents=True, exist_ok=True)
    path = work / "soak-airframe.toml"
    path.write_text(text)
    return path


def passed(r: dict) -> bool:
    return (r["failsafe_trips"] == 0 and r["max_altitude_error_m"] <= ALTITUDE_BAND_M
            and r["rss_growth_mb"] <= RSS_GROWTH_MB)


def soak(work: Path, minutes: float, hold_m: float, settle_s: float, airframe: str,
         progress) -> dict:
    extra = ("--airframe", str(soak_airframe(work, airframe, minutes)))
    with Live(work, mitm=False, sticks_hz=25.0, companion_args=extra, sitl_args=extra) as live:
        live.take_off(hold_m)
        time.sleep(settle_s)
        watch = Watch(live, hold_m)
        end = watch.start + minutes * 60.0
        next_report = watch.start + 60.0
        while time.monotonic() < end:
            time.sleep(1.0)
            watch.poll()
            if not all(live.alive(p) for p in PROCESSES):
                watch.trips.append("a process exited: " + ", ".join(
                    p for p in PROCESSES if not live.alive(p)))
                break
            if time.monotonic() >= next_report:
                next_report += 60.0
                progress(watch.result())
        watch.poll()
        epoch = time.time() - time.monotonic()  # the tlog's times are the wall clock's
        watch.frames_lost = unanswered(work / "sitl.tlog", watch.start + epoch,
                                       time.monotonic() + epoch - ANSWER_WINDOW_S)
        return watch.result()


def unanswered(tlog: Path, start: float, end: float) -> int:
    """Frames (HIGHRES_IMU) the plant sent between epoch times ``start`` and ``end`` that no
    HIL_ACTUATOR_CONTROLS in its tlog answered (by the frame's time_usec)."""
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(str(tlog), dialect="development")
    sent, answered = set(), set()
    while (msg := log.recv_match(type=["HIGHRES_IMU", "HIL_ACTUATOR_CONTROLS"])) is not None:
        if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
            answered.add(msg.time_usec)
        elif start <= msg._timestamp <= end:
            sent.add(msg.time_usec)
    return len(sent - answered)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--altitude", type=float, default=1.5, help="hold altitude, m")
    ap.add_argument("--settle-s", type=float, default=5.0,
                    help="s after the take-off before the watch begins")
    ap.add_argument("--airframe", default="quad-1250",
                    help="both programs' airframe, a bundled name or a TOML file")
    ap.add_argument("--keep", metavar="DIR", help="keep the processes' logs and tlogs here")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    def progress(r: dict) -> None:
        print(f"{r['minutes']:6.1f} min  rss {r['rss_mb']}  cpu {r['cpu_pct']}  "
              f"trips {r['failsafe_trips']}  "
              f"max |dz| {r['max_altitude_error_m']:.3f} m", flush=True)

    with tempfile.TemporaryDirectory(prefix="mavhil-soak-") as tmp:
        r = soak(Path(args.keep or tmp), args.minutes, args.altitude, args.settle_s,
                 args.airframe, progress)
    print()
    print(f"{'process':<10} {'rss start MB':>13} {'rss end MB':>11} {'cpu %':>7}")
    for p in PROCESSES:
        start, end = r["rss_mb"][p]
        print(f"{p:<10} {start:>13.1f} {end:>11.1f} {r['cpu_pct'][p]:>7.1f}")
    print(f"minutes {r['minutes']}, frames lost {r['frames_lost']}, failsafe trips "
          f"{r['failsafe_trips']}, max altitude error {r['max_altitude_error_m']:.3f} m, "
          f"rss growth {r['rss_growth_mb']:.2f} MB: {'PASS' if passed(r) else 'FAIL'}")
    for trip in r["trips"]:
        print(f"  trip: {trip}")
    if args.json:
        print(json.dumps({k: r[k] for k in ("rss_growth_mb", "cpu_pct", "frames_lost",
                                            "failsafe_trips", "max_altitude_error_m",
                                            "minutes")}))
    return 0 if passed(r) else 1


if __name__ == "__main__":
    sys.exit(main())
