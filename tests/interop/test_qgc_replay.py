"""QGroundControl's connect sequence, replayed against ``mavhil sitl`` + ``mavhil companion``
(issue 13's acceptance: "The QGC connect replay: every request answered, no mission error, no
MAVLink 1 fallback").

QGC itself is not run here (a desktop Qt program); its connect sequence was read from its
source and is :data:`REPLAY`, one row per step with the file it comes from. A pymavlink peer
with QGC's identity (system 255, component 190, MAVLink 2, QGC's HEARTBEAT at 1 Hz) plays it in
order, with QGC's own timeouts and retries, after the vehicle's first HEARTBEAT (where QGC
starts it), and says per step what it sent and what came back. The companion's GCS link is
``udpout`` to the peer's bound port, as to QGC listening on 14550.

Sources (the research notes of issue 13): QGC master = DonLakeFlyer/qgroundcontrol@365ada6
(2026-05-03, the lead maintainer's master), files under src/: Vehicle/InitialConnectStateMachine.cc,
Vehicle/StandardModes.cc, Vehicle/ComponentInformation/RequestMetaDataTypeStateMachine.cc,
FactSystem/ParameterManager.cc, MissionManager/PlanManager.cc, Vehicle/MavCommandQueue.cc,
Vehicle/RequestMessageCoordinator.cc. The PROTOCOL_VERSION step is the released QGC's (every
release before December 2025, 4.x: HTRamsey/qgroundcontrol b44a33f7^
src/Vehicle/InitialConnectStateMachine.h ``_rgStates``): when it fails, that QGC sets its
maximum protocol to 100 and talks MAVLink 1 on every link.
"""

from __future__ import annotations

import struct
import time
from dataclasses import dataclass

import pytest

from interop_rig import M, Peer, Stack, free_port
from companion.modes import Mode
from mavhil.contract import CUSTOM_MODE

pytestmark = pytest.mark.interop

QGC = (255, 190)
QGC_HEARTBEAT = (M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 192, 0, M.MAV_STATE_ACTIVE)
ACK_TIMEOUT_S, ACK_TRIES = 1.2, 3  # MavCommandQueue: 1200 ms, 3 sends (confirmation 0, 1, 2)
MESSAGE_AFTER_ACK_S = 1.0  # RequestMessageCoordinator: the message within 1000 ms of ACCEPTED
PARAMS_S, PARAM_LIST_TRIES = 5.0, 5  # ParameterManager: 5000 ms, up to 4 re-sends
MISSION_S, MISSION_TRIES = 1.5, 6  # PlanManager: 1500 ms, 5 retries
CAP_MISSION_FENCE, CAP_MISSION_RALLY = 16384, 32768  # MAV_PROTOCOL_CAPABILITY


@dataclass(frozen=True)
class Step:
    name: str  # the test id
    sends: str  # what QGC sends
    expects: str  # what it waits for
    source: str  # where in QGC's source (src/…)
    kind: str  # how the replay plays it: request | params | system_time | mission
    msgid: int = 0  # request: REQUEST_MESSAGE param1; mission: mission_type
    index: int = 0  # request: param2
    when: str = ""  # a condition on an earlier answer (capability bits), else always


#: QGC's connect sequence (master, plus the released QGC's PROTOCOL_VERSION), in its order
REPLAY = (
    Step("autopilot_version", "COMMAND_LONG 512 REQUEST_MESSAGE p1=148, p2..p7=0, tgt 1/1",
         "COMMAND_ACK(512, ACCEPTED) + AUTOPILOT_VERSION from 1/1",
         "Vehicle/InitialConnectStateMachine.cc _stateRequestAutopilotVersion", "request", 148),
    Step("protocol_version", "COMMAND_LONG 512 REQUEST_MESSAGE p1=300",
         "COMMAND_ACK(512, ACCEPTED) + PROTOCOL_VERSION(version ≥ 200) from 1/1; else the "
         "released QGC falls back to MAVLink 1",
         "b44a33f7^ Vehicle/InitialConnectStateMachine.cc _stateRequestProtocolVersion",
         "request", 300),
    Step("available_modes", "COMMAND_LONG 512 REQUEST_MESSAGE p1=435, p2=1, then p2=2, … one "
         "at a time", "COMMAND_ACK(512, ACCEPTED) + AVAILABLE_MODES(mode_index i) until i ≥ "
         "number_modes; anything else: no modes",
         "Vehicle/StandardModes.cc StandardModes::request", "request", 435, 1),
    Step("component_metadata", "COMMAND_LONG 512 REQUEST_MESSAGE p1=397",
         "a COMMAND_ACK (UNSUPPORTED, or ACCEPTED + COMPONENT_METADATA)",
         "Vehicle/ComponentInformation/RequestMetaDataTypeStateMachine.cc", "request", 397),
    Step("component_information", "COMMAND_LONG 512 REQUEST_MESSAGE p1=395 (no metadata uri)",
         "a COMMAND_ACK (UNSUPPORTED)",
         "Vehicle/ComponentInformation/RequestMetaDataTypeStateMachine.cc", "request", 395),
    Step("param_request_list", "PARAM_REQUEST_LIST tgt 1, component 0",
         "every PARAM_VALUE from 1/1, param_count consistent, param_index 0..count-1",
         "FactSystem/ParameterManager.cc refreshAllParameters", "params"),
    Step("system_time", "SYSTEM_TIME ×2 (time_unix_usec now, time_boot_ms 0)", "nothing",
         "Vehicle/Vehicle.cc _sendQGCTimeToVehicle", "system_time"),
    Step("mission_list", "MISSION_REQUEST_LIST tgt 1/1, mission_type 0, then MISSION_ACK "
         "ACCEPTED", "MISSION_COUNT(tgt 255/190, count 0, mission_type 0); a MISSION_ACK "
         "error is shown to the user", "MissionManager/PlanManager.cc loadFromVehicle",
         "mission", 0),
    Step("fence_list", "MISSION_REQUEST_LIST mission_type 1 (if MISSION_FENCE)",
         "MISSION_COUNT(count 0, mission_type 1)", "MissionManager/PlanManager.cc",
         "mission", 1, when="fence"),
    Step("rally_list", "MISSION_REQUEST_LIST mission_type 2 (if MISSION_RALLY)",
         "MISSION_COUNT(count 0, mission_type 2)", "MissionManager/PlanManager.cc",
         "mission", 2, when="rally"),
    # after connecting: the pilot picks a mode in the toolbar. MAV_AUTOPILOT_GENERIC gets the
    # generic FirmwarePlugin, whose MAV_CMD_DO_SET_MODE_is_supported() is false (PX4's too):
    # the SET_MODE message, the heartbeat's base_mode with the custom flag, no ack awaited
    Step("set_flight_mode", "SET_MODE tgt 1, base_mode = the HEARTBEAT's | "
         "CUSTOM_MODE_ENABLED, custom_mode ALT_HOLD's", "a HEARTBEAT naming ALT_HOLD within 3 s",
         "Vehicle/Vehicle.cc Vehicle::setFlightMode; FirmwarePlugin/FirmwarePlugin.h "
         "MAV_CMD_DO_SET_MODE_is_supported", "set_mode"),
)
MODE_CHANGE_S = 3.0  # s for the heartbeat to name the mode picked (QGC's toolbar shows it)


class Replay:
    """Plays :data:`REPLAY` on a peer; ``verdicts[step] = (passed, detail)``."""

    def __init__(self, peer: Peer, stack: Stack):
        self.peer, self.stack = peer, stack
        self.verdicts: dict[str, tuple[bool, str]] = {}
        self.capabilities: int | None = None
        self.acks: list = []  # every COMMAND_ACK the replay waited for
        self.mission_errors: list[str] = []
        self.frames: list[tuple[str, bool]] = []  # (kind, MAVLink 2?) of all the vehicle sent

    def verdict(self, step: Step, ok: bool, detail: str) -> None:
        self.verdicts[step.name] = (bool(ok), f"QGC sent {step.sends}; {detail}")

    def _ack(self, since: int, command: int, timeout: float):
        rx = self.peer.wait(lambda r: r.kind == "COMMAND_ACK" and r.src == (1, 1)
                            and r.msg.command == command, timeout, since)
        if rx is not None:
            self.acks.append(rx.msg)
        return rx

    def request(self, msgid: int, index: int = 0) -> tuple[str, object | None, str]:
        """REQUEST_MESSAGE as QGC sends it: ``(result name or 'no ack', the message or None,
        what happened)``."""
        peer = self.peer
        for confirmation in range(ACK_TRIES):
            since = len(peer.received)
            peer.command_long(M.MAV_CMD_REQUEST_MESSAGE, msgid, index,
                              confirmation=confirmation)
            ack = self._ack(since, M.MAV_CMD_REQUEST_MESSAGE, ACK_TIMEOUT_S)
            if ack is not None:
                break
        else:
            return "no ack", None, f"no COMMAND_ACK to {ACK_TRIES} sends, {ACK_TIMEOUT_S} s each"
        result = M.enums["MAV_RESULT"][ack.msg.result].name.replace("MAV_RESULT_", "")
        target = (ack.msg.target_system, ack.msg.target_component)
        said = f"COMMAND_ACK {result} (target {target[0]}/{target[1]})"
        if ack.msg.result != M.MAV_RESULT_ACCEPTED:
            return result, None, said
        msg = peer.wait(lambda r: r.src == (1, 1) and r.msg.get_msgId() == msgid,
                        MESSAGE_AFTER_ACK_S, since)
        if msg is None:
            return result, None, f"{said}, then no message {msgid} in {MESSAGE_AFTER_ACK_S} s"
        return result, msg, f"{said}, then {msg.kind}"

    # -- the steps

    def play(self) -> None:
        for step in REPLAY:
            if step.when and not self._wanted(step.when):
                self.verdicts[step.name] = (True, f"not asked: AUTOPILOT_VERSION capabilities "
                                                  f"{self.capabilities} lack the {step.when} bit")
                continue
            getattr(self, f"_play_{step.kind}")(step)

    def _wanted(self, bit: str) -> bool:
        caps = self.capabilities or 0
        return bool(caps & (CAP_MISSION_FENCE if bit == "fence" else CAP_MISSION_RALLY))

    def _play_request(self, step: Step) -> None:
        if step.msgid == 435:
            return self._available_modes(step)
        result, rx, said = self.request(step.msgid, step.index)
        if step.msgid == 148:
            if rx is not None:
                self.capabilities = rx.msg.capabilities
            self.verdict(step, rx is not None, f"got {said}" + (
                f" (capabilities {self.capabilities:#x})" if rx is not None else ""))
        elif step.msgid == 300:
            version = _protocol_version(rx.msg) if rx is not None else None
            self.verdict(step, version is not None and version[0] >= 200 and version[2] >= 200,
                         f"got {said}" + (f", version/min/max {version}" if version else "")
                         + ("" if version else " — the released QGC now talks MAVLink 1"))
        else:  # component metadata / information: any answer will do
            ok = result not in ("no ack",) and (result != "ACCEPTED" or rx is not None)
            self.verdict(step, ok, f"got {said}")

    def _available_modes(self, step: Step) -> None:
        modes, index, said = [], 1, ""
        while True:
            result, rx, said = self.request(435, index)
            if rx is None or rx.msg.mode_index != index:
                break
            modes.append(rx.msg)
            if index >= rx.msg.number_modes:
                break
            index += 1
        listed = {m.custom_mode: (m.standard_mode, m.mode_name) for m in modes}
        missing = [n for n in CUSTOM_MODE.values() if n not in listed]
        unnamed = [n for n, (std, name) in listed.items() if not std and not name]
        ok = bool(modes) and index >= modes[-1].number_modes and not missing and not unnamed
        self.verdict(step, ok, f"{len(modes)} AVAILABLE_MODES ({listed}); at index {index}: "
                               f"{said}; custom modes missing {missing}, without a name "
                               f"{unnamed}")

    def _play_params(self, step: Step) -> None:
        peer = self.peer
        since = len(peer.received)
        count, got, tries = None, {}, 0
        while tries < PARAM_LIST_TRIES and (count is None or len(got) < count):
            tries += 1
            peer.send(peer.mav.param_request_list_encode(1, 0))
            deadline = time.monotonic() + PARAMS_S
            while time.monotonic() < deadline and (count is None or len(got) < count):
                for rx in peer.of("PARAM_VALUE", since):
                    count = rx.msg.param_count if count is None else count
                    got.setdefault(rx.msg.param_index, set()).add(rx.msg.param_count)
                since = len(peer.received)
                time.sleep(0.05)
        counts = set().union(*got.values()) if got else set()
        ok = count is not None and count > 0 and set(got) == set(range(count)) \
            and counts == {count}
        self.verdict(step, ok, f"{len(got)} PARAM_VALUE indices of param_count {count} "
                               f"(counts seen {sorted(counts)}) after {tries} request(s)")

    def _play_system_time(self, step: Step) -> None:
        since = len(self.peer.received)
        for _ in range(2):
            self.peer.send(self.peer.mav.system_time_encode(int(time.time() * 1e6), 0))
        time.sleep(0.3)
        texts = [r.msg.text for r in self.peer.of("STATUSTEXT", since)]
        self.verdict(step, True, f"no reply expected; STATUSTEXT after it: {texts or 'none'}")

    def _play_mission(self, step: Step) -> None:
        peer, kind = self.peer, step.msgid
        answer, tries = None, 0
        for tries in range(1, MISSION_TRIES + 1):
            since = len(peer.received)
            peer.send(peer.mav.mission_request_list_encode(1, 1, kind))
            answer = peer.wait(lambda r: r.src == (1, 1) and r.kind in ("MISSION_COUNT",
                                                                        "MISSION_ACK"),
                               MISSION_S, since)
            if answer is not None:
                break
        if answer is None:
            self.mission_errors.append(f"type {kind}: no MISSION_COUNT to {tries} requests "
                                       f"(QGC: 'Mission transfer failed')")
            return self.verdict(step, False, f"no MISSION_COUNT to {tries} requests, "
                                             f"{MISSION_S} s each (QGC: 'Mission transfer "
                                             f"failed')")
        m = answer.msg
        if answer.kind == "MISSION_ACK":
            error = M.enums["MAV_MISSION_RESULT"][m.type].name
            self.mission_errors.append(f"type {kind}: {error}")
            return self.verdict(step, False, f"got MISSION_ACK {error} (QGC shows it as an "
                                             f"error to the user)")
        peer.send(peer.mav.mission_ack_encode(1, 1, M.MAV_MISSION_ACCEPTED, kind))
        ok = (m.count == 0 and m.mission_type == kind
              and (m.target_system, m.target_component) == QGC)
        self.verdict(step, ok, f"got MISSION_COUNT count {m.count} mission_type "
                               f"{m.mission_type} target {m.target_system}/{m.target_component}")


    def _play_set_mode(self, step: Step) -> None:
        peer = self.peer
        last = peer.wait(lambda r: r.kind == "HEARTBEAT" and r.src == (1, 1), 2.0)
        if last is None:
            return self.verdict(step, False, "no HEARTBEAT to take base_mode from")
        want = CUSTOM_MODE[Mode.ALT_HOLD]
        base = (last.msg.base_mode & ~M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) \
            | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        since = len(peer.received)
        peer.send(peer.mav.set_mode_encode(1, base, want))
        hb = peer.wait(lambda r: r.kind == "HEARTBEAT" and r.src == (1, 1)
                       and r.msg.custom_mode == want, MODE_CHANGE_S, since)
        texts = [r.msg.text for r in peer.of("STATUSTEXT", since)]
        self.verdict(step, hb is not None,
                     f"{'a' if hb else 'no'} HEARTBEAT with custom_mode {want} within "
                     f"{MODE_CHANGE_S} s; STATUSTEXT: {texts or 'none'}")


def _protocol_version(msg) -> tuple[int, int, int] | None:
    """(version, min, max) of a PROTOCOL_VERSION (300) frame: in no dialect pymavlink 2.4.50
    ships, so read from the raw MAVLink 2 frame (payload ``<HHH8s8s``, trailing zeros cut)."""
    if msg.get_msgId() != 300:
        return None
    raw = bytes(msg.get_msgbuf())
    payload = raw[10:10 + raw[1]] + bytes(22)
    return struct.unpack_from("<HHH", payload)


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("qgc")
    port = free_port()
    with Stack(workdir, f"udpout:127.0.0.1:{port}") as stack:
        peer = Peer(f"udpin:127.0.0.1:{port}", *QGC, heartbeat=QGC_HEARTBEAT)
        try:
            first = peer.wait(lambda r: r.kind == "HEARTBEAT" and r.src == (1, 1), 15.0)
            assert first is not None, "no HEARTBEAT from the companion in 15 s"
            r = Replay(peer, stack)
            r.play()
            time.sleep(0.2)
            r.frames = [(rx.kind, rx.v2) for rx in peer.received if rx.src == (1, 1)]
        finally:
            peer.close()
    return r


@pytest.mark.parametrize("step", [s.name for s in REPLAY])
def test_qgc_connect_step_is_answered(replay, step):
    ok, detail = replay.verdicts[step]
    assert ok, detail


def test_no_mission_error(replay):
    assert not replay.mission_errors, replay.mission_errors


def test_no_mavlink1_fallback(replay):
    """The released QGC stays on MAVLink 2 only if PROTOCOL_VERSION comes back; and the
    vehicle itself never sends a MAVLink 1 frame."""
    v1 = sorted({kind for kind, v2 in replay.frames if not v2})
    ok, detail = replay.verdicts["protocol_version"]
    assert ok and not v1, f"{detail}; MAVLink 1 frames from the vehicle: {v1 or 'none'}"


def test_command_acks_are_addressed_to_qgc(replay):
    targets = sorted({(a.target_system, a.target_component) for a in replay.acks})
    assert replay.acks and targets == [QGC], f"COMMAND_ACK targets {targets} (want 255/190)"
