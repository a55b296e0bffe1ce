"""CPU use and refresh rate of the pilot console while flying.

Runs ``GcsApp`` headless (``run_test``, 120 × 40) against a peer process that streams
telemetry at 50 Hz (ATTITUDE, ATTITUDE_TARGET, LOCAL_POSITION_NED, SERVO_OUTPUT_RAW every
frame; HEARTBEAT, SYS_STATUS, NAMED_VALUE_FLOAT at 1 Hz) over UDP on 127.0.0.1, while a
scripted pilot presses tilt keys. Prints the console process's CPU use (process time / wall
time, % of one core; the peer runs in its own process and is not counted) and the refresh
rate (ticks/s and redraw ticks/s). ``--json`` ends with ``{"cpu_pct": …, "refresh_hz": …}``.

    .venv/bin/python bench/console.py --seconds 10 [--json]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import subprocess
import sys
import time

import mavhil  # noqa: F401  (MAVLINK20 before pymavlink)


ATTITUDE_EVERY = 1


def run_peer(port: int, seconds: float) -> None:
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                      source_component=1)
    mav = conn.mav
    t0 = time.monotonic()
    k = 0
    try:
        while True:
            t = k * 0.02
            now = time.monotonic() - t0
            if now > seconds:
                break
            if t > now:
                time.sleep(t - now)
            ms = int(t * 1000)
            r, p = 0.2 * math.sin(t), 0.1 * math.cos(0.7 * t)
            mav.attitude_send(ms, r, p, 0.5, 0.0, 0.0, 0.0)
            mav.attitude_target_send(ms, 0, [math.cos(r / 2), math.sin(r / 2), 0, 0], 0, 0, 0, 0.5)
            mav.local_position_ned_send(ms, 0, 0, -2.0 - 0.1 * math.sin(t), 0, 0, 0)
            mav.servo_output_raw_send(ms * 1000, 0, 1500, 1520, 1480, 1510, 0, 0, 0, 0)
            if k % 50 == 0:
                mav.heartbeat_send(2, 12, 129, 2, 4)
                mav.sys_status_send(0, 0, 0, 0, 15800, 1400, 80, 0, 0, 0, 0, 0, 0)
                mav.named_value_float_send(ms, b"loop_ms", 3.3)
            while conn.recv_msg() is not None:
                pass
            k += 1
    finally:
        conn.close()


async def run_console(seconds: float) -> dict:
    from gcs.app import GcsApp
    from gcs.link_worker import LinkWorker

    worker = LinkWorker("udpin:127.0.0.1:0")
    port = worker.conn.port.getsockname()[1]
    app = GcsApp(worker=worker)
    app.attitude_every = ATTITUDE_EVERY
    peer = subprocess.Popen([sys.executable, __file__, "--peer", str(port),
                             "--seconds", str(seconds + 1.0)])
    try:
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause(0.5)  # warm up
            ticks0, redraws0 = app.ticks, app.redraws
            w0, c0 = time.monotonic(), time.process_time()
            keys = ("up", "up", "right", "e", "left", "down")
            k = 0
            while time.monotonic() - w0 < seconds:
                await pilot.press(keys[k % len(keys)])
                k += 1
                await pilot.pause(0.1)
            wall = time.monotonic() - w0
            cpu = time.process_time() - c0
            ticks, redraws = app.ticks - ticks0, app.redraws - redraws0
            received = app.telemetry.stats.total
            sent = dict(worker.sent)
    finally:
        peer.wait(timeout=seconds + 10)
    return {
        "cpu_pct": round(100.0 * cpu / wall, 1),
        "refresh_hz": round(ticks / wall, 1),
        "redraw_hz": round(redraws / wall, 1),
        "received": received,
        "manual_control_hz": round(sent.get("MANUAL_CONTROL", 0) / (wall + 0.5), 1),
        "seconds": round(wall, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--attitude-every", type=int, default=1,
                    help="redraw the horizon every n-th tick (1 = every tick)")
    ap.add_argument("--peer", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.peer is not None:
        run_peer(args.peer, args.seconds)
        return
    global ATTITUDE_EVERY
    ATTITUDE_EVERY = args.attitude_every
    r = asyncio.run(run_console(args.seconds))
    print(f"console CPU {r['cpu_pct']:.1f} % of one core over {r['seconds']} s "
          f"(target <= 15 %); refresh {r['refresh_hz']:.1f} Hz, redraws {r['redraw_hz']:.1f} Hz; "
          f"received {r['received']} messages; MANUAL_CONTROL {r['manual_control_hz']:.1f} Hz")
    if args.json:
        print(json.dumps({"cpu_pct": r["cpu_pct"], "refresh_hz": r["refresh_hz"]}))


if __name__ == "__main__":
    main()
