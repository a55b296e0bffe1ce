"""``mavhil up`` signs both links by default (testbed/up.py, mavhil/link/signing.py).

The unit tests run ``up.run`` with the children and the console replaced by recorders: where
the key is made, with what modes, and that the children get its path, never the key. The
process test starts the plant and the companion with exactly the arguments ``up`` gives them
(``up.child_commands``), with no flag, and plays the rest itself:

- a relay between the plant and the companion, so the test sees every byte of the vehicle
  link;
- the console on the console port (the companion sends to it; the test answers with the key);
- a stock ground station without the key on the extra port (QGroundControl's 14550).

It checks that every packet on both links is signed (incompat_flags bit 0x01), that an
unsigned ARM from the stock ground station, a replay of a captured signed ARM, a correctly
signed ARM stamped ten years ahead and a MAVLink 1 ARM are each refused, reported in a
STATUSTEXT and counted (the named value ``sign_gcs``, the companion's exit summary), with the
vehicle still disarmed; and that after all that the real console still arms, on its own stream
and on a fresh link id, while the companion's own timestamps stay at the wall clock.
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import stat
import time
from pathlib import Path

import pytest

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
from pymavlink.dialects.v10 import common as mavlink1

from mavhil.contract import FORCE_DISARM, SIGNING_GCS, SIGNING_VEHICLE
from mavhil.link import Codec, Signing, load_key_file, mavlink2
from mavhil.link.signing import SIGNING_EPOCH_UNIX, signature_timestamp
from testbed import up

ARM_DISARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM  # 400
SIGNED = mavlink2.MAVLINK_IFLAG_SIGNED
TEN_YEARS_S = 10 * 365.25 * 86400.0


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    up.add_arguments(p)
    return p.parse_args(list(argv))


@pytest.fixture
def config_home(tmp_path, monkeypatch) -> Path:
    """XDG_CONFIG_HOME and HOME in the test's own folder (never the user's)."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    return tmp_path / "config"


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def ports() -> list[str]:
    return ["--vehicle-port", str(free_port()), "--gcs-port", str(free_port()),
            "--gcs-extra-port", str(free_port())]


class Recorded:
    """``up.run`` with the children and the console recorded, not run."""

    def __init__(self, monkeypatch, tmp_path):
        self.argv: dict[str, list[str]] = {}
        self.console: list = []
        monkeypatch.setattr(up.Children, "start",
                            lambda children, name, argv: self.argv.__setitem__(name, argv))
        monkeypatch.setattr(up, "run_gcs", self._console)
        monkeypatch.setattr(up, "wait_for_flight", lambda children, link: None)
        self.logs = str(tmp_path / "logs")

    def _console(self, link, key, watch=None, **kw) -> None:
        link.close()  # the console's worker would own and close it
        self.console.append((link, key))

    def run(self, *argv: str) -> int:
        return up.run(_args(*ports(), "--log-dir", self.logs, *argv))

    def keys_given(self) -> set:
        """The --signing-key of each child and the console's key argument."""
        got = set()
        for argv in self.argv.values():
            got.add(argv[argv.index("--signing-key") + 1] if "--signing-key" in argv else None)
        return got | {key for _, key in self.console}


def test_up_signs_both_links_by_default_with_a_key_made_in_the_config_folder(
        config_home, monkeypatch, tmp_path):
    rec = Recorded(monkeypatch, tmp_path)
    assert rec.run() == 0
    path = config_home / "mavhil" / "signing.key"
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert stat.S_IMODE(os.stat(path.parent).st_mode) == 0o700
    assert set(rec.argv) == {"companion", "sitl"}
    assert rec.keys_given() == {str(path)}  # the plant, the companion and the console
    key = load_key_file(path, create=False).hex()
    assert all(key not in arg for argv in rec.argv.values() for arg in argv)  # a path only
    assert rec.run() == 0 and load_key_file(path).hex() == key  # made once, then kept


def test_up_falls_back_to_the_home_config_folder(tmp_path, monkeypatch):
    monkeypatch.delenv("XDG_CONFIG_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    rec = Recorded(monkeypatch, tmp_path)
    assert rec.run() == 0
    assert rec.keys_given() == {str(tmp_path / "home" / ".config" / "mavhil" / "signing.key")}


def test_up_signing_key_chooses_the_file_and_no_signing_turns_it_off(
        config_home, monkeypatch, tmp_path):
    rec = Recorded(monkeypatch, tmp_path)
    chosen = tmp_path / "mine.key"
    assert rec.run("--signing-key", str(chosen)) == 0
    assert rec.keys_given() == {str(chosen)} and stat.S_IMODE(os.stat(chosen).st_mode) == 0o600
    rec.console.clear()
    assert rec.run("--no-signing") == 0
    assert rec.keys_given() == {None}
    assert not (config_home / "mavhil").exists()  # nothing made in the config folder
    with pytest.raises(SystemExit):
        _args("--no-signing", "--signing-key", str(chosen))


def test_a_key_file_that_holds_no_key_stops_up_before_any_child(config_home, monkeypatch,
                                                                 tmp_path):
    rec = Recorded(monkeypatch, tmp_path)
    with pytest.raises(up.ConfigError, match="signing key"):
        rec.run("--signing-key", str(tmp_path))  # a folder
    assert rec.argv == {} and rec.console == []


# ------------------------------------------------------------------ the real processes


def packets(data: bytes) -> list:
    """Every packet of a datagram, parsed as a ground station without a key parses it."""
    p = mavlink2.MAVLink(None)
    p.robust_parsing = True
    return [m for m in (p.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]


def signed(m) -> bool:
    return bool(m._header.incompat_flags & SIGNED)


class Rig:
    """The test's sockets around the two children: the vehicle-link relay, the console (with
    the key) and a stock ground station (without). ``pump`` serves them all once."""

    def __init__(self, key: bytes, relay: socket.socket):
        self.key = key
        self.relay = relay  # the plant sends here
        self.to_companion = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.to_companion.bind(("127.0.0.1", 0))
        for s in (relay, self.to_companion):
            s.setblocking(False)
        self.socks: dict[str, socket.socket] = {}
        self.companion_at: dict[str, tuple] = {}  # role -> the companion's sending address
        self.plant_at = None
        self.vehicle_port = 0
        self.vehicle_packets = {"plant": 0, "companion": 0}
        self.unsigned_on_vehicle_link = 0
        self.unsigned_to = {"console": 0, "stock": 0}
        self.console = Codec(255, 190, Signing(key))  # the console's codec: verifies, signs
        self.heard: list = []  # what the console accepted
        self.stock_heard: list = []  # what the stock ground station read (no key)
        self.companion_ts_max = 0
        self._beat = 0.0

    def add(self, role: str, sock: socket.socket) -> None:
        sock.setblocking(False)
        self.socks[role] = sock

    def close(self) -> None:
        for s in [self.relay, self.to_companion, *self.socks.values()]:
            s.close()

    # -------------------------------------------------------------- serving
    def pump(self, timeout: float = 0.05) -> None:
        socks = [self.relay, self.to_companion, *self.socks.values()]
        ready, _, _ = select.select(socks, [], [], timeout)
        for s in ready:
            for _ in range(256):
                try:
                    data, src = s.recvfrom(65536)
                except (BlockingIOError, ConnectionRefusedError):
                    break
                self._datagram(s, data, src)
        if time.monotonic() - self._beat >= 1.0 and "console" in self.companion_at:
            self._beat = time.monotonic()
            self.send_console(self.console.encode(self.console.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)))

    def _datagram(self, s, data: bytes, src) -> None:
        if s is self.relay:
            self.plant_at = src
            self._vehicle_link("plant", data)
            self._send(self.to_companion, data, ("127.0.0.1", self.vehicle_port))
        elif s is self.to_companion:
            self._vehicle_link("companion", data)
            if self.plant_at is not None:
                self._send(self.relay, data, self.plant_at)
        else:
            role = next(r for r, sock in self.socks.items() if sock is s)
            self.companion_at[role] = src
            msgs = packets(data)
            self.unsigned_to[role] += sum(not signed(m) for m in msgs)
            if role == "console":
                self.heard += self.console.decode(data)
                for m in msgs:
                    self.companion_ts_max = max(self.companion_ts_max,
                                                signature_timestamp(m._msgbuf))
            else:
                self.stock_heard += msgs

    def _vehicle_link(self, who: str, data: bytes) -> None:
        msgs = packets(data)
        self.vehicle_packets[who] += len(msgs)
        self.unsigned_on_vehicle_link += sum(not signed(m) for m in msgs)

    @staticmethod
    def _send(sock, data: bytes, dest) -> None:
        try:
            sock.sendto(data, dest)
        except OSError:  # the companion not bound yet: the plant sends again next frame
            pass

    def send_console(self, data: bytes) -> None:
        self._send(self.socks["console"], data, self.companion_at["console"])

    def send_stock(self, data: bytes) -> None:
        self._send(self.socks["stock"], data, self.companion_at["stock"])

    # -------------------------------------------------------------- looking
    def until(self, cond, what: str, timeout_s: float = 30.0) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.pump()
            if cond():
                return
        raise AssertionError(f"not within {timeout_s:g} s: {what}")

    def of(self, kind: str) -> list:
        return [m for m in self.heard if m.get_type() == kind]

    def texts(self) -> list[str]:
        return [m.text for m in self.of("STATUSTEXT")]

    def said(self, words: str) -> bool:
        return any(words in t for t in self.texts())

    def armed(self) -> bool:
        beats = self.of("HEARTBEAT")
        return bool(beats) and bool(beats[-1].base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)

    def named(self, name: str):
        values = [m.value for m in self.of("NAMED_VALUE_INT") if m.name == name]
        return values[-1] if values else None

    def acks(self) -> list:
        return [m.result for m in self.of("COMMAND_ACK") if m.command == ARM_DISARM]

    def next_heartbeat(self) -> None:
        n = len(self.of("HEARTBEAT"))
        self.until(lambda: len(self.of("HEARTBEAT")) > n, "a heartbeat", 5.0)


def arm(codec: Codec, on: bool = True, force: bool = False) -> bytes:
    return codec.encode(codec.mav.command_long_encode(
        1, 1, ARM_DISARM, 0, 1.0 if on else 0.0, float(FORCE_DISARM) if force else 0.0,
        0, 0, 0, 0, 0))


def arm_until_accepted(rig: Rig, codec: Codec, on: bool = True) -> bytes:
    """Send the (signed) command every second until it is ACCEPTED (the estimator may not have
    converged yet); returns the bytes of the last one sent."""
    end = time.monotonic() + 40.0
    while time.monotonic() < end:
        before = len(rig.acks())
        pkt = arm(codec, on)
        rig.send_console(pkt)
        rig.until(lambda: len(rig.acks()) > before, "a COMMAND_ACK", 5.0)
        if rig.acks()[-1] == mavlink2.MAV_RESULT_ACCEPTED:
            rig.until(lambda: rig.armed() == on, "the heartbeat's armed flag", 5.0)
            return pkt
        rig.next_heartbeat()  # and try again
    raise AssertionError(f"{'arm' if on else 'disarm'} not accepted within 40 s: {rig.texts()}")


def mavlink1_arm() -> bytes:
    mav = mavlink1.MAVLink(None, 255, 190)
    return mav.command_long_encode(1, 1, ARM_DISARM, 0, 1.0, 0, 0, 0, 0, 0, 0).pack(mav)


def test_up_children_sign_both_links_and_refuse_what_is_not_the_key(config_home, tmp_path):
    relay = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    relay.bind(("127.0.0.1", 0))
    console = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    console.bind(("127.0.0.1", 0))
    stock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stock.bind(("127.0.0.1", 0))
    args = _args("--vehicle-port", str(free_port()), "--gcs-port",
                 str(console.getsockname()[1]), "--gcs-extra-port", str(stock.getsockname()[1]))
    key_path = up.signing_key(args)  # no flag: the user's key, made now
    assert key_path == config_home / "mavhil" / "signing.key"
    commands = up.child_commands(args, key_path)
    link = commands["sitl"].index("--link") + 1
    commands["sitl"][link] = f"udpout:127.0.0.1:{relay.getsockname()[1]}"  # through the relay
    rig = Rig(load_key_file(key_path, create=False), relay)
    rig.vehicle_port = args.vehicle_port
    rig.add("console", console)
    rig.add("stock", stock)
    children = up.Children(tmp_path)
    try:
        for name, argv in commands.items():
            children.start(name, argv)
        rig.until(lambda: rig.named(SIGNING_VEHICLE) is not None and rig.of("HEARTBEAT")
                  and "stock" in rig.companion_at and rig.vehicle_packets["companion"] > 50,
                  "the stack running", 60.0)

        # both links signed, every packet; the stock ground station reads them all the same
        assert rig.vehicle_packets["plant"] > 50
        assert rig.unsigned_on_vehicle_link == 0
        assert rig.unsigned_to == {"console": 0, "stock": 0}
        assert rig.console.stats.signature_errors == 0 and rig.heard
        assert {"HEARTBEAT", "ATTITUDE"} <= {m.get_type() for m in rig.stock_heard}
        assert rig.named(SIGNING_VEHICLE) == 0 and rig.named(SIGNING_GCS) == 0, rig.texts()

        # an unsigned ARM from the stock ground station: refused, said, counted
        plain = Codec(255, 190)
        rig.send_stock(arm(plain))
        rig.until(lambda: rig.said("gcs2: unsigned COMMAND_LONG refused"), "the refusal said")
        rig.next_heartbeat()
        assert not rig.armed() and rig.acks() == []

        # the console's signed ARM works (so the refusals below are not for another reason)
        captured = arm_until_accepted(rig, rig.console)
        arm_until_accepted(rig, rig.console, on=False)

        # a replay of the captured signed ARM: refused
        rig.send_console(captured)
        rig.until(lambda: rig.said("gcs: replay refused"), "the replay refused")
        rig.next_heartbeat()
        assert not rig.armed()

        # a correctly signed ARM stamped ten years ahead, on the console's own stream
        ahead = Codec(255, 190, Signing(rig.key, wall_clock=lambda: time.time() + TEN_YEARS_S))
        rig.send_console(arm(ahead))
        rig.until(lambda: rig.said("gcs: future timestamp refused"), "the future refused")
        rig.next_heartbeat()
        assert not rig.armed()

        # a MAVLink 1 ARM
        rig.send_stock(mavlink1_arm())
        rig.until(lambda: rig.said("gcs2: MAVLink 1 refused"), "MAVLink 1 refused")
        rig.next_heartbeat()
        assert not rig.armed()

        # the real console is not locked out: its stream, and a fresh link id
        arm_until_accepted(rig, rig.console)
        fresh = Codec(255, 190, Signing(rig.key, link_id=7))
        arm_until_accepted(rig, fresh, on=False)
        now = int((time.time() + 60.0 - SIGNING_EPOCH_UNIX) * 1e5)
        assert 0 < rig.companion_ts_max < now  # the companion's clock was not dragged ahead
        rig.until(lambda: rig.named(SIGNING_GCS) == 3, "sign_gcs counting the 3 refusals")
        assert rig.named(SIGNING_VEHICLE) == 0
        assert rig.unsigned_on_vehicle_link == 0
    finally:
        children.stop()
        rig.close()
    companion = (tmp_path / "companion.log").read_text()
    summary = next(line for line in companion.splitlines()
                   if line.startswith("companion: refused on the links: "))
    for words in ("gcs: replay 1", "future timestamp 1", "gcs2: unsigned COMMAND_LONG 1",
                  "MAVLink 1 1"):
        assert words in summary, companion
    assert "refused on the link: nothing" in (tmp_path / "sitl.log").read_text()
