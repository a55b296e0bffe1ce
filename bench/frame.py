"""Where a closed-loop frame's time goes: µs per stage and its share of the frame.

One in-process lockstep flight (testbed/run.py: plant, radio, companion and scripted ground
station in one thread over memory links, the same flight as over UDP), by default the
closed-loop benchmark's (bench/closed_loop.py: 30 s, quad-1250, EKF, quaternion PD, 1 kHz
physics, 50 Hz radio 20 ms each way), or any scenario (``SCENARIO``: a bundled name or a
TOML file). The stages' methods are wrapped in timers for that flight only (this script's
process; nothing in the packages changes), and each stage is charged its *own* time: a stage
called inside another (the codec's encode inside the plant's frame scheduler, the estimator
inside the flight stack) is taken out of the caller's. The stages:

- plant physics: ``Plant._run`` (the fused flight loop or the general RK4 step: motors, rigid
  body, battery, ground), ``Plant.truth``;
- plant sensors: ``SensorSuite.sample`` / ``accumulate*`` (IMU, AHRS, baro, GPS, …);
- plant endpoint: ``PlantEndpoint`` (frame scheduling, setpoint checks) and the server loop;
- radio: the emulated channels' ``send``/``receive``/``next_due``;
- encode: pymavlink's ``*_encode`` (the message objects), ``Codec.encode`` (pack, CRC) and
  mavhil/wire.py's encoders (SI → MAVLink units);
- decode: ``Codec.decode``/``peek`` (parse, CRC) and wire.py's decoders;
- link: ``Link`` and the memory transport (timesync, bookkeeping);
- node: ``CompanionNode`` (frames, supervisor, failsafes, vehicle checks);
- estimator: the estimator's ``prior``/``update``, the altitude estimator's
  ``update``/``height``;
- delay compensation: ``DelayCompensator``;
- law: the attitude law, the pilot, altitude and position laws;
- allocation: mixer, motor lead, motor-gain estimator;
- flight stack: ``FlightStack.step`` / ``TriRotorStack.step`` (the glue);
- GCS side: the companion's ground-station side (telemetry streams, commands);
- testbed: the scripted ground station and the flight log (not part of a real flight);
- garbage collector: CPython's cyclic collections (``gc.callbacks``), taken out of the stage
  whose allocation set them off (mavhil/heap.py keeps the start-up heap out of them);
- other: what no wrapped call covers.

The flight is flown ``--repeat`` times instrumented and each stage's figure is its least
(other tenants of a shared machine only ever add time), and as many times plain
(``frame_us``, the fastest: the figure to compare between versions). The wrappers cost time
of their own (about ``overhead_us_per_call`` a call, measured here and printed).

``--json``: the last line is ``{"scenario", "frames", "frame_us", "instrumented_frame_us",
"overhead_us_per_call", "stages": {name: {"us", "share", "calls"}}}``, ``us`` and ``calls``
per frame, ``share`` of the instrumented frame (the stages' sum).
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import mavhil  # noqa: F401
from companion import registry
from testbed.run import run_scenario
from testbed.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from closed_loop import scenario as bench_scenario  # noqa: E402

#: (stage, "module:Class.method" or "module:function") wrapped for the flight; a missing
#: one is skipped (an airframe or protocol without it)
TARGETS = [
    ("plant physics", "sitl.plant:Plant._run"),
    ("plant physics", "sitl.plant:Plant.truth"),
    ("plant sensors", "sitl.sensors.suite:SensorSuite.sample"),
    ("plant sensors", "sitl.sensors.suite:SensorSuite.accumulate"),
    ("plant sensors", "sitl.sensors.suite:SensorSuite.accumulate_steps"),
    ("plant endpoint", "sitl.endpoint:PlantEndpoint.frame"),
    ("plant endpoint", "sitl.endpoint:PlantEndpoint.advance_to"),
    ("plant endpoint", "sitl.endpoint:PlantEndpoint.receive"),
    ("plant endpoint", "sitl.server:SitlServer._read"),
    ("plant endpoint", "sitl.server:SitlServer._frame"),
    ("radio", "sitl.radio:Channel.send"),
    ("radio", "sitl.radio:Channel.receive"),
    ("radio", "sitl.radio:Channel.next_due"),
    ("encode", "mavhil.link.codec:Codec.encode"),
    ("decode", "mavhil.link.codec:Codec.decode"),
    ("decode", "mavhil.link.codec:Codec.peek"),
    ("link", "mavhil.link.connection:Link.recv"),
    ("link", "mavhil.link.connection:Link.send_many"),
    ("link", "mavhil.link.connection:Link.send"),
    ("link", "mavhil.link.connection:Link.send_bytes"),
    ("link", "testbed.run:MemoryTransport.write"),
    ("node", "companion.node:CompanionNode.service"),
    ("node", "companion.node:CompanionNode.finish_frame"),
    ("estimator", "companion.estimators.altitude:AltitudeEstimator.update"),
    ("estimator", "companion.estimators.altitude:AltitudeEstimator.height"),
    ("delay compensation", "companion.estimators.delay:DelayCompensator.predict"),
    ("delay compensation", "companion.estimators.delay:DelayCompensator.record"),
    ("law", "companion.control.pilot:PilotTilt.update"),
    ("law", "companion.control.altitude:AltitudeController.update"),
    ("law", "companion.control.position:PositionController.update"),
    ("allocation", "companion.allocation.mixer:Mixer.mix"),
    ("allocation", "companion.allocation.mixer:Mixer.achieved"),
    ("allocation", "companion.flight:MotorLead.speeds"),
    ("allocation", "companion.allocation.motor_gain:MotorGainEstimator.update"),
    ("allocation", "companion.allocation.trirotor:TriRotorAllocation.allocate"),
    ("flight stack", "companion.flight:FlightStack.step"),
    ("flight stack", "companion.trirotor:TriRotorStack.step"),
    ("GCS side", "companion.ground.side:GcsSide.telemetry"),
    ("GCS side", "companion.ground.side:GcsSide.handle"),
    ("GCS side", "companion.ground.side:GcsSide.housekeeping"),
    ("testbed", "testbed.run:ScriptedGcs.turn"),
    ("testbed", "testbed.run:ScriptedGcs.record"),
    ("testbed", "testbed.run:_Recorder.__call__"),
]
WIRE_ENCODERS = ("highres_imu", "attitude_quaternion", "distance_sensor", "gps_raw_int",
                 "battery_status", "raw_rpm", "actuator_controls", "set_attitude_target",
                 "manual_control")
ORDER = ["plant physics", "plant sensors", "plant endpoint", "radio", "encode", "decode",
         "link", "node", "estimator", "delay compensation", "law", "allocation",
         "flight stack", "GCS side", "testbed", "garbage collector", "other"]


class StageClock:
    """Exclusive time per stage: entering a stage charges the time since the last mark to the
    stage running (if any), leaving charges the stage itself."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.stack: list[str] = []
        self.mark = 0.0
        self.enabled = False

    def wrap(self, stage: str, fn):
        clock = time.perf_counter
        seconds, calls, stack = self.seconds, self.calls, self.stack

        def timed(*args, **kwargs):
            if not self.enabled:
                return fn(*args, **kwargs)
            now = clock()
            if stack:
                seconds[stack[-1]] += now - self.mark
            stack.append(stage)
            calls[stage] += 1
            self.mark = now
            try:
                return fn(*args, **kwargs)
            finally:
                now = clock()
                seconds[stack.pop()] += now - self.mark
                self.mark = now

        timed.__wrapped__ = fn
        return timed

    def collector(self, phase: str, info: dict) -> None:
        """A ``gc.callbacks`` entry: a collection is a stage of its own."""
        if not self.enabled:
            return
        now = time.perf_counter()
        stage = self.stack[-1] if self.stack else "other"
        self.seconds["garbage collector" if phase == "stop" else stage] += now - self.mark
        if phase == "start":
            self.calls["garbage collector"] += 1
        self.mark = now


def _resolve(target: str):
    module_name, _, attr = target.partition(":")
    module = __import__(module_name, fromlist=["_"])
    owner_name, _, name = attr.rpartition(".")
    owner = getattr(module, owner_name) if owner_name else module
    return owner, name


def instrument(clock: StageClock) -> list:
    """Wrap every target; returns (owner, name, original) to undo it."""
    undo = []

    def patch(owner, name, stage):
        original = owner.__dict__.get(name) if isinstance(owner, type) else getattr(owner, name)
        if original is None:
            return
        setattr(owner, name, clock.wrap(stage, original))
        undo.append((owner, name, original))

    for stage, target in TARGETS:
        try:
            owner, name = _resolve(target)
        except (ImportError, AttributeError):
            continue
        patch(owner, name, stage)
    from mavhil import wire
    from mavhil.dialect import mavlink2
    for name in WIRE_ENCODERS:
        patch(wire, name, "encode")
    for name in [n for n in vars(wire) if n.startswith("decode_")]:
        patch(wire, name, "decode")
    for name in [n for n in vars(mavlink2.MAVLink) if n.endswith("_encode")]:
        patch(mavlink2.MAVLink, name, "encode")
    # the estimator and the laws the registry builds: their instances' methods
    make_est, make_law = registry.make_estimator, registry.make_controller

    def timed_estimator(*args, **kwargs):
        est = make_est(*args, **kwargs)
        for name in ("prior", "update"):
            if callable(getattr(est, name, None)):
                setattr(est, name, clock.wrap("estimator", getattr(est, name)))
        return est

    def timed_law(*args, **kwargs):
        law = make_law(*args, **kwargs)
        for name in ("update", "track"):
            if callable(getattr(law, name, None)):
                setattr(law, name, clock.wrap("law", getattr(law, name)))
        return law

    registry.make_estimator, registry.make_controller = timed_estimator, timed_law
    undo += [(registry, "make_estimator", make_est), (registry, "make_controller", make_law)]
    return undo


def wrapper_overhead_us(clock: StageClock, n: int = 200_000) -> float:
    """µs one wrapped call adds (a wrapped no-op against the bare one), inside a stage."""
    def noop():
        return None

    timed = clock.wrap("calibration", noop)
    outer = clock.wrap("calibration-outer", lambda: [timed() for _ in range(n)])
    bare = time.perf_counter()
    [noop() for _ in range(n)]
    bare = time.perf_counter() - bare
    clock.enabled = True
    t = time.perf_counter()
    outer()
    t = time.perf_counter() - t
    clock.enabled = False
    for key in ("calibration", "calibration-outer"):
        clock.seconds.pop(key, None)
        clock.calls.pop(key, None)
    return max(0.0, (t - bare) / n * 1e6)


def instrumented_flight(sc, clock: StageClock, plain) -> tuple[dict, dict]:
    """One flight with the stages timed: (seconds per stage, calls per stage)."""
    clock.seconds.clear()
    clock.calls.clear()
    undo = instrument(clock)
    gc.callbacks.append(clock.collector)
    try:
        clock.enabled = True
        started = time.perf_counter()
        result = run_scenario(sc, in_process=True)
        wall = time.perf_counter() - started
        clock.enabled = False
    finally:
        gc.callbacks.remove(clock.collector)
        for owner, name, original in reversed(undo):
            setattr(owner, name, original)
    if result.log.q_wb != plain.log.q_wb:
        raise SystemExit("the instrumented flight differs from the plain one")
    seconds = dict(clock.seconds)
    seconds["other"] = seconds.get("other", 0.0) + max(0.0, wall - sum(seconds.values()))
    return seconds, dict(clock.calls)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", default=None,
                   help="a bundled scenario or TOML file (default: bench/closed_loop.py's)")
    p.add_argument("--duration-s", type=float, default=30.0,
                   help="the default flight's length (a scenario keeps its own)")
    p.add_argument("--repeat", type=int, default=3,
                   help="plain flights; the fastest is frame_us (other tenants only slow)")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    sc = load_scenario(a.scenario) if a.scenario else bench_scenario(a.duration_s)
    runs = max(1, a.repeat)
    plain = [run_scenario(sc, in_process=True) for _ in range(runs)]
    frame_us = min(r.wall_s / r.frames for r in plain) * 1e6
    clock = StageClock()
    overhead = wrapper_overhead_us(clock)
    timed = [instrumented_flight(sc, clock, plain[0]) for _ in range(runs)]
    frames = plain[0].frames
    # each stage's least disturbed run (other tenants only ever add time)
    per_stage = {name: min(run[0].get(name, 0.0) for run in timed)
                 for name in {k for run in timed for k in run[0]}}
    calls_of = timed[0][1]
    total_us = sum(per_stage.values()) / frames * 1e6
    stages = {}
    for name in ORDER + sorted(set(per_stage) - set(ORDER)):
        if name not in per_stage:
            continue
        us = per_stage[name] / frames * 1e6
        stages[name] = {"us": round(us, 1), "share": round(us / total_us, 4),
                        "calls": round(calls_of.get(name, 0) / frames, 2)}
    calls = sum(calls_of.values()) / frames
    print(f"one closed-loop frame, {sc.name}: {frames} frames of "
          f"{1e3 / sc.link.rate:g} ms, in-process lockstep; each stage the least of {runs} "
          f"instrumented flights")
    print(f"{'stage':<20}{'µs/frame':>10}{'share':>9}{'calls':>8}")
    for name, s in stages.items():
        print(f"{name:<20}{s['us']:>10.1f}{100 * s['share']:>8.1f}%{s['calls']:>8.1f}")
    print(f"{'instrumented frame':<20}{total_us:>10.1f}{100.0:>8.1f}%{calls:>8.1f}")
    print(f"plain frame {frame_us:.1f} µs (fastest of {runs}; "
          f"{1e3 / sc.link.rate / frame_us * 1e3:.1f}× real time); the timers add about "
          f"{overhead:.2f} µs a call, {overhead * calls:.0f} µs a frame")
    if a.json:
        print(json.dumps({"scenario": sc.name, "frames": frames, "frame_us": round(frame_us, 1),
                          "instrumented_frame_us": round(total_us, 1),
                          "overhead_us_per_call": round(overhead, 3), "stages": stages}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
