"""MAVSDK-Python flying ``mavhil sitl`` + ``mavhil companion`` (issue 13's acceptance: "MAVSDK:
discovery, `info.get_version`, health all OK (global position, home, local position,
armable), `action.arm`, `takeoff`, `land`, `disarm` and `kill`, a parameter get/set,
telemetry position, battery %, flight mode and landed state: the flow of MAVSDK's own
takeoff-and-land example completes").

Two packages, two APIs (tests/interop/README.md says why both):

- **mavsdk-grpc 4.0.5** — the classic asyncio API with its bundled ``mavsdk_server``, the one
  MAVSDK-Python's ``examples/takeoff_and_land.py`` is written for. The test starts that
  server itself (so it ends it), ``mavsdk_server -p GRPC udpin://127.0.0.1:PORT``, and
  attaches ``System(mavsdk_server_address="localhost", port=GRPC)``. The example's flow —
  connection_state, health until global position and home are OK, arm, takeoff, a hover,
  land — then the rest of the acceptance: info, the four health flags, telemetry, a
  parameter get/set whose value changes the landing (FLT_LND_RATE, checked against the
  plant's truth), disarm, kill. One run (a module fixture); it goes on past a failed step, so
  every step has its verdict, and one test asserts the example's own order.
- **mavsdk 4.1.0** — the native binding ``pip install mavsdk`` now gives (no server, API
  ``Mavsdk``/``add_any_connection``/``first_autopilot``), driven in a child process
  (mavsdk_native_driver.py: a hang or a crash in the C library cannot take the test run with
  it) through discovery, get_version, health, a parameter, arm, disarm, kill.
"""

from __future__ import annotations

import asyncio
import json
import math
import socket
import subprocess
import sys
import time
from importlib.resources import files
from pathlib import Path

import pytest

from interop_rig import Child, Stack, armed, child_env, free_port

pytestmark = pytest.mark.interop

LAND_RATE = 0.8  # m/s, set_param_float("FLT_LND_RATE", …): the companion's default is 0.5
HOVER_S = 2.0  # the example sleeps 10 s in the air; the altitude is reached by then
STEP_S = 10.0  # each call's bound
HEALTH_S = 6.0  # MAVSDK asks for HOME_POSITION every 2 s


def mavsdk_server() -> Path:
    return Path(str(files("mavsdk_grpc.bin").joinpath("mavsdk_server")))


class Flow:
    """The verdicts: name → (passed, what MAVSDK said and what the vehicle did)."""

    def __init__(self, stack: Stack):
        self.stack = stack
        self.verdicts: dict[str, tuple[bool, str]] = {}

    def verdict(self, name: str, ok: bool, detail: str) -> bool:
        self.verdicts[name] = (bool(ok), detail)
        return bool(ok)


async def _first(stream, pred=lambda x: True, timeout: float = 3.0):
    """The first item of an async telemetry stream with ``pred`` (and the last one seen)."""
    last = None

    async def go():
        nonlocal last
        async for item in stream:
            last = item
            if pred(item):
                return item
    try:
        return await asyncio.wait_for(go(), timeout), last
    except asyncio.TimeoutError:
        return None, last


async def _call(coro, timeout: float = STEP_S):
    """``(True, result)`` or ``(False, 'ExcName: text')``."""
    try:
        return True, await asyncio.wait_for(coro, timeout)
    except asyncio.TimeoutError:
        return False, f"no answer in {timeout:g} s"
    except Exception as exc:  # noqa: BLE001  (MAVSDK's ActionError, InfoError, ParamError…)
        return False, f"{type(exc).__name__}: {exc}"


async def _flow(f: Flow, grpc_port: int) -> None:
    from mavsdk_grpc import System
    from mavsdk_grpc.telemetry import FlightMode, LandedState

    stack = f.stack
    drone = System(mavsdk_server_address="localhost", port=grpc_port)
    await drone.connect()

    state, _ = await _first(drone.core.connection_state(), lambda s: s.is_connected, 15.0)
    if not f.verdict("discovery", state is not None, "core.connection_state() never said "
                     "is_connected in 15 s"):
        return

    ok, version = await _version(drone, 4.0)
    f.verdict("info.get_version", ok, f"info.get_version(): {version}")

    # the example waits for global position and home; the acceptance wants all four
    # the example waits for global position and home (forever); the acceptance wants all four
    def ready(h):
        return h.is_global_position_ok and h.is_home_position_ok
    health, last = await _first(drone.telemetry.health(), ready, HEALTH_S)
    h = health or last
    flags = {k: getattr(h, k, None) for k in ("is_global_position_ok", "is_home_position_ok",
                                              "is_local_position_ok", "is_armable")}
    why = (f"telemetry.health() after {HEALTH_S:g} s: {flags} (SYS_STATUS in the companion's "
           f"record: {_sys_status(stack)}; HOME_POSITION sent "
           f"{len(stack.said('HOME_POSITION'))} times to {_requests(stack, 242)} "
           f"REQUEST_MESSAGE(242))")
    f.verdict("example.health", health is not None, why)
    f.verdict("health", h is not None and all(flags.values()), why)

    pos, last = await _first(drone.telemetry.position(),
                             lambda p: math.isfinite(p.latitude_deg) and p.latitude_deg != 0.0)
    f.verdict("telemetry.position", pos is not None,
              f"telemetry.position(): {pos or last} (GLOBAL_POSITION_INT sent "
              f"{len(stack.said('GLOBAL_POSITION_INT'))} times)")
    bat, last = await _first(drone.telemetry.battery(),
                             lambda b: math.isfinite(b.remaining_percent)
                             and 0.0 < b.remaining_percent <= 100.0)
    f.verdict("telemetry.battery", bat is not None,
              f"telemetry.battery(): {bat or last} (want remaining_percent in (0, 100]; "
              f"BATTERY_STATUS sent {len(stack.said('BATTERY_STATUS'))} times)")
    mode, last = await _first(drone.telemetry.flight_mode(),
                              lambda m: m != FlightMode.UNKNOWN)
    hb = stack.heartbeat()
    f.verdict("telemetry.flight_mode", mode is not None,
              f"telemetry.flight_mode(): {mode or last} (HEARTBEAT autopilot "
              f"{getattr(hb, 'autopilot', None)}, custom_mode {getattr(hb, 'custom_mode', None)}"
              f": MAVSDK decodes a non-ArduPilot custom_mode as PX4's, so the companion runs "
              f"with --mode-numbers px4)")
    landed, last = await _first(drone.telemetry.landed_state(),
                                lambda s: s == LandedState.ON_GROUND)
    f.verdict("telemetry.landed_state", landed is not None,
              f"telemetry.landed_state(): {landed or last} (want ON_GROUND; "
              f"EXTENDED_SYS_STATE sent {len(stack.said('EXTENDED_SYS_STATE'))} times)")

    ok_get, before = await _call(drone.param.get_param_float("FLT_LND_RATE"), 5.0)
    ok_set, result = await _call(drone.param.set_param_float("FLT_LND_RATE", LAND_RATE), 5.0)
    ok_again, after = await _call(drone.param.get_param_float("FLT_LND_RATE"), 5.0)
    echo = [m.param_value for _, m in stack.said("PARAM_VALUE") if m.param_id == "FLT_LND_RATE"]
    param_ok = ok_get and ok_set and ok_again and abs(after - LAND_RATE) < 1e-4
    param_detail = (f"get_param_float(FLT_LND_RATE) → {before}; set_param_float(…, "
                    f"{LAND_RATE}) → {'ok' if ok_set else result}; get again → {after}; "
                    f"companion PARAM_VALUE echoes {echo}")

    ok, result = await _call(drone.action.arm())
    is_armed, _ = await _first(drone.telemetry.armed(), bool, 3.0)
    f.verdict("action.arm", ok and is_armed, f"action.arm(): {'ok' if ok else result}; "
                 f"telemetry.armed(): {bool(is_armed)}; {_acks(stack, 400)}")

    ok_alt, alt_sp = await _call(drone.action.get_takeoff_altitude(), 3.0)
    target = alt_sp if ok_alt else 2.0
    ok, result = await _call(drone.action.takeoff())
    top = await asyncio.to_thread(stack.wait_altitude, lambda a: a >= target - 0.3, 12.0)
    in_air, last = await _first(drone.telemetry.landed_state(),
                                lambda s: s == LandedState.IN_AIR, 2.0)
    f.verdict("action.takeoff", ok and top is not None,
                 f"action.takeoff() to get_takeoff_altitude() = {alt_sp}: "
                 f"{'ok' if ok else result}; truth altitude {stack.altitude():.2f} m "
                 f"(want ≥ {target - 0.3:.1f} within 12 s); landed_state {in_air or last}; "
                 f"{_acks(stack, 22)}")
    hover_from = time.monotonic()
    await asyncio.sleep(HOVER_S)
    hover = stack.truth.between(hover_from)
    hover_note = (f"during the {HOVER_S:g} s after the take-off the truth altitude went "
                  f"{hover[0].altitude if hover else math.nan:.2f} → {stack.altitude():.2f} m, "
                  f"the companion's modes {stack.modes_since(hover_from)} (custom_mode, * "
                  f"armed), its texts {stack.texts_since(hover_from)}")

    ok, result = await _call(drone.action.land())
    start = time.monotonic()
    a0 = stack.altitude()
    down = await asyncio.to_thread(stack.wait_altitude, lambda a: a < 0.05, 15.0)
    rates = [-x.climb for x in stack.truth.between(start + 1.0)
             if x.altitude > 0.3]
    rate = sorted(rates)[len(rates) // 2] if rates else math.nan  # median descent rate
    disarmed, _ = await _first(drone.telemetry.armed(), lambda a: not a, 5.0)
    on_ground, last = await _first(drone.telemetry.landed_state(),
                                   lambda s: s == LandedState.ON_GROUND, 3.0)
    f.verdict("action.land", ok and a0 > 0.5 and down is not None and disarmed is not None,
                 f"action.land() from {a0:.2f} m: {'ok' if ok else result}; on the ground: "
                 f"{down is not None}; disarmed on touchdown: {disarmed is not None}; "
                 f"landed_state {on_ground or last}; {_acks(stack, 21)}; {hover_note}")
    f.verdict("param get/set", param_ok and a0 > 0.5 and abs(rate - LAND_RATE) < 0.15,
              f"{param_detail}; truth median descent {rate:.2f} m/s (want {LAND_RATE:g} ± "
              f"0.15) from {a0:.2f} m (the landing must start in the air: {hover_note})")

    ok, result = await _call(drone.action.disarm())
    hb = await asyncio.to_thread(stack.wait_heartbeat, lambda hb: not armed(hb), 3.0)
    f.verdict("action.disarm", ok and hb is not None,
              f"action.disarm() on the ground: {'ok' if ok else result}; companion disarmed: "
              f"{hb is not None}; {_acks(stack, 400)}")

    ok_arm, arm_result = await _call(drone.action.arm())
    armed_again = await asyncio.to_thread(stack.wait_heartbeat, armed, 3.0)
    ok, result = await _call(drone.action.kill())
    killed = await asyncio.to_thread(stack.wait_heartbeat, lambda hb: not armed(hb), 3.0)
    f.verdict("action.kill", ok_arm and armed_again is not None and ok and killed is not None,
              f"action.arm(): {'ok' if ok_arm else arm_result}, companion armed: "
              f"{armed_again is not None}; action.kill() (ARM_DISARM p1=0 p2=21196): "
              f"{'ok' if ok else result}; companion disarmed: {killed is not None}")


async def _version(drone, timeout: float):
    """info.get_version(), asked again until AUTOPILOT_VERSION has come (MAVSDK requests it on
    connect, every 2 s until it arrives): ``(True, version)`` or ``(False, the last error)``."""
    deadline = time.monotonic() + timeout
    while True:
        ok, result = await _call(drone.info.get_version(), timeout)
        if ok or "NOT_RECEIVED" not in result or time.monotonic() >= deadline:
            return ok, result
        await asyncio.sleep(0.5)


def _sys_status(stack: Stack) -> str:
    seen = stack.said("SYS_STATUS")
    if not seen:
        return "none"
    m = seen[-1][1]
    return (f"present {m.onboard_control_sensors_present:#x} health "
            f"{m.onboard_control_sensors_health:#x} battery_remaining {m.battery_remaining}")


def _requests(stack: Stack, message_id: int) -> int:
    return sum(1 for _, m in stack.heard("COMMAND_LONG")
               if m.command == 512 and round(m.param1) == message_id)


def _acks(stack: Stack, command: int) -> str:
    sent = [m for _, m in stack.heard("COMMAND_LONG") if m.command == command]
    acks = [m.result for _, m in stack.said("COMMAND_ACK") if m.command == command]
    last = sent[-1] if sent else None
    params = [last.param1, last.param2, last.param7] if last else []
    return f"COMMAND_LONG {command} sent {len(sent)}× (last p1,p2,p7 {params}), acks {acks}"


#: MAVSDK reads any non-ArduPilot custom_mode as PX4's (mavhil/contract.py: MODE_NUMBERINGS)
PX4_NUMBERS = ("--mode-numbers", "px4")


@pytest.fixture(scope="module")
def grpc_flow(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("mavsdk-grpc")
    port, grpc_port = free_port(), free_port(socket.SOCK_STREAM)
    with Stack(workdir, f"udpout:127.0.0.1:{port}", companion_args=PX4_NUMBERS) as stack:
        server = Child("mavsdk_server", [str(mavsdk_server()), "-p", str(grpc_port),
                                         f"udpin://127.0.0.1:{port}"], workdir)
        flow = Flow(stack)
        try:
            asyncio.run(asyncio.wait_for(_flow(flow, grpc_port), 120.0))
        except asyncio.TimeoutError:
            flow.verdict("flow", False, "the flow did not end in 120 s")
        finally:
            server.stop(grace_s=2.0)
            print("----- mavsdk_server\n" + server.text()[-4000:])
    return flow


def _check(flow, name):
    assert name in flow.verdicts, f"step {name!r} not reached: {flow.verdicts}"
    ok, detail = flow.verdicts[name]
    assert ok, detail


#: examples/takeoff_and_land.py (MAVSDK-Python, the classic API), step by step
EXAMPLE = [("connect, wait for connection_state().is_connected", "discovery"),
           ("wait for health(): is_global_position_ok and is_home_position_ok",
            "example.health"),
           ("action.arm()", "action.arm"), ("action.takeoff()", "action.takeoff"),
           ("action.land()", "action.land")]


def test_takeoff_and_land_example_completes(grpc_flow):
    """examples/takeoff_and_land.py in its order: each step must pass before the next counts
    (the example waits for health forever, and a failed arm raises)."""
    for what, name in EXAMPLE:
        ok, detail = grpc_flow.verdicts.get(name, (False, "not reached"))
        assert ok, f"the example stops at {what}: {detail}"


@pytest.mark.parametrize("step", [
    "discovery", "info.get_version", "health", "telemetry.position", "telemetry.battery",
    "telemetry.flight_mode", "telemetry.landed_state", "action.arm", "action.takeoff",
    "action.land", "param get/set", "action.disarm", "action.kill"])
def test_grpc_step(grpc_flow, step):
    _check(grpc_flow, step)


# ---------------------------------------------------------------- mavsdk 4.x, native


NATIVE_STEPS = ["discovery", "info.get_version", "health", "param get/set", "arm", "disarm",
                "kill"]


@pytest.fixture(scope="module")
def native_flow(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("mavsdk-native")
    port = free_port()
    driver = Path(__file__).with_name("mavsdk_native_driver.py")
    with Stack(workdir, f"udpout:127.0.0.1:{port}", companion_args=PX4_NUMBERS) as stack:
        try:
            r = subprocess.run([sys.executable, str(driver), "--port", str(port),
                                "--timeout", "45"], capture_output=True, text=True,
                               timeout=60, env=child_env(), cwd=workdir)
        except subprocess.TimeoutExpired as exc:
            pytest.fail(f"the native MAVSDK driver did not end in 60 s: {exc.stdout}")
        print("----- mavsdk_native_driver\n" + r.stdout[-4000:] + r.stderr[-2000:])
        verdicts = {}
        for line in r.stdout.splitlines():
            if line.startswith("{"):
                v = json.loads(line)
                verdicts[v["step"]] = (v["ok"], v["detail"])
        # the driver checks what MAVSDK says; the companion's record says what it did
        kill = verdicts.get("kill")
        if kill and kill[0]:
            # the companion's next 1 Hz HEARTBEAT says it: MAVSDK may have read a stale False
            # while the one after the kill was still to come
            deadline = time.monotonic() + 3.0
            hb = stack.heartbeat()
            while (hb is None or armed(hb)) and time.monotonic() < deadline:
                time.sleep(0.1)
                hb = stack.heartbeat()
            if hb is None or armed(hb):
                verdicts["kill"] = (False, kill[1] + "; but the companion is still armed")
        verdicts["_exit"] = (r.returncode == 0, f"driver exit {r.returncode}: {r.stderr[-500:]}")
    return verdicts


@pytest.mark.parametrize("step", NATIVE_STEPS)
def test_native_step(native_flow, step):
    assert step in native_flow, f"step {step!r} not reached: {native_flow}"
    ok, detail = native_flow[step]
    assert ok, detail
