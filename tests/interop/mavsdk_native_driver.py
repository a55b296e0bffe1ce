"""MAVSDK-Python 4.x, the native binding (``pip install mavsdk``: cmavsdk through ctypes, no
mavsdk_server), against a vehicle on ``udpin://127.0.0.1:PORT``; run as a child process by
test_mavsdk.py, so that a hang or a crash in the C library ends here, not in the test run.

Prints one JSON line per step, ``{"step", "ok", "detail"}``: discovery, info.get_version,
health (all four of global position, home, local position, armable, within 10 s), param
get/set (FLT_LND_RATE as a float), arm, disarm, kill. A timer ends the process after
``--timeout`` s whatever it is doing.

    python mavsdk_native_driver.py --port 14550 --timeout 45
"""

from __future__ import annotations

import argparse
import json
import os
import threading
import time

from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe


def report(step: str, ok: bool, detail: str) -> None:
    print(json.dumps({"step": step, "ok": bool(ok), "detail": detail}), flush=True)


def attempt(fn):
    try:
        return True, fn()
    except Exception as exc:  # noqa: BLE001  (ActionError, InfoError, ParamError…)
        return False, f"{type(exc).__name__}: {exc}"


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--timeout", type=float, default=45.0)
    args = p.parse_args()
    threading.Timer(args.timeout, lambda: os._exit(3)).start()
    log_subscribe(lambda level, msg, f, line: True)  # MAVSDK's own log: swallowed

    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    result = mav.add_any_connection(f"udpin://127.0.0.1:{args.port}")
    system = mav.first_autopilot(15.0)
    if not report_ok("discovery", system is not None,
                     f"add_any_connection → {result}; first_autopilot(15 s) → {system}"):
        os._exit(1)

    from mavsdk.plugins.action import Action
    from mavsdk.plugins.info import Info
    from mavsdk.plugins.param import Param
    from mavsdk.plugins.telemetry import Telemetry
    action, info, param, tel = Action(system), Info(system), Param(system), Telemetry(system)

    ok, version = False, None
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and not ok:  # AUTOPILOT_VERSION is asked for on connect
        ok, version = attempt(info.get_version)
        if not ok:
            time.sleep(0.5)
    report("info.get_version", ok, f"info.get_version() → {version}")

    health, flags = None, {}
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        ok, health = attempt(tel.health)
        if ok:
            flags = {k: getattr(health, k, None) for k in (
                "is_global_position_ok", "is_home_position_ok", "is_local_position_ok",
                "is_armable")}
            if all(flags.values()):
                break
        time.sleep(0.5)
    report("health", bool(flags) and all(flags.values()), f"telemetry.health() → {flags}")

    ok_get, before = attempt(lambda: param.get_param_float("FLT_LND_RATE"))
    ok_set, res = attempt(lambda: param.set_param_float("FLT_LND_RATE", 0.7))
    ok_again, after = attempt(lambda: param.get_param_float("FLT_LND_RATE"))
    report("param get/set", ok_get and ok_set and ok_again and abs(after - 0.7) < 1e-4,
           f"get_param_float(FLT_LND_RATE) → {before}; set_param_float(…, 0.7) → "
           f"{'ok' if ok_set else res}; get again → {after}")

    def armed_becomes(want: bool, timeout: float = 3.0):
        """telemetry.armed() once it says ``want`` (from the 1 Hz HEARTBEAT), or its last."""
        deadline = time.monotonic() + timeout
        while True:
            ok, value = attempt(tel.armed)
            if (ok and value is want) or time.monotonic() >= deadline:
                return value
            time.sleep(0.1)

    ok, res = attempt(action.arm)
    now = armed_becomes(True)
    report("arm", ok and now is True,
           f"action.arm() → {'ok' if ok else res}; telemetry.armed() → {now}")
    ok, res = attempt(action.disarm)
    now = armed_becomes(False)
    report("disarm", ok and now is False,
           f"action.disarm() → {'ok' if ok else res}; telemetry.armed() → {now}")
    ok_arm, res_arm = attempt(action.arm)
    armed_becomes(True)
    ok, res = attempt(action.kill)
    now = armed_becomes(False)
    report("kill", ok_arm and ok and now is False,
           f"action.arm() → {'ok' if ok_arm else res_arm}; action.kill() → "
           f"{'ok' if ok else res}; telemetry.armed() → {now}")
    os._exit(0)  # MAVSDK's threads would keep the process alive


def report_ok(step: str, ok: bool, detail: str) -> bool:
    report(step, ok, detail)
    return ok


if __name__ == "__main__":
    main()
