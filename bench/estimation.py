"""Estimator benchmark: a seeded 60 s multirotor flight at 50 Hz, every estimator against truth.

    python bench/estimation.py [--source plant|synthetic] [--seed N] [--json]

The flight: hover for 15 s, then 30–45° tilts back and forth (roll and pitch sinusoids of
9 s and 7 s) with the horizontal accelerations they bring, and a slow yaw (0.08 rad/s).

- ``--source plant`` (the default when ``sitl`` is importable): the real plant
  (``sitl.plant.Plant``, quad-1250 airframe, 1 kHz physics) with its sensor suite
  (``sitl.sensors.suite.SensorSuite``, default figures: MPU-6000 noise, motor vibration, 5 Hz
  GPS with 0.15 s delay, ...), flown by the plant's emulated on-board attitude controller
  tracking the profile, collective thrust holding 10 m.
- ``--source synthetic``: the kinematic multirotor of tests/estimators/estim_synth.py (thrust
  along body z, rotor drag on accel x/y, 10 Hz GPS with 0.1 s delay).

Printed per estimator: RMS and max tilt error in hover (2–15 s) and manoeuvring (15–60 s),
RMS and max heading error (2–60 s), CPU µs per update (process time, so other load on the
machine does not count). "naive" variants assume f ≈ −g (the textbook accelerometer model);
the others use the multirotor model (gating, GPS velocity matching / drag). With ``--json``
the last line is one object keyed by estimator name, each
``{"hover_tilt_rms_deg", "maneuver_tilt_rms_deg", "heading_rms_deg", "us_per_update"}``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "estimators"))

from companion.estimators import (AhrsPassthrough, AttitudeEkf, AttitudeEkfConfig,  # noqa: E402
                                  ComplementaryConfig, ComplementaryFilter, NavEkf,
                                  NavEkfConfig)
from estim_synth import MAG_NED, Noise, bench_profile, fly, tilt_heading_error  # noqa: E402
from mavhil.geometry import euler_to_quat  # noqa: E402

DURATION, RATE = 60.0, 50.0


def plant_flight(seed: int):
    """Frames and truth from the real plant and sensor suite."""
    from mavhil.airframe import load_airframe
    from sitl.flight_controller import AttitudeTarget, OnboardFlightController
    from sitl.plant import InitialState, Plant
    from sitl.sensors.config import SensorConfig
    from sitl.sensors.suite import SensorSuite
    from sitl.state import ActuatorCommand

    frame = load_airframe("quad-1250")
    config = SensorConfig()
    rng = np.random.default_rng(seed)
    suite = SensorSuite(frame, config, rng, physics_dt=0.001)
    q0 = euler_to_quat(*bench_profile(0.0))
    plant = Plant(frame, sensors=suite, rng=rng,
                  initial=InitialState(p_w=(0.0, 0.0, -10.0), q_wb=q0))
    fc = OnboardFlightController(frame)
    t_max = frame.max_thrust()
    weight = frame.mass * 9.80665
    frames, truth = [], []
    steps = int(round(1.0 / (RATE * plant.dt)))
    for k in range(int(DURATION * RATE)):
        for i in range(steps):
            if i % 4 == 0:  # the on-board loops at 250 Hz
                tr = plant.truth()
                t = tr.t
                q_d = euler_to_quat(*bench_profile(t))
                r22 = 1.0 - 2.0 * (tr.q_wb[1] ** 2 + tr.q_wb[2] ** 2)
                # altitude hold: vertical force m (g + 1.0 e_z + 2.0 v_z) / cos θ
                fz = weight + frame.mass * (1.0 * (tr.p_w[2] + 10.0) + 2.0 * tr.v_w[2])
                fc.set_target(AttitudeTarget(q_d, thrust=min(0.95, fz / max(r22, 0.5) / t_max)))
                plant.set_command(ActuatorCommand(fc.update(tr.q_wb, tr.omega_b,
                                                            tr.battery_voltage)))
            plant.step()
        tr = plant.truth()
        frames.append(suite.sample(tr))
        truth.append(tr)
    mag_w = config.mag.earth_field()
    n_omega = frame.n_rotors * frame.hover_omega()
    drag_c = (frame.drag.linear[0] + frame.drag.rotor_drag * n_omega) / frame.mass
    return frames, truth, mag_w, drag_c


def synthetic_flight(seed: int):
    frames, truth = fly(DURATION, bench_profile, Noise(), seed=seed, rate=RATE)
    return frames, truth, MAG_NED, 0.25


def estimators(truth0, mag_w, drag_c, with_ahrs: bool):
    q0 = truth0.q_wb
    out = {
        "complementary": lambda: ComplementaryFilter(ComplementaryConfig(q0=q0, mag_w=mag_w)),
        "complementary_naive": lambda: ComplementaryFilter(ComplementaryConfig(
            q0=q0, mag_w=mag_w, accel_model="naive")),
        "complementary_triad": lambda: ComplementaryFilter(ComplementaryConfig(
            q0=q0, mag_w=mag_w, method="triad")),
        "attitude_ekf": lambda: AttitudeEkf(AttitudeEkfConfig(q0=q0, mag_w=mag_w)),
        "attitude_ekf_naive": lambda: AttitudeEkf(AttitudeEkfConfig(q0=q0, mag_w=mag_w,
                                                                    accel_model="naive")),
        "nav_ekf": lambda: NavEkf(NavEkfConfig(q0=q0, p0=truth0.p_w, mag_w=mag_w,
                                               drag_c=drag_c)),
    }
    if with_ahrs:
        out["ahrs_passthrough"] = AhrsPassthrough
    return out


def score(make, frames, truth):
    est = make()
    dt = 1.0 / RATE
    qs = []
    update = est.update
    t0 = time.process_time()
    for fr in frames:
        qs.append(update(fr, dt).q_wb)
    cpu = time.process_time() - t0
    errs = np.degrees(np.array([tilt_heading_error(q, tr.q_wb) for q, tr in zip(qs, truth)]))
    ts = np.array([tr.t for tr in truth])
    hover = (ts >= 2.0) & (ts < 15.0)
    man = ts >= 15.0
    settled = ts >= 2.0
    rms = lambda a: float(math.sqrt(np.mean(a ** 2)))  # noqa: E731
    return {
        "hover_tilt_rms_deg": rms(errs[hover, 0]),
        "maneuver_tilt_rms_deg": rms(errs[man, 0]),
        "heading_rms_deg": rms(errs[settled, 1]),
        "us_per_update": cpu / len(frames) * 1e6,
        "hover_tilt_max_deg": float(np.max(errs[hover, 0])),
        "maneuver_tilt_max_deg": float(np.max(errs[man, 0])),
        "heading_max_deg": float(np.max(np.abs(errs[settled, 1]))),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--source", choices=("plant", "synthetic"), default=None)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    source = args.source
    if source is None:
        try:
            import sitl.plant  # noqa: F401
            import sitl.sensors.suite  # noqa: F401
            source = "plant"
        except ImportError:
            source = "synthetic"
    frames, truth, mag_w, drag_c = (plant_flight if source == "plant" else
                                    synthetic_flight)(args.seed)
    tilt_max = max(math.degrees(math.acos(max(-1.0, min(1.0, 1 - 2 * (t.q_wb[1] ** 2 +
                                                                     t.q_wb[2] ** 2)))))
                   for t in truth)
    v_max = max(math.hypot(t.v_w[0], t.v_w[1]) for t in truth)
    print(f"source {source}, seed {args.seed}: {DURATION:.0f} s at {RATE:.0f} Hz, "
          f"max tilt {tilt_max:.1f}°, max horizontal speed {v_max:.1f} m/s, "
          f"k_d/m {drag_c:.3f} 1/s")
    with_ahrs = any(f.attitude is not None for f in frames)
    results = {}
    head = (f"{'estimator':22s} {'hover tilt':>17s} {'manoeuvre tilt':>17s} "
            f"{'heading':>17s} {'µs/update':>10s}")
    print(head)
    print(f"{'':22s} {'rms / max °':>17s} {'rms / max °':>17s} {'rms / max °':>17s}")
    for name, make in estimators(truth[0], mag_w, drag_c, with_ahrs).items():
        r = score(make, frames, truth)
        results[name] = r
        print(f"{name:22s} {r['hover_tilt_rms_deg']:8.3f} / {r['hover_tilt_max_deg']:6.2f} "
              f"{r['maneuver_tilt_rms_deg']:8.3f} / {r['maneuver_tilt_max_deg']:6.2f} "
              f"{r['heading_rms_deg']:8.3f} / {r['heading_max_deg']:6.2f} "
              f"{r['us_per_update']:10.1f}")
    print("targets: hover RMS tilt ≤ 0.5°, manoeuvring ≤ 1.0°; ≤ 100 µs complementary, "
          "≤ 400 µs attitude EKF")
    if args.json:
        keys = ("hover_tilt_rms_deg", "maneuver_tilt_rms_deg", "heading_rms_deg",
                "us_per_update")
        print(json.dumps({n: {k: round(r[k], 4) for k in keys} for n, r in results.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
