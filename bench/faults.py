"""Faults with real processes, timed: what tests/faults checks, measured over ``--runs``.

Plant and companion run as processes on 127.0.0.1 (testbed/live.py), hovering at 1.5 m in
ALT_HOLD, the vehicle's truth from the plant's own stream. Each run, on a fresh stack:

- **plant killed** (``kill -9`` of ``mavhil sitl``): ``link_lost_s``, from the kill to the
  companion's "Vehicle link lost" STATUSTEXT on the ground station's link; then a new plant
  is started (its clock at 0, on the ground): ``new_vehicle_s``, from its start to "New
  vehicle"; ``rearmed_hover_s``, from the take-off command to hovering at 1 m again;
- **companion killed** (``kill -9`` of ``mavhil companion``): the plant lands by itself
  (``--on-command-loss land``: no setpoint for 0.5 s, it levels, holds its height for a
  second and descends at 0.5 m/s): ``own_descent_s``, from the kill to its descent (the
  truth sinking faster than 0.2 m/s);
  ``companion_kill_ground_s`` to the ground, ``touchdown_mps`` the sink rate as it arrived;
- **ground station silent** (no heartbeat, no sticks): ``gcs_failsafe_s``, from its last
  heartbeat to "GCS link lost"; ``gcs_landed_s``, from the failsafe to landed and disarmed.

Each key is the median of the runs (the list of each with ``--json``).

    python bench/faults.py [--runs 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from testbed.live import Live  # noqa: E402

HOLD_M = 1.5
GROUND_M = 0.03


def _since(start: float, end: float | None) -> float | None:
    return None if end is None else round(end - start, 3)


def _on_ground(live: Live, after: float):
    return lambda: (s := live.truth()) is not None and s.wall > after and s.altitude < GROUND_M


def touchdown_speed(live: Live, since: float) -> float | None:
    """The sink rate (m/s) in the 0.3 s before the vehicle first reached the ground."""
    samples = [s for s in list(live.samples) if s.wall >= since]
    touch = next((s.wall for s in samples if s.altitude < GROUND_M), None)
    if touch is None:
        return None
    return round(max(-s.climb for s in samples if touch - 0.3 <= s.wall <= touch), 2)


def plant_killed(work: Path) -> dict:
    with Live(work) as live:
        live.take_off(HOLD_M)
        killed = live.kill("sitl")
        lost = live.wait_until(lambda: live.first_text("Vehicle link lost", killed), 3.0)
        live.spawn("sitl")
        started = time.monotonic()
        new = live.wait_until(lambda: live.first_text("New vehicle", started), 5.0)
        asked = time.monotonic()
        live.take_off(1.0)
        hover = live.wait_until(lambda: live.hovering(1.0), 15.0)
        return {"link_lost_s": _since(killed, lost), "new_vehicle_s": _since(started, new),
                "rearmed_hover_s": _since(asked, hover)}


def companion_killed(work: Path) -> dict:
    with Live(work) as live:
        live.take_off(HOLD_M)
        killed = live.kill("companion")
        # the plant's own landing begins where the truth starts down at its safe rate
        sinking = live.wait_until(lambda: (s := live.truth()) is not None and s.wall > killed
                                  and s.climb < -0.2, 5.0)
        ground = live.wait_until(_on_ground(live, killed), 15.0)
        return {"own_descent_s": _since(killed, sinking),
                "companion_kill_ground_s": _since(killed, ground),
                "touchdown_mps": touchdown_speed(live, killed)}


def gcs_silent(work: Path) -> dict:
    with Live(work) as live:
        live.take_off(HOLD_M)
        last_beat = time.monotonic()
        live.gcs_alive = False
        lost = live.wait_until(lambda: live.first_text("GCS link lost", last_beat), 10.0)
        start = lost if lost is not None else last_beat
        disarmed = live.wait_until(lambda: live.setpoints and not live.setpoints[-1][2]
                                   and live.truth().altitude < 0.05, 40.0)
        return {"gcs_failsafe_s": _since(last_beat, lost), "gcs_landed_s": _since(start, disarmed)}


FAULTS = (plant_killed, companion_killed, gcs_silent)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    runs: dict[str, list] = {}
    with tempfile.TemporaryDirectory(prefix="mavhil-faults-") as tmp:
        for k in range(args.runs):
            for fault in FAULTS:
                for key, value in fault(Path(tmp) / f"{fault.__name__}-{k}").items():
                    runs.setdefault(key, []).append(value)
                print(f"run {k + 1}: {fault.__name__} done", flush=True)
    medians = {key: _median(values) for key, values in runs.items()}
    print()
    print(f"{'figure':<26} {'median':>8}   runs")
    for key, values in runs.items():
        m = medians[key]
        print(f"{key:<26} {'—' if m is None else f'{m:.2f}':>8}   {values}")
    if args.json:
        print(json.dumps({**medians, "runs": runs}))


def _median(values: list) -> float | None:
    seen = [v for v in values if v is not None]
    return round(statistics.median(seen), 3) if len(seen) == len(values) else None


if __name__ == "__main__":
    main()
