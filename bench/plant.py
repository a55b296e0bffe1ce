"""Benchmark the plant: µs per physics step and real-time factor, 60 s of flight at 1000 Hz.

The vehicle starts hovering at 10 m and holds altitude with a hover-ish command (the motors'
hover command plus a small altitude PD on truth, once per 20 ms frame, all motors equal);
with all sensors on when sitl/sensors/suite.py provides ``SensorSuite`` (default config), else
the physics alone; the fused flight loop compiled as a lockstep plant has it (sitl/jit.py),
``--python`` in Python. Rows: physics only, and physics + sensors (per step, all-in: motors,
rigid body, battery, ground, sensor accumulation, and one ``sample`` per frame).

    .venv/bin/python bench/plant.py [--airframe quad-1250] [--seconds 60] [--json]

``--json``: the last line is ``{"us_per_step": …, "realtime_factor": …}`` for the all-in run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

import mavhil  # noqa: F401
from mavhil.airframe import load_airframe
from sitl.plant import InitialState, Plant
from sitl.state import ActuatorCommand

FRAME = 0.02  # s, one radio frame


def make_suite(airframe, rate: float):
    try:
        from sitl.sensors.suite import SensorSuite
    except ImportError:
        return None
    return SensorSuite(airframe, rng=np.random.default_rng(1), physics_dt=1.0 / rate)


def fly(airframe, seconds: float, rate: float, sensors,
        compiled: bool = True) -> tuple[float, int, Plant]:
    plant = Plant(airframe, physics_rate=rate, sensors=sensors,
                  initial=InitialState(p_w=(0.0, 0.0, -10.0)), compiled=compiled)
    motor, v_nom = airframe.motor, airframe.battery.nominal_v
    omega_h = airframe.hover_omega()
    frames = int(round(seconds / FRAME))
    steps = 0
    t0 = time.perf_counter()
    for _ in range(frames):
        tr = plant.truth()
        # altitude PD about 10 m, as a fraction of the hover speed
        dz = tr.p_w[2] + 10.0
        scale = max(0.5, min(1.5, 1.0 + 0.05 * dz + 0.05 * tr.v_w[2]))
        u = motor.command(omega_h * scale ** 0.5, tr.battery_voltage, v_nom)
        plant.set_command(ActuatorCommand((u,) * airframe.n_rotors))
        plant.frame(FRAME)
        steps += int(round(FRAME * rate))
    elapsed = time.perf_counter() - t0
    return elapsed, steps, plant


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--airframe", default="quad-1250")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs of each kind; the fastest is reported (other load on the machine)")
    ap.add_argument("--python", action="store_true",
                    help="the fused flight loop in Python (default: compiled, as a lockstep "
                         "plant flies it: sitl/jit.py)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    airframe = load_airframe(args.airframe)

    def best(make_sensors):
        runs = [fly(airframe, args.seconds, args.rate, make_sensors(), not args.python)
                for _ in range(max(1, args.repeat))]
        return min(runs, key=lambda r: r[0])

    rows = [("physics only", *best(lambda: None))]
    if make_suite(airframe, args.rate) is not None:
        rows.append(("physics + all sensors (SensorSuite default config)",
                     *best(lambda: make_suite(airframe, args.rate))))
    else:
        rows.append(("(no sitl.sensors.suite.SensorSuite: physics only)", *rows[0][1:]))

    print(f"plant benchmark: {airframe.name}, {args.seconds:g} s of flight at {args.rate:g} Hz, "
          f"{FRAME * 1e3:g} ms frames, fastest of {max(1, args.repeat)}")
    print(f"{'run':52s} {'µs/step':>8s} {'× real time':>12s} {'final alt m':>12s}")
    for name, el, n, p in rows:
        print(f"{name:52s} {el / n * 1e6:8.2f} {args.seconds / el:12.1f} "
              f"{-p.truth().p_w[2]:12.3f}")
    name, el, n, _ = rows[-1]
    if args.json:
        print(json.dumps({"us_per_step": round(el / n * 1e6, 3),
                          "realtime_factor": round(args.seconds / el, 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
