"""Benchmark the plant's MAVLink endpoint: µs per radio frame of its own work, and the
real-time factor of a lockstep hover against a minimal responder over UDP.

1. Endpoint cost (in-process, no sockets). The same 20 s hover runs twice on the same seed:
   (a) the physics and sensors alone — per frame, 20 physics steps and one sensor sample, the
   command set directly; (b) through the PlantEndpoint — per frame ``frame()`` (sample, schedule,
   encode every stream, the up channel), ``advance_to`` (the same physics steps, the radio's
   deliveries, decoding and applying the setpoint) and ``receive`` (the down channel). The
   setpoints are packed by pymavlink outside the timed calls (they are the companion's work).
   ``us_per_frame`` = (b − a) / frames: encode + emulate + decode, physics excluded. CPU time
   of the thread (``time.thread_time``), best of ``--repeat`` interleaved runs of each, to keep
   other processes' noise out.
2. Lockstep hover: ``mavhil sitl --clock lockstep --latency-ms 20`` built as the CLI builds it,
   against a responder in a subprocess (pymavlink on a raw UDP socket answering each
   HIGHRES_IMU with hover HIL_ACTUATOR_CONTROLS); real-time factor = plant time / wall time.
   The responder is ended at the end, whatever happens.

    .venv/bin/python bench/link.py [--seconds 20] [--repeat 7] [--json]

``--json``: the last line is ``{"us_per_frame": …, "lockstep_realtime_factor": …}``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from pymavlink.dialects.v20 import common as mavlink2

from mavhil.airframe import load_airframe
from mavhil.link import Codec
from sitl.endpoint import PlantEndpoint
from sitl.plant import InitialState, Plant
from sitl.radio import ChannelConfig, Radio
from sitl.sensors import SensorConfig, SensorSuite
from sitl.state import ActuatorCommand

AIRFRAME = "quad-1250"
FRAME = 0.02

RESPONDER = r"""
import os, select, socket, sys
os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as m2
u = float(sys.argv[1])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
print(s.getsockname()[1], flush=True)
class Sink:
    def __init__(self): self.b = b""
    def write(self, b): self.b += bytes(b)
sink = Sink()
mav = m2.MAVLink(sink, srcSystem=1, srcComponent=191)
mav.robust_parsing = True
idle = 0
while idle < 50:  # 5 s without a datagram: the plant has gone
    r, _, _ = select.select([s], [], [], 0.1)
    if not r:
        idle += 1
        continue
    idle = 0
    data, src = s.recvfrom(65536)
    for m in mav.parse_buffer(data) or []:
        if m.get_type() == "HIGHRES_IMU":
            mav.send(mav.hil_actuator_controls_encode(m.time_usec, [u] * 4 + [0.0] * 12, 128, 0))
            s.sendto(sink.b, src)
            sink.b = b""
"""


def _hover_u(af) -> float:
    v = af.battery.nominal_v
    return af.motor.command(af.hover_omega() / af.motor.gain, v, v)


def _plant(af, seed: int) -> Plant:
    sensors = SensorSuite(af, SensorConfig(), np.random.default_rng(seed), 1e-3)
    return Plant(af, sensors=sensors, initial=InitialState(p_w=(0.0, 0.0, -10.0)))


def physics_only(af, frames: int, seed: int) -> float:
    """CPU seconds for ``frames`` frames of physics + sensor sampling, the command set
    directly."""
    plant = _plant(af, seed)
    cmd = ActuatorCommand((_hover_u(af),) * af.n_rotors)
    steps = int(round(FRAME * plant.physics_rate))
    step, sample, truth = plant.step, plant.sensors.sample, plant.truth
    t0 = time.thread_time()
    for _ in range(frames):
        sample(truth())
        plant.set_command(cmd)
        for _ in range(steps):
            step()
    return time.thread_time() - t0


def through_endpoint(af, frames: int, seed: int) -> tuple[float, PlantEndpoint]:
    """CPU seconds for ``frames`` lockstep frames through the endpoint (latency 0); the
    setpoints, one per frame, are packed by pymavlink before the clock starts."""
    plant = _plant(af, seed)
    radio = Radio(ChannelConfig(), ChannelConfig(), np.random.default_rng(seed))
    ep = PlantEndpoint(plant, radio, Codec(1, 1))
    peer = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    u = [_hover_u(af)] * af.n_rotors + [0.0] * (16 - af.n_rotors)
    answers = {}
    for k in range(frames):
        answers[k * 20000] = peer.hil_actuator_controls_encode(k * 20000, u, 128, 0).pack(peer)
        peer.seq = (peer.seq + 1) & 0xFF
    frame, advance_to, receive = ep.frame, ep.advance_to, ep.receive
    t0 = time.thread_time()
    for k in range(frames):
        t_next = (k + 1) * FRAME
        frame()
        for _ in range(100):
            if ep.t >= t_next - 1e-9:
                break
            for d in advance_to(t_next, stop_at_frame=True):
                if d.frame_usec is not None:
                    receive(answers[d.frame_usec], ep.t)
    return time.thread_time() - t0, ep


def endpoint_cost(seconds: float, repeat: int) -> dict:
    af = load_airframe(AIRFRAME)
    frames = int(round(seconds / FRAME))
    base, full, ep = float("inf"), float("inf"), None
    for _ in range(repeat):  # interleaved, best of each: other processes only add time
        base = min(base, physics_only(af, frames, 1))
        spent, ep = through_endpoint(af, frames, 1)
        full = min(full, spent)
    assert ep.stats.commands_applied >= frames - 1, ep.stats
    return {"frames": frames, "physics_us": base / frames * 1e6, "endpoint_loop_us":
            full / frames * 1e6, "us_per_frame": (full - base) / frames * 1e6,
            "applied": ep.stats.commands_applied}


def lockstep_hover(seconds: float) -> dict:
    from sitl import cli
    af = load_airframe(AIRFRAME)
    proc = subprocess.Popen([sys.executable, "-c", RESPONDER, repr(_hover_u(af))],
                            stdout=subprocess.PIPE, text=True)
    sitl = None
    try:
        port = int(proc.stdout.readline())
        parser = argparse.ArgumentParser()
        cli.add_arguments(parser)
        args = parser.parse_args(["--clock", "lockstep", "--duration-s", str(seconds),
                                  "--latency-ms", "20", "--link", f"udpout:127.0.0.1:{port}",
                                  "--quiet"])
        sitl = cli.build(cli.settings(args))
        stats = sitl.server.run()
        ep = sitl.endpoint
        med, p99, mx = ep.stats.latency_summary()
        return {"plant_s": ep.t, "wall_s": stats.wall_s, "frames": stats.frames,
                "lockstep_timeouts": stats.lockstep_timeouts,
                "applied": ep.stats.commands_applied, "latency_ms": med * 1e3,
                "lockstep_realtime_factor": ep.t / stats.wall_s}
    finally:
        if sitl is not None:
            sitl.close()
        proc.terminate()
        try:
            proc.wait(5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5.0)
        proc.stdout.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=20.0, help="plant seconds per run")
    p.add_argument("--repeat", type=int, default=7, help="runs of the in-process part (best)")
    p.add_argument("--json", action="store_true", help="last line: the figures as JSON")
    a = p.parse_args(argv)
    cost = endpoint_cost(a.seconds, a.repeat)
    print(f"in-process, {cost['frames']} frames: physics + sensors {cost['physics_us']:.0f} "
          f"µs/frame; through the endpoint {cost['endpoint_loop_us']:.0f} µs/frame; endpoint "
          f"work (encode, emulate, decode) {cost['us_per_frame']:.0f} µs/frame")
    hover = lockstep_hover(a.seconds)
    print(f"lockstep hover over UDP: {hover['plant_s']:.1f} s of plant time in "
          f"{hover['wall_s']:.2f} s wall = {hover['lockstep_realtime_factor']:.1f}× real time; "
          f"{hover['frames']} frames, {hover['applied']} setpoints, "
          f"{hover['lockstep_timeouts']} lockstep timeouts, loop latency "
          f"{hover['latency_ms']:.1f} ms")
    if a.json:
        print(json.dumps({"us_per_frame": round(cost["us_per_frame"], 1),
                          "lockstep_realtime_factor": round(hover["lockstep_realtime_factor"],
                                                            2)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
