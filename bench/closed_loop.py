"""Closed-loop benchmark: the whole stack flying, over UDP and in-process.

A 30 s flight of the 1.25 kg quad (take-off to 1.5 m, hover, a pilot tilt step): plant at
1000 Hz physics with realistic sensors, the 50 Hz radio (20 ms each way), MAVLink both ways,
the companion's EKF and quaternion PD, the scripted ground station. Prints:

- the real-time factor of the lockstep flight over loopback UDP (plant + ground station in this
  process, the companion in a child process driven step by step, the plant running ahead of it
  by the down link's 20 ms: testbed/pipeline.py), target ≥ 100×, and the same in-process
  (no sockets, one thread), target ≥ 60× (issue 17, on two free cores). Each is flown
  ``--repeat`` times (the flights are identical) and
  the best is the figure, as ``timeit`` takes its minimum: on a shared machine other tenants
  only ever slow a run down, by 20 % and more at busy times; the median is shown with it;
- the stack's added latency in real time: the same flight paced by the wall clock for
  ``--realtime-s`` seconds, the companion in a process of its own (as ``mavhil companion``
  runs; a thread would wait for the plant's GIL), both sides polling within ``--spin-ms``
  of an expected datagram as the programs do by default (mavhil/link/wait.py; ``--spin-ms 0``
  sleeps, as before: a wake-up costs ~0.4 ms a side on this VM). Reported: the loop latency
  up to the moment the setpoint's bytes reached the plant (plant time when the server read them, minus the
  sample time it answers) minus the configured up-link 20 ms — the stack's own part: the
  plant's send, UDP both ways, the companion's work, the plant's read (median and p99;
  targets ≤ 1 ms, ≤ 3 ms). Also shown: sample → applied minus the configured 40 ms, as the
  plant applies a setpoint, at the first 1 ms physics step after the down-link latency, so it
  adds 0–1 ms of step quantisation (``added_applied_ms_*``);
- the companion's compute time per frame (p99, from the UDP flight), and its median in the
  real-time flight, whole and up to the setpoint (the estimator's corrections come after it:
  companion/estimators/deferred.py). Idle most of each 20 ms frame, the companion computes
  at a fraction of its lockstep speed there (cold caches on a shared virtual machine).

``--json``: the last line is ``{"udp_realtime_factor", "inprocess_realtime_factor",
"added_latency_ms_p50", "added_latency_ms_p99", "added_applied_ms_p50",
"added_applied_ms_p99", "compute_us_p99", "realtime_compute_us_p50",
"realtime_answer_us_p50", "companion_answer_us_p50", "udp_realtime_factor_median",
"inprocess_realtime_factor_median"}``; ``companion_answer_us_p50`` is the companion's work
before its setpoint in the UDP lockstep flight (target ≤ 150 µs).
"""

from __future__ import annotations

import argparse
import json
import tomllib

import mavhil  # noqa: F401
from testbed.run import run_scenario
from testbed.scenario import parse_scenario
from mavhil.link.wait import DEFAULT_SPIN_S

FLIGHT = """
name = "bench"
duration_s = {duration}
seed = 5
[vehicle]
airframe = "quad-1250"
sensors = "realistic"
[companion]
estimator = "ekf"
controller = "quaternion"
[link]
latency_ms = 20.0
[[timeline]]
t = 2.0
action = "takeoff"
altitude = 1.5
[[timeline]]
t = {tilt}
action = "pilot"
x = 0.2
[[timeline]]
t = {level}
action = "pilot"
x = 0.0
"""


def scenario(duration: float):
    text = FLIGHT.format(duration=duration, tilt=min(duration, 10.0), level=min(duration, 12.0))
    return parse_scenario(tomllib.loads(text), "bench")


def pct(xs, q):
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))] if s else float("nan")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration-s", type=float, default=30.0)
    p.add_argument("--realtime-s", type=float, default=10.0)
    p.add_argument("--spin-ms", type=float, default=DEFAULT_SPIN_S * 1e3,
                   help="both sides' polling window in real time (0: sleep)")
    p.add_argument("--repeat", type=int, default=3,
                   help="lockstep flights of each kind; the best is the figure")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    sc = scenario(a.duration_s)
    udps = [run_scenario(sc, in_process=False) for _ in range(max(1, a.repeat))]
    inprocs = [run_scenario(sc, in_process=True) for _ in range(max(1, a.repeat))]
    if any(r.log.q_wb != udps[0].log.q_wb for r in udps + inprocs):
        raise SystemExit("the repeated lockstep flights differ: they should be identical")
    udp = max(udps, key=lambda r: r.realtime_factor)
    inproc = max(inprocs, key=lambda r: r.realtime_factor)
    rt = run_scenario(scenario(a.realtime_s), in_process=False, clock="realtime",
                      spin_s=a.spin_ms * 1e-3)
    configured = (sc.link.up.latency_ms + sc.link.down.latency_ms) * 1e-3
    applied = [(x - configured) * 1e3 for x in rt.latencies]
    added = [(x - sc.link.up.latency_ms * 1e-3) * 1e3 for x in rt.arrival_latencies]
    out = {
        "udp_realtime_factor": round(udp.realtime_factor, 2),
        "inprocess_realtime_factor": round(inproc.realtime_factor, 2),
        "added_latency_ms_p50": round(pct(added, 0.5), 3),
        "added_latency_ms_p99": round(pct(added, 0.99), 3),
        "added_applied_ms_p50": round(pct(applied, 0.5), 3),
        "added_applied_ms_p99": round(pct(applied, 0.99), 3),
        "compute_us_p99": round(pct(udp.compute_us, 0.99), 1),
        "realtime_compute_us_p50": round(pct(rt.compute_us, 0.5), 1),
        "realtime_answer_us_p50": round(pct(rt.answer_us, 0.5), 1),
        "companion_answer_us_p50": round(pct(udp.answer_us, 0.5), 1),
        "udp_realtime_factor_median": round(pct([r.realtime_factor for r in udps], 0.5), 2),
        "inprocess_realtime_factor_median": round(
            pct([r.realtime_factor for r in inprocs], 0.5), 2),
    }
    print(f"closed loop, {a.duration_s:g} s flight (quad-1250, EKF, quaternion PD, 1 kHz "
          f"physics, 50 Hz radio 20 ms each way)")
    n = len(udps)
    print(f"  UDP lockstep:        {out['udp_realtime_factor']:7.1f}× real time, best of {n} "
          f"({udp.wall_s:.2f} s wall; median {out['udp_realtime_factor_median']:.1f}×; "
          f"target ≥ 100×)")
    print(f"  in-process lockstep: {out['inprocess_realtime_factor']:7.1f}× real time, best of "
          f"{n} ({inproc.wall_s:.2f} s wall; median "
          f"{out['inprocess_realtime_factor_median']:.1f}×; target ≥ 60×)")
    print(f"  real time, {a.realtime_s:g} s (companion in its own process, polling "
          f"{a.spin_ms:g} ms): added latency to "
          f"the plant median {out['added_latency_ms_p50']:.3f} ms, p99 "
          f"{out['added_latency_ms_p99']:.3f} ms (targets ≤ 1, ≤ 3 ms; {len(added)} setpoints)")
    print(f"    to the applying 1 ms physics step: median {out['added_applied_ms_p50']:.3f} ms, "
          f"p99 {out['added_applied_ms_p99']:.3f} ms ({len(applied)} setpoints)")
    print(f"  companion compute: median {pct(udp.compute_us, 0.5):.0f} µs, p99 "
          f"{out['compute_us_p99']:.0f} µs per frame (lockstep), median "
          f"{out['companion_answer_us_p50']:.0f} µs before the setpoint (target ≤ 150 µs); "
          f"in real time median "
          f"{out['realtime_compute_us_p50']:.0f} µs, of which "
          f"{out['realtime_answer_us_p50']:.0f} µs before the setpoint")
    if a.json:
        print(json.dumps(out))


if __name__ == "__main__":
    main()
