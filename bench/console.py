"""CPU use and refresh rate of the pilot console while flying.

A peer streams telemetry at 50 Hz (ATTITUDE, ATTITUDE_TARGET, LOCAL_POSITION_NED,
SERVO_OUTPUT_RAW every frame; HEARTBEAT, SYS_STATUS, NAMED_VALUE_FLOAT at 1 Hz) over UDP on
127.0.0.1 while a scripted pilot presses a tilt key every 0.1 s. Two modes:

- ``--mode pty`` (default, what a pilot runs): the real console (``App.run()``, not headless)
  in a child process on a 120 × 40 pseudo-terminal; this process plays the vehicle and the
  terminal (reads and discards the screen output, types the keys). The child's CPU is its
  process time / wall time over the measured window: the UI thread, the link worker's thread
  and Textual's input thread, terminal output encoding included.
- ``--mode headless``: ``GcsApp.run_test`` (120 × 40) in this process, the peer in another;
  process time / wall time of this process (UI thread + link worker; Textual's headless driver
  writes no terminal output, so this is a lower bound), with the link worker's thread alone
  from its thread CPU clock.

Each run measures ``--seconds`` after a 0.5 s warm-up; ``--repeat`` runs (3), the best (least
CPU) reported. ``--json`` ends with ``{"cpu_pct": …, "refresh_hz": …}``.

    .venv/bin/python bench/console.py --seconds 8 [--mode pty|headless] [--json]
"""

from __future__ import annotations

import argparse
import asyncio
import fcntl
import json
import math
import os
import select
import struct
import subprocess
import sys
import tempfile
import termios
import time

import mavhil  # noqa: F401  (MAVLINK20 before pymavlink)


ATTITUDE_EVERY = 1


def send_frame(mav, k: int) -> None:
    """One 20 ms frame of the scripted vehicle's telemetry (frame number k)."""
    t = k * 0.02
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


def run_peer(port: int, seconds: float) -> None:
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                      source_component=1)
    t0 = time.monotonic()
    k = 0
    try:
        while True:
            now = time.monotonic() - t0
            if now > seconds:
                break
            if k * 0.02 > now:
                time.sleep(k * 0.02 - now)
            send_frame(conn.mav, k)
            while conn.recv_msg() is not None:
                pass
            k += 1
    finally:
        conn.close()


# ------------------------------------------------------------------ pty mode
KEYS = (b"\x1b[A", b"\x1b[A", b"\x1b[C", b"e", b"\x1b[D", b"\x1b[B")  # up up right e left down


def run_child(port: int, seconds: float, result: str) -> None:
    """The console as a pilot runs it (on this process's terminal), measured from inside."""
    from gcs.app import GcsApp
    from gcs.link_worker import LinkWorker

    worker = LinkWorker(f"udpout:127.0.0.1:{port}")
    marks: dict[str, tuple] = {}
    tick_times: list[float] = []  # of the ticks inside the measured window

    class BenchApp(GcsApp):
        CSS_PATH = os.path.join(os.path.dirname(sys.modules[GcsApp.__module__].__file__),
                                "app.tcss")

        def on_mount(self) -> None:  # Textual also runs GcsApp.on_mount
            self.set_timer(0.5, lambda: self._mark("start"))
            self.set_timer(0.5 + seconds, self._finish)

        def tick(self) -> None:
            if "start" in marks and "end" not in marks:
                tick_times.append(time.monotonic())
            super().tick()

        def _mark(self, name: str) -> None:
            marks[name] = (time.monotonic(), time.process_time(), self.ticks, self.redraws,
                           getattr(self, "rows_repainted", 0),  # (older consoles lack these)
                           worker.thread_cpu_s() if hasattr(worker, "thread_cpu_s") else 0.0,
                           worker.sent.get("MANUAL_CONTROL", 0))

        def _finish(self) -> None:
            self._mark("end")
            self.exit()

    app = BenchApp(worker=worker)
    app.attitude_every = ATTITUDE_EVERY
    app.run()
    (w0, c0, _, r0, l0, k0, m0), (w1, c1, _, r1, l1, k1, m1) = marks["start"], marks["end"]
    wall = w1 - w0
    with open(result, "w") as f:
        json.dump({"cpu_pct": round(100 * (c1 - c0) / wall, 1),
                   "link_cpu_pct": round(100 * (k1 - k0) / wall, 1),
                   # intervals between the window's first and last tick: the timer's own rate,
                   # not ±1 tick at the window's edges
                   "refresh_hz": round((len(tick_times) - 1)
                                       / (tick_times[-1] - tick_times[0]), 1),
                   "redraw_hz": round((r1 - r0) / wall, 1),
                   "rows_per_s": round((l1 - l0) / wall, 1),
                   "received": getattr(app.telemetry, "received", None),
                   "manual_control_hz": round((m1 - m0) / wall, 1),
                   "seconds": round(wall, 1)}, f)


def run_pty(seconds: float) -> dict:
    """Spawn the console on a pty; be its vehicle (UDP) and its terminal (keys, output)."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=1)
    port = conn.port.getsockname()[1]
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    fd, result = tempfile.mkstemp(suffix=".json")
    os.close(fd)
    env = dict(os.environ, TERM="xterm-256color", COLORTERM="truecolor")
    child = subprocess.Popen([sys.executable, __file__, "--child", str(port), "--seconds",
                              str(seconds), "--result", result,
                              "--attitude-every", str(ATTITUDE_EVERY)],
                             stdin=slave, stdout=slave, stderr=slave, env=env, close_fds=True)
    os.close(slave)
    t0 = time.monotonic()
    k = 0
    next_key = t0 + 1.0
    out_bytes = 0
    try:
        while child.poll() is None and time.monotonic() - t0 < seconds + 30.0:
            now = time.monotonic()
            while k * 0.02 <= now - t0:  # 50 Hz frames (dropped until the console spoke)
                send_frame(conn.mav, k)
                k += 1
            if now >= next_key:
                os.write(master, KEYS[int(now * 10) % len(KEYS)])
                next_key += 0.1
            r, _, _ = select.select([master, conn.port.fileno()], [], [], 0.005)
            if master in r:
                try:
                    out_bytes += len(os.read(master, 65536))
                except OSError:
                    break
            while conn.recv_msg() is not None:
                pass
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        os.close(master)
        conn.close()
    with open(result) as f:
        text = f.read()
    os.unlink(result)
    if not text:
        raise SystemExit(f"the console child exited with {child.returncode} and no result")
    r = json.loads(text)
    r["terminal_kB_per_s"] = round(out_bytes / 1000 / (time.monotonic() - t0), 1)
    return r


async def run_console(seconds: float) -> dict:
    from gcs.app import GcsApp
    from gcs.link_worker import LinkWorker

    worker = LinkWorker("udpin:127.0.0.1:0")
    port = worker.link.local_address[1]
    app = GcsApp(worker=worker)
    app.attitude_every = ATTITUDE_EVERY
    peer = subprocess.Popen([sys.executable, __file__, "--peer", str(port),
                             "--seconds", str(seconds + 1.0)])
    try:
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause(0.5)  # warm up
            ticks0, redraws0 = app.ticks, app.redraws
            w0, c0, k0 = time.monotonic(), time.process_time(), worker.thread_cpu_s()
            keys = ("up", "up", "right", "e", "left", "down")
            k = 0
            while time.monotonic() - w0 < seconds:
                await pilot.press(keys[k % len(keys)])
                k += 1
                await pilot.pause(0.1)
            wall = time.monotonic() - w0
            cpu = time.process_time() - c0
            link_cpu = worker.thread_cpu_s() - k0
            ticks, redraws = app.ticks - ticks0, app.redraws - redraws0
            received = app.telemetry.received
            sent = dict(worker.sent)
    finally:
        peer.wait(timeout=seconds + 10)
    return {
        "cpu_pct": round(100.0 * cpu / wall, 1),
        "link_cpu_pct": round(100.0 * link_cpu / wall, 1),
        "refresh_hz": round(ticks / wall, 1),
        "redraw_hz": round(redraws / wall, 1),
        "received": received,
        "manual_control_hz": round(sent.get("MANUAL_CONTROL", 0) / (wall + 0.5), 1),
        "seconds": round(wall, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3, help="runs; the best (least CPU) is reported")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--profile", action="store_true",
                    help="one run under cProfile (UI thread only), top functions printed")
    ap.add_argument("--attitude-every", type=int, default=1,
                    help="redraw the horizon every n-th tick (1 = every tick)")
    ap.add_argument("--mode", choices=("pty", "headless"), default="pty")
    ap.add_argument("--peer", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--result", help=argparse.SUPPRESS)
    args = ap.parse_args()
    global ATTITUDE_EVERY
    ATTITUDE_EVERY = args.attitude_every
    if args.peer is not None:
        run_peer(args.peer, args.seconds)
        return
    if args.child is not None:
        run_child(args.child, args.seconds, args.result)
        return
    if args.profile:
        import cProfile
        import pstats
        prof = cProfile.Profile()
        prof.enable()
        asyncio.run(run_console(args.seconds))
        prof.disable()
        st = pstats.Stats(prof)
        st.sort_stats("tottime").print_stats(25)
        st.sort_stats("cumtime").print_stats(45)
        return
    runs = []
    for _ in range(max(args.repeat, 1)):
        r = run_pty(args.seconds) if args.mode == "pty" else asyncio.run(run_console(args.seconds))
        runs.append(r)
        what = ("whole console process: UI, link worker, input threads, terminal output"
                if args.mode == "pty" else "this process: UI thread + link worker")
        print(f"[{args.mode}] console CPU {r['cpu_pct']:.1f} % of one core (process time / wall, "
              f"{what}; the link worker's thread alone {r['link_cpu_pct']:.1f} %) over "
              f"{r['seconds']} s; refresh {r['refresh_hz']:.1f} Hz, redraw ticks "
              f"{r['redraw_hz']:.1f} Hz; received {r['received']} messages; MANUAL_CONTROL "
              f"{r['manual_control_hz']:.1f} Hz"
              + (f"; terminal output {r['terminal_kB_per_s']} kB/s" if "terminal_kB_per_s" in r
                 else ""))
    best = min(runs, key=lambda r: r["cpu_pct"])
    print(f"best of {len(runs)} [{args.mode}]: console CPU {best['cpu_pct']:.1f} % of one core "
          f"(target <= 15 %) at {best['refresh_hz']:.1f} Hz refresh (target >= 20 Hz)")
    if args.json:
        print(json.dumps({"cpu_pct": best["cpu_pct"], "link_cpu_pct": best["link_cpu_pct"],
                          "refresh_hz": best["refresh_hz"]}))


if __name__ == "__main__":
    main()
