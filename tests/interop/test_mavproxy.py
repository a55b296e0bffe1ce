"""MAVProxy 1.8.75, as a new user drives it, flying ``mavhil sitl`` + ``mavhil companion``
(issue 13's acceptance: "`mode ALT_HOLD`, `mode LAND`, `mode STABILIZE`, `arm throttle`,
`param set`, each doing what its name says; no "Unknown mode", no false fence warning", and
"MAVProxy's own [heartbeat], … hover: zero failsafe trips, altitude held within 0.2 m").

One session (a module fixture): the stack in real time, ``mavproxy.py
--master=udpin:127.0.0.1:PORT --no-state`` typed to through its standard input, each command
checked where it acts: the companion's own record of its GCS link (``--tlog``: its HEARTBEAT's
armed flag and custom_mode, its COMMAND_ACK and PARAM_VALUE) and the plant's truth
(``--truth``: altitude, climb rate, tilt), not only what MAVProxy prints. The script goes on
after a step fails, so that every step gets its own verdict; each test asserts one.

The hover here is :data:`HOVER_S` of real time with MAVProxy's own 1 Hz heartbeat, 10 s
unless ``MAVHIL_INTEROP_HOVER_S`` says (60 for the acceptance's minute); the heartbeat-only
ground station's 60 s are flown in lockstep (test_heartbeat_hover.py), where they take a few
seconds.
"""

from __future__ import annotations

import math
import os
import re
import time

import pytest

from interop_rig import Mavproxy, Stack, armed, free_port, wait_until
from mavhil.contract import CUSTOM_MODE, Mode

pytestmark = pytest.mark.interop

# s of real-time hover with MAVProxy's heartbeat; the acceptance's full minute on demand:
# MAVHIL_INTEROP_HOVER_S=60 python -m pytest tests/interop/test_mavproxy.py
HOVER_S = float(os.environ.get("MAVHIL_INTEROP_HOVER_S", "10"))
TAKEOFF_M = 1.5  # `takeoff 1.5`
V_UP = 0.8  # m/s, `param set ALT_V_UP 0.8`: the take-off climbs no faster (default 3 m/s)
ACK = r"Got COMMAND_ACK: {}: (\w+)"


class Session:
    """The steps' verdicts: name → (passed, what was sent, what came back)."""

    def __init__(self, stack: Stack, mp: Mavproxy):
        self.stack, self.mp = stack, mp
        self.verdicts: dict[str, tuple[bool, str]] = {}
        self.hover: dict = {}

    def verdict(self, name: str, ok: bool, detail: str) -> bool:
        self.verdicts[name] = (bool(ok), detail)
        return bool(ok)

    def command(self, text: str, ack_of: str | None, timeout: float = 4.0) -> str:
        """Type ``text``; MAVProxy's word on the COMMAND_ACK of ``ack_of`` (or 'no ack')."""
        since = self.mp.send(text)
        if ack_of is None:
            return ""
        m = self.mp.wait_line(ACK.format(ack_of), timeout, since)
        return m.group(1) if m else "no ack"

    def mode_is(self, mode: Mode, is_armed: bool, timeout: float = 3.0):
        want = CUSTOM_MODE[mode]
        return self.stack.wait_heartbeat(
            lambda hb: hb.custom_mode == want and armed(hb) == is_armed, timeout)

    def describe_hb(self) -> str:
        hb = self.stack.heartbeat()
        if hb is None:
            return "no HEARTBEAT from the companion"
        return (f"companion HEARTBEAT custom_mode {hb.custom_mode}, "
                f"{'armed' if armed(hb) else 'disarmed'}")


def _failsafe_texts(texts: list[str]) -> list[str]:
    return [t for t in texts if re.search(r"GCS.*lost|failsafe", t, re.I)]


def _run(s: Session) -> None:
    stack, mp = s.stack, s.mp
    if not mp.wait_line(r"Detected vehicle 1:1", 20.0):
        s.verdict("connect", False, "MAVProxy never printed 'Detected vehicle 1:1'")
        return
    s.verdict("connect", True, "")
    connected = mp.when(r"Detected vehicle 1:1")
    # the estimator converges in the plant's first seconds: arming before would be refused
    stack.wait_settled()

    # -- mode STABILIZE, arm throttle: armed in ATTITUDE (custom_mode 0), on the ground, level
    ack = s.command("mode STABILIZE", "DO_SET_MODE")
    hb = s.mode_is(Mode.ATTITUDE, False)
    s.verdict("mode STABILIZE", ack == "ACCEPTED" and hb is not None,
              f"`mode STABILIZE` (DO_SET_MODE p2=0): ack {ack}; {s.describe_hb()}; want "
              f"custom_mode {CUSTOM_MODE[Mode.ATTITUDE]} (ATTITUDE) disarmed")
    ack = s.command("arm throttle", "COMPONENT_ARM_DISARM")
    hb = s.mode_is(Mode.ATTITUDE, True)
    t0 = time.monotonic()
    time.sleep(1.5)
    ground = stack.truth.between(t0)
    still = ground and max(x.altitude for x in ground) < 0.1 and max(
        x.tilt_deg for x in ground) < 3.0
    s.verdict("arm throttle (STABILIZE)", ack == "ACCEPTED" and hb is not None and still,
              f"`arm throttle` (ARM_DISARM p1=1 p2=0): ack {ack}; {s.describe_hb()}; want "
              f"armed in ATTITUDE (custom_mode 0); truth over 1.5 s: max altitude "
              f"{max((x.altitude for x in ground), default=math.nan):.2f} m, max tilt "
              f"{max((x.tilt_deg for x in ground), default=math.nan):.1f}° (want on the "
              f"ground, level, motors idle: no pilot throttle)")
    ack = s.command("disarm", "COMPONENT_ARM_DISARM")
    s.verdict("disarm", ack == "ACCEPTED" and s.mode_is(Mode.ATTITUDE, False) is not None,
              f"`disarm`: ack {ack}; {s.describe_hb()}")

    # -- the parameter list: MAVProxy asks by MAVFTP first, falls back to PARAM_REQUEST_LIST
    # every MAVFTP request answered (a NAK), so MAVProxy falls back to PARAM_REQUEST_LIST at
    # once rather than after its FTP timeout; how long it took is printed, not asserted
    got = mp.wait_line(r"Received (\d+) parameters", 25.0)
    took = (mp.when(r"Received (\d+) parameters") or time.monotonic()) - connected
    ftp = [line for line in mp.output() if line.startswith("FTP:")]
    ftp_asked = len(stack.heard("FILE_TRANSFER_PROTOCOL"))
    ftp_answered = len(stack.said("FILE_TRANSFER_PROTOCOL"))
    s.verdict("parameters", got is not None and ftp_answered >= ftp_asked,
              f"parameter list {'after %.1f s' % took if got else 'never received'}; "
              f"MAVProxy: {ftp or 'no FTP message'}; the companion answered "
              f"FILE_TRANSFER_PROTOCOL {ftp_answered} times to {ftp_asked} requests")

    # -- param set: the companion's echo, and the next take-off climbs no faster than it
    since = mp.send(f"param set ALT_V_UP {V_UP}")
    echo = wait_until(lambda: [m for _, m in stack.said("PARAM_VALUE")
                               if m.param_id == "ALT_V_UP" and abs(m.param_value - V_UP) < 1e-4],
                      5.0)
    failed = mp.wait_line(r"Failed to set", 3.5, since)
    param_echo = (echo is not None and failed is None,
                  f"`param set ALT_V_UP {V_UP}` (PARAM_SET type REAL32): companion echo "
                  f"{'PARAM_VALUE ALT_V_UP=%g' % echo[-1].param_value if echo else 'none'}; "
                  f"MAVProxy: {failed.string if failed else 'no failure printed'}")

    # -- mode ALT_HOLD, arm throttle: armed in ALT_HOLD (custom_mode 2), stays on the ground
    ack = s.command("mode ALT_HOLD", "DO_SET_MODE")
    hb = s.mode_is(Mode.ALT_HOLD, False)
    alt_hold_disarmed = (ack == "ACCEPTED" and hb is not None,
                         f"`mode ALT_HOLD` disarmed (DO_SET_MODE p2=2): ack {ack}; "
                         f"{s.describe_hb()}")
    ack = s.command("arm throttle", "COMPONENT_ARM_DISARM")
    hb = s.mode_is(Mode.ALT_HOLD, True)
    t0 = time.monotonic()
    time.sleep(1.5)
    ground = stack.truth.between(t0)
    stays = ground and max(x.altitude for x in ground) < 0.15
    s.verdict("arm throttle (ALT_HOLD)", ack == "ACCEPTED" and hb is not None and stays,
              f"`arm throttle` after `mode ALT_HOLD`: ack {ack}; {s.describe_hb()}; truth max "
              f"altitude over 1.5 s {max((x.altitude for x in ground), default=math.nan):.2f} m "
              f"(want armed in ALT_HOLD, custom_mode 2, holding the ground: no take-off)")

    # -- takeoff 2.5: climbs to 2.5 m, no faster than ALT_V_UP
    ack = s.command(f"takeoff {TAKEOFF_M}", "NAV_TAKEOFF")
    t0 = time.monotonic()
    top = stack.wait_altitude(lambda a: a >= TAKEOFF_M - 0.2, 10.0)
    climb = stack.truth.between(t0)
    vmax = max((x.climb for x in climb), default=math.nan)
    s.verdict("takeoff", ack == "ACCEPTED" and top is not None,
              f"`takeoff {TAKEOFF_M}` (NAV_TAKEOFF p7={TAKEOFF_M}): ack {ack}; truth reached "
              f"{max((x.altitude for x in climb), default=math.nan):.2f} m in 10 s; "
              f"{s.describe_hb()}")
    ok, detail = param_echo
    s.verdict("param set", ok and top is not None and vmax <= V_UP + 0.15,
              f"{detail}; take-off climb max {vmax:.2f} m/s (want ≤ {V_UP + 0.15:g})")
    time.sleep(1.0)  # TAKEOFF hands over to ALT_HOLD near the altitude

    # -- mode ALT_HOLD in the air: holds the altitude with MAVProxy's 1 Hz heartbeat only
    s.verdict("mode ALT_HOLD (disarmed)", *alt_hold_disarmed)
    ack = s.command("mode ALT_HOLD", "DO_SET_MODE")
    hb = s.mode_is(Mode.ALT_HOLD, True)
    t0 = time.monotonic()
    a0 = stack.altitude()
    time.sleep(HOVER_S)
    hover = stack.truth.between(t0)
    alts = [x.altitude for x in hover]
    spread = max(abs(a - a0) for a in alts) if alts and math.isfinite(a0) else math.nan
    trips = _failsafe_texts(stack.texts_since(t0))
    s.hover = {"start_m": a0, "max_dev_m": spread, "trips": trips,
               "min_m": min(alts, default=math.nan), "max_m": max(alts, default=math.nan)}
    s.verdict("mode ALT_HOLD", ack == "ACCEPTED" and hb is not None and a0 > 0.8
              and spread <= 0.2,
              f"`mode ALT_HOLD` at {a0:.2f} m: ack {ack}; {s.describe_hb()}; truth over "
              f"{HOVER_S:g} s {s.hover['min_m']:.2f}..{s.hover['max_m']:.2f} m (want within "
              f"0.2 m of {a0:.2f}); the companion's modes {stack.modes_since(t0)} "
              f"(custom_mode, * armed)")
    s.verdict("hover", not trips and a0 > 0.8 and spread <= 0.2,
              f"{HOVER_S:g} s of ALT_HOLD with MAVProxy's heartbeat: failsafe STATUSTEXT "
              f"{trips or 'none'}; altitude {s.hover['min_m']:.2f}..{s.hover['max_m']:.2f} m "
              f"from {a0:.2f} m")

    # -- mode LAND: descends, touches down, disarms
    a_land = stack.altitude()
    airborne = a_land > 0.5
    ack = s.command("mode LAND", "DO_SET_MODE")
    land_hb = s.mode_is(Mode.LAND, True, timeout=2.5)
    down = stack.wait_altitude(lambda a: a < 0.05, 20.0)
    disarmed = s.stack.wait_heartbeat(lambda hb: not armed(hb), 5.0)
    s.verdict("mode LAND", airborne and ack == "ACCEPTED" and land_hb is not None
              and down is not None and disarmed is not None,
              f"`mode LAND` (DO_SET_MODE p2=9) from {a_land:.2f} m "
              f"({'airborne' if airborne else 'already on the ground'}): "
              f"ack {ack}; custom_mode {CUSTOM_MODE[Mode.LAND]} armed seen: "
              f"{land_hb is not None}; on the ground: {down is not None}; disarmed after: "
              f"{disarmed is not None}; {s.describe_hb()}")


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("mavproxy")
    port = free_port()
    with Stack(workdir, f"udpout:127.0.0.1:{port}") as stack:
        mp = Mavproxy(workdir, f"udpin:127.0.0.1:{port}")
        try:
            s = Session(stack, mp)
            _run(s)
            stack.said()  # the record read to its end before the processes stop
        finally:
            mp.stop()
            print("----- mavproxy\n" + "\n".join(mp.output())[-6000:])
    return s


def _check(session, name):
    assert name in session.verdicts, f"step {name!r} not reached: {session.verdicts}"
    ok, detail = session.verdicts[name]
    assert ok, detail


def test_mavproxy_connects(session):
    _check(session, "connect")


def test_mode_stabilize_selects_attitude(session):
    _check(session, "mode STABILIZE")


def test_arm_throttle_in_stabilize_arms_on_the_ground(session):
    _check(session, "arm throttle (STABILIZE)")


def test_disarm(session):
    _check(session, "disarm")


def test_mode_alt_hold_disarmed_is_the_mode_arming_enters(session):
    _check(session, "mode ALT_HOLD (disarmed)")


def test_arm_throttle_in_alt_hold_does_not_take_off(session):
    _check(session, "arm throttle (ALT_HOLD)")


def test_takeoff_climbs_to_the_altitude(session):
    _check(session, "takeoff")


def test_parameters_arrive_without_waiting_for_mavftp(session):
    _check(session, "parameters")


def test_param_set_changes_what_the_vehicle_does(session):
    _check(session, "param set")


def test_mode_alt_hold_holds_the_altitude(session):
    _check(session, "mode ALT_HOLD")


def test_hover_with_mavproxy_heartbeat_trips_no_failsafe(session):
    _check(session, "hover")


def test_mode_land_lands_and_disarms(session):
    _check(session, "mode LAND")


def test_no_unknown_mode(session):
    bad = [line for line in session.mp.output() if "Unknown mode" in line]
    assert not bad, bad


def test_no_false_fence_warning(session):
    """MAVProxy's fence module starts healthy and says "fence breach" at the first SYS_STATUS
    whose health word lacks MAV_SYS_STATUS_GEOFENCE (0x100000), present or not
    (mavproxy_fence.py handle_sys_status): a vehicle with no fence must report it healthy."""
    bad = [line for line in session.mp.output() if re.search(r"fence breach", line, re.I)]
    status = session.stack.said("SYS_STATUS")
    health = status[-1][1].onboard_control_sensors_health if status else None
    assert not bad, (f"MAVProxy printed {bad}: the companion's SYS_STATUS health word is "
                     f"{health if health is None else hex(health)}, without the GEOFENCE bit "
                     f"0x100000")
