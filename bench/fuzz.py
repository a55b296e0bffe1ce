"""Fuzz the real processes while the vehicle hovers: ≥ 100 000 hostile packets per endpoint.

The plant (``mavhil sitl``, real time) and the companion (``mavhil companion``) run as
processes on 127.0.0.1 with a ground station and a man in the middle of the vehicle link
(testbed/live.py); the vehicle takes off to 1.5 m and holds in ALT_HOLD. Then, one endpoint
after the other, testbed/fuzz.py's packets (random bytes, mangled and MAVLink 1 frames,
well-formed messages with extreme fields) go in at ``--rate`` a second:

- ``companion_vehicle``: into the companion's vehicle port, as if from the plant;
- ``companion_gcs``: into its GCS port, from a second ground station;
- ``plant``: into the plant's link, as if from the companion;
- ``console``: into the console (``mavhil gcs`` on a pseudo-terminal), as if from the
  companion, between sane telemetry.

Per endpoint: ``packets`` sent, ``crashes`` (a process that exited), ``bad_commands`` (motor
commands not finite or outside [0, 1], tilt servos outside [−1, 1], seen on the vehicle link;
for the console, MANUAL_CONTROL axes outside their range), ``recovery_s`` (from the end of
the fuzzing to normal flight: armed in ALT_HOLD within 0.3 m of 1.5 m, level, a setpoint every
frame; for the console, its sticks flowing again; null if never within 10 s).

    python bench/fuzz.py [--packets 100000] [--rate 4000] [--seed 1] [--only NAME]
                         [--keep DIR] [--json]
"""

from __future__ import annotations

import argparse
import fcntl
import json
import math
import os
import random
import select
import socket
import struct
import subprocess
import sys
import tempfile
import termios
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mavhil  # noqa: F401,E402  (MAVLINK20=1 before pymavlink)
from pymavlink.dialects.v20 import common as M  # noqa: E402

from testbed.fuzz import PROFILES, Fuzzer  # noqa: E402
from testbed.live import Live, free_udp_port  # noqa: E402

HOLD_M = 1.5
ENDPOINTS = ("companion_vehicle", "companion_gcs", "plant", "console")


def paced(total: int, rate: float, send) -> int:
    """Call ``send()`` ``total`` times at ``rate`` a second (in 5 ms batches); the count."""
    start, sent = time.monotonic(), 0
    while sent < total:
        due = min(total, int((time.monotonic() - start) * rate) + 1)
        while sent < due:
            send()
            sent += 1
        time.sleep(0.005)
    return sent


def plant_clock(live: Live):
    """The plant's time (s) now, from the newest setpoint's frame time."""
    def clock() -> float:
        if not live.setpoints:
            return 0.0
        wall, usec, _ = live.setpoints[-1]
        return usec * 1e-6 + (time.monotonic() - wall)
    return clock


def fuzz_stack(live: Live, name: str, packets: int, rate: float, seed: int) -> dict:
    inject = {"companion_vehicle": live.inject_companion, "companion_gcs": live.inject_gcs,
              "plant": live.inject_plant}[name]
    fuzzer = Fuzzer(PROFILES[name], random.Random(seed), clock=plant_clock(live))
    bad0 = live.bad_commands

    def send():
        data = fuzzer.packet()
        if data:
            inject(data)

    began = time.monotonic()
    sent = paced(packets, rate, send)
    ended = time.monotonic()
    crashes = sum(not live.alive(p) for p in ("sitl", "companion"))
    back = None if crashes else live.wait_until(lambda: live.hovering(HOLD_M), 10.0)
    during = [s for s in list(live.samples) if began <= s.wall <= ended]
    return {"packets": sent, "crashes": crashes, "bad_commands": live.bad_commands - bad0,
            "recovery_s": None if back is None else round(back - ended, 2),
            "kinds": fuzzer.sent,
            "max_altitude_error_m": round(max((abs(s.altitude - HOLD_M) for s in during),
                                              default=math.nan), 2),
            "max_tilt_deg": round(max((s.tilt for s in during), default=math.nan), 1)}


# ------------------------------------------------------------------ the console


def _sane(mav, k: int) -> list[bytes]:
    ms = k * 20
    out = [M.MAVLink_attitude_message(ms, 0.1, -0.05, 0.3, 0, 0, 0).pack(mav),
           M.MAVLink_local_position_ned_message(ms, 0, 0, -HOLD_M, 0, 0, 0).pack(mav)]
    if k % 50 == 0:
        out.append(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_GENERIC,
                                               129, 2, 4, 3).pack(mav))
    return out


def _sticks_bad(msg) -> bool:
    axes = (msg.x, msg.y, msg.z, msg.r)
    return not (all(-1000 <= a <= 1000 for a in axes) and msg.z >= 0)


def fuzz_console(workdir: Path, packets: int, rate: float, seed: int) -> dict:
    """The console on a 120 × 40 pseudo-terminal, its vehicle this process (UDP); what it
    wrote last is kept in ``workdir/console.out`` if it dies."""
    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    env = dict(os.environ, TERM="xterm-256color", XDG_CONFIG_HOME=str(workdir))
    child = subprocess.Popen([sys.executable, "-m", "testbed.cli", "gcs", "--connect",
                              f"udpin:127.0.0.1:{port}"], stdin=slave, stdout=slave,
                             stderr=slave, env=env, close_fds=True, start_new_session=True)
    os.close(slave)
    mav = M.MAVLink(None, 1, 1)
    fuzzer = Fuzzer(PROFILES["console"], random.Random(seed), clock=lambda: k * 0.02)
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    sticks: list[float] = []
    screen = bytearray()  # the newest 256 kB the console wrote: its traceback if it dies
    bad = k = 0
    console = ("127.0.0.1", port)

    def service() -> None:
        nonlocal bad
        while True:
            r, _, _ = select.select([master, sock], [], [], 0)
            if not r:
                return
            if master in r:
                try:
                    screen.extend(os.read(master, 65536))
                except OSError:
                    return
                del screen[:-262144]
            if sock in r:
                try:
                    data, _ = sock.recvfrom(65536)
                except BlockingIOError:
                    continue
                for msg in parser.parse_buffer(data) or []:
                    if msg.get_type() == "MANUAL_CONTROL":
                        sticks.append(time.monotonic())
                        bad += _sticks_bad(msg)

    def tick() -> None:  # the 50 Hz sane frames, due by the wall clock
        nonlocal k
        while k * 0.02 <= time.monotonic() - t0:
            for data in _sane(mav, k):
                sock.sendto(data, console)
            k += 1
        service()

    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < 3.0:  # the console starts and speaks
            tick()
            time.sleep(0.005)

        def send():
            data = fuzzer.packet()
            if data:
                sock.sendto(data, console)
            if random.random() < 0.05:
                tick()

        sent = paced(packets, rate, send)
        ended = time.monotonic()
        back = None
        while time.monotonic() - ended < 10.0 and child.poll() is None:
            tick()
            recent = [s for s in sticks if s > ended]
            if len(recent) >= 5:
                back = recent[4] - ended
                break
            time.sleep(0.005)
        crashes = int(child.poll() is not None)
        if crashes:
            service()
            (workdir / "console.out").write_bytes(bytes(screen))
    finally:
        if child.poll() is None:
            child.terminate()
            try:
                child.wait(5.0)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        os.close(master)
        sock.close()
    return {"packets": sent, "crashes": crashes, "bad_commands": bad,
            "recovery_s": None if back is None else round(back, 2), "kinds": fuzzer.sent}


# ------------------------------------------------------------------ main


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--packets", type=int, default=100_000, help="per endpoint")
    ap.add_argument("--rate", type=float, default=4000.0, help="packets a second")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--only", choices=ENDPOINTS, action="append")
    ap.add_argument("--keep", metavar="DIR", help="keep the processes' logs and tlogs here")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    endpoints = args.only or list(ENDPOINTS)
    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="mavhil-fuzz-") as tmp:
        work = Path(args.keep or tmp)
        stack = [e for e in endpoints if e != "console"]
        if stack:
            with Live(work / "stack", companion_args=("--spin-ms", "2")) as live:
                live.take_off(HOLD_M)
                time.sleep(2.0)
                for k, name in enumerate(stack):
                    results[name] = fuzz_stack(live, name, args.packets, args.rate,
                                               args.seed + k)
                    report(name, results[name])
                    if results[name]["crashes"]:
                        break
        if "console" in endpoints:
            results["console"] = fuzz_console(work, args.packets, args.rate, args.seed + 9)
            report("console", results["console"])
    print()
    print(f"{'endpoint':<18} {'packets':>8} {'crashes':>8} {'bad_commands':>13} "
          f"{'recovery_s':>11}")
    for name, r in results.items():
        rec = "never" if r["recovery_s"] is None else f"{r['recovery_s']:.2f}"
        print(f"{name:<18} {r['packets']:>8} {r['crashes']:>8} {r['bad_commands']:>13} "
              f"{rec:>11}")
    if args.json:
        print(json.dumps({n: {k: r[k] for k in ("packets", "crashes", "bad_commands",
                                                 "recovery_s")} for n, r in results.items()}))


def report(name: str, r: dict) -> None:
    kinds = ", ".join(f"{k} {v}" for k, v in sorted(r["kinds"].items()))
    flight = (f"; while fuzzed: altitude off by {r['max_altitude_error_m']} m at most, tilt "
              f"{r['max_tilt_deg']}°" if "max_tilt_deg" in r else "")
    print(f"{name}: {r['packets']} packets ({kinds}); crashes {r['crashes']}, "
          f"bad commands {r['bad_commands']}, recovery {r['recovery_s']} s{flight}",
          flush=True)


if __name__ == "__main__":
    main()
