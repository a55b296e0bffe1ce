"""The GCS link's rules with the programs as processes (issue 13's acceptance: "A message
addressed to another sysid changes nothing; a bound port gives "address in use". Two ground
stations at once both get every stream and both can command").

The ground stations are pymavlink peers (:class:`interop_rig.Peer`) with the stock clients'
identities (QGC 255/190, MAVProxy 255/230) and their 1 Hz heartbeat, so what each receives
can be counted exactly; the companion's own record of its GCS link (``--tlog``) says what it
sent.
"""

from __future__ import annotations

import errno
import re
import socket
import subprocess
import time

import pytest

from interop_rig import (M, Child, Peer, Stack, armed, child_env, free_port, mavhil_argv,
                         wait_until)
from mavhil.contract import CUSTOM_MODE, Mode

pytestmark = pytest.mark.interop

QGC, MAVPROXY = (255, 190), (255, 230)
IN_USE = re.compile(r"address (already )?in use", re.I)


def _param(peer: Peer, name: str, timeout: float = 2.0) -> float | None:
    """PARAM_REQUEST_READ to 1/1; the value the companion echoes (None: no answer)."""
    since = len(peer.received)
    peer.send(peer.mav.param_request_read_encode(1, 1, name.encode(), -1))
    rx = peer.wait(lambda r: r.kind == "PARAM_VALUE" and r.msg.param_id == name, timeout, since)
    return rx.msg.param_value if rx else None


def _next_heartbeat(peer: Peer, timeout: float = 2.5):
    """The companion's next HEARTBEAT from now (its state after what was sent before)."""
    rx = peer.wait(lambda r: r.kind == "HEARTBEAT" and r.src == (1, 1), timeout,
                   len(peer.received))
    return rx.msg if rx else None


def _reset(peer: Peer, value: float) -> None:
    """Disarmed, arming into ATTITUDE, FLT_TAKEOFF_ALT = ``value``: the state each batch
    starts from, set by messages to 1/1 (asserted)."""
    peer.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    peer.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                      CUSTOM_MODE[Mode.ATTITUDE])
    peer.send(peer.mav.param_set_encode(1, 1, b"FLT_TAKEOFF_ALT", value,
                                        M.MAV_PARAM_TYPE_REAL32))
    time.sleep(0.2)
    hb = _next_heartbeat(peer)
    assert hb is not None and not armed(hb) and hb.custom_mode == CUSTOM_MODE[Mode.ATTITUDE], hb
    assert _param(peer, "FLT_TAKEOFF_ALT") == pytest.approx(value)


# ---------------------------------------------------------------- addressed elsewhere


@pytest.fixture(scope="module")
def addressed(tmp_path_factory):
    """Each target gets PARAM_SET FLT_TAKEOFF_ALT, DO_SET_MODE ALT_HOLD and ARM; after each
    batch: (the parameter, the HEARTBEAT's custom_mode and armed flag, the acks it got)."""
    workdir = tmp_path_factory.mktemp("addressed")
    port = free_port()
    out = {}
    with Stack(workdir, f"udpout:127.0.0.1:{port}") as stack:
        peer = Peer(f"udpin:127.0.0.1:{port}", *QGC)
        try:
            assert peer.wait(lambda r: r.kind == "HEARTBEAT" and r.src == (1, 1), 15.0)
            stack.wait_settled()
            before = _param(peer, "FLT_TAKEOFF_ALT")
            for name, target in (("other system", (42, 1)), ("other component", (1, 42)),
                                 ("this vehicle", (1, 1))):
                _reset(peer, before)
                since = len(peer.received)
                value = before + {"other system": 1.0, "other component": 2.0,
                                  "this vehicle": 0.5}[name]
                peer.send(peer.mav.param_set_encode(*target, b"FLT_TAKEOFF_ALT", value,
                                                    M.MAV_PARAM_TYPE_REAL32))
                peer.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                  CUSTOM_MODE[Mode.ALT_HOLD], target=target)
                peer.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=target)
                time.sleep(0.3)  # the acks, were there any
                hb = _next_heartbeat(peer)
                acks = [(r.msg.command, r.msg.result) for r in peer.of("COMMAND_ACK", since)]
                out[name] = dict(before=before, sent=value, after=_param(peer, "FLT_TAKEOFF_ALT"),
                                 mode=hb.custom_mode if hb else None,
                                 armed=armed(hb) if hb else None, acks=acks,
                                 texts=[r.msg.text for r in peer.of("STATUSTEXT", since)])
            _reset(peer, before)
        finally:
            peer.close()
    return out


@pytest.mark.parametrize("where", ["other system", "other component"])
def test_a_message_for_someone_else_changes_nothing(addressed, where):
    r = addressed[where]
    changed = []
    if r["after"] != r["before"]:
        changed.append(f"FLT_TAKEOFF_ALT {r['before']} → {r['after']}")
    if r["mode"] != CUSTOM_MODE[Mode.ATTITUDE] or r["armed"]:
        changed.append(f"HEARTBEAT custom_mode {r['mode']}, armed {r['armed']}")
    assert not changed and not r["acks"], (
        f"PARAM_SET, DO_SET_MODE and ARM_DISARM addressed to the {where} "
        f"({'42/1' if where == 'other system' else '1/42'}): changed {changed or 'nothing'}; "
        f"COMMAND_ACKs {r['acks']}; texts {r['texts']}")


def test_the_same_messages_for_this_vehicle_are_obeyed(addressed):
    """The control: the same batch addressed to 1/1 does change the vehicle."""
    r = addressed["this vehicle"]
    assert r["after"] == pytest.approx(r["sent"]), r
    assert r["mode"] == CUSTOM_MODE[Mode.ALT_HOLD] and r["armed"], r


# ---------------------------------------------------------------- exclusive ports


def _companion(port: int, *, gcs_port: int | None = None, duration: float = 2.0,
               vehicle_in: bool = True):
    gcs = f"udpin:127.0.0.1:{gcs_port}" if gcs_port else f"udpout:127.0.0.1:{free_port()}"
    vehicle = f"udpin:127.0.0.1:{port}" if vehicle_in else f"udpin:127.0.0.1:{free_port()}"
    return mavhil_argv("companion", "--vehicle", vehicle, "--gcs", gcs,
                       "--duration-s", f"{duration:g}")


def _second(argv, timeout: float = 15.0) -> subprocess.CompletedProcess:
    """A companion run to its end (``--duration-s``) or its refusal, output captured."""
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout,
                          env=child_env(), stdin=subprocess.DEVNULL)


def _holder(port: int, reuse: bool) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if reuse:  # as pymavlink's mavudp (so MAVProxy's udpin) binds
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind(("127.0.0.1", port))
    return s


def _assert_refused(r: subprocess.CompletedProcess, port: int, holder: str) -> None:
    err = r.stderr.strip()
    assert r.returncode == 2 and IN_USE.search(err) and str(port) in err, (
        f"a companion on udpin:127.0.0.1:{port} while {holder} holds it: exit "
        f"{r.returncode}, stderr {err[-300:]!r} (want exit 2 and 'address in use' naming "
        f"the port)")
    assert "Traceback" not in r.stderr


def test_a_port_held_by_another_mavhil_process_gives_address_in_use(tmp_path):
    port = free_port()
    first = Child("first-companion", _companion(port, duration=20.0), tmp_path)
    try:
        time.sleep(1.5)  # the first has bound its port
        r = _second(_companion(port))
        assert first.alive, "the first companion stopped"
        _assert_refused(r, port, "another mavhil companion")
    finally:
        first.stop()


@pytest.mark.parametrize("reuse", [False, True], ids=["plain socket", "SO_REUSEADDR socket"])
def test_a_port_held_by_another_program_gives_address_in_use(reuse):
    """A plain socket, and one bound as pymavlink (MAVProxy's udpin) binds, SO_REUSEADDR
    set: the companion must not share the port with either."""
    port = free_port()
    holder = _holder(port, reuse)
    try:
        _assert_refused(_second(_companion(port)), port,
                        "a socket with SO_REUSEADDR" if reuse else "a plain socket")
    finally:
        holder.close()


def test_a_ground_station_cannot_share_the_companions_port(tmp_path):
    """The other way round: the companion holds its GCS port (udpin); MAVProxy started on the
    same port (pymavlink binds with SO_REUSEADDR) must get 'address in use', not half the
    stream."""
    gcs_port = free_port()
    first = Child("companion", _companion(free_port(), gcs_port=gcs_port, duration=10.0,
                                          vehicle_in=False), tmp_path)
    try:
        time.sleep(1.5)  # the companion has bound its port
        try:
            _holder(gcs_port, reuse=True).close()
        except OSError as exc:
            assert exc.errno == errno.EADDRINUSE, exc
        else:
            pytest.fail(f"a SO_REUSEADDR socket (as MAVProxy's udpin) bound 127.0.0.1:"
                        f"{gcs_port} beside the companion's --gcs udpin: the two share it")
    finally:
        first.stop()


# ---------------------------------------------------------------- two ground stations


#: what the companion sends one ground station in answer to it, not as a stream to all
REPLIES = {"COMMAND_ACK", "PARAM_VALUE", "STATUSTEXT", "MISSION_COUNT", "MISSION_ACK",
           "MISSION_ITEM_INT", "FILE_TRANSFER_PROTOCOL", "TIMESYNC", "MESSAGE_INTERVAL",
           "AUTOPILOT_VERSION", "UNKNOWN_300", "PING"}
WINDOW_S = 2.0


@pytest.mark.parametrize("wiring", ["one udpin port", "two --gcs"])
def test_two_ground_stations_both_get_every_stream_and_both_command(tmp_path, wiring):
    if wiring == "one udpin port":
        port = free_port()
        gcs = f"udpin:127.0.0.1:{port}"
        addresses = [f"udpout:127.0.0.1:{port}"] * 2
    else:
        ports = [free_port(), free_port()]
        gcs = [f"udpout:127.0.0.1:{p}" for p in ports]
        addresses = [f"udpin:127.0.0.1:{p}" for p in ports]
    with Stack(tmp_path, gcs) as stack:
        a = Peer(addresses[0], *QGC)
        b = Peer(addresses[1], *MAVPROXY)
        try:
            problems = _two_stations(stack, a, b)
        finally:
            a.close()
            b.close()
    assert not problems, f"{wiring}: " + "; ".join(problems)


def _two_stations(stack: Stack, a: Peer, b: Peer) -> list[str]:
    problems = []
    wait_until(lambda: a.of("HEARTBEAT") or b.of("HEARTBEAT"), 15.0)
    time.sleep(1.2)  # both peers have beaten, and are known to the companion if ever
    t0 = time.time()
    since = {id(p): len(p.received) for p in (a, b)}
    time.sleep(WINDOW_S)
    sent: dict[str, int] = {}
    for t, m in stack.said():
        if t >= t0 and m.get_type() not in REPLIES:
            sent[m.get_type()] = sent.get(m.get_type(), 0) + 1
    streams = sorted(k for k, n in sent.items() if n >= 2)  # at 1 Hz or faster
    if "HEARTBEAT" not in streams or "ATTITUDE" not in streams:
        problems.append(f"the companion's record has no streams in {WINDOW_S:g} s: {sent}")
    for peer, who in ((a, "QGC 255/190"), (b, "MAVProxy 255/230")):
        got = {k: len(peer.of(k, since[id(peer)])) for k in streams}
        # one message of slack: the window's last may be in the record and not yet here
        short = {k: f"{got[k]}/{sent[k]}" for k in streams if got[k] < 0.8 * sent[k] - 1
                 or got[k] == 0}
        if short:
            problems.append(f"{who} got only {short} of what the companion sent in "
                            f"{WINDOW_S:g} s")
    # both command: each sets the mode arming enters, and gets its own COMMAND_ACK
    for peer, mode, who in ((a, Mode.ALT_HOLD, "QGC"), (b, Mode.ATTITUDE, "MAVProxy")):
        n = {id(p): len(p.received) for p in (a, b)}
        peer.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                          CUSTOM_MODE[mode])
        ack = peer.wait(lambda r: r.kind == "COMMAND_ACK" and r.src == (1, 1)
                        and r.msg.command == M.MAV_CMD_DO_SET_MODE, 2.0, n[id(peer)])
        if ack is None or ack.msg.result != M.MAV_RESULT_ACCEPTED:
            problems.append(f"{who}'s DO_SET_MODE {mode.name}: "
                            f"{'no COMMAND_ACK' if ack is None else 'result %d' % ack.msg.result}")
        for other, name in ((a, "QGC"), (b, "MAVProxy")):
            hb = other.wait(lambda r: r.kind == "HEARTBEAT" and r.src == (1, 1)
                            and r.msg.custom_mode == CUSTOM_MODE[mode], 2.5, n[id(other)])
            if hb is None:
                problems.append(f"after {who}'s DO_SET_MODE {mode.name}, {name} saw no "
                                f"HEARTBEAT with custom_mode {CUSTOM_MODE[mode]}")
    return problems
