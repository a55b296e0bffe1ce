"""The console end to end: Textual's run_test pilot against a loopback pymavlink peer.

The peer plays the vehicle (sysid 1, compid 1) on an ephemeral 127.0.0.1 UDP port; the
console's worker sends to it with ``udpout``. Every socket and pty is closed by its test.
"""

from __future__ import annotations

import math
import os
import re
import time

import pytest
from gcs_helpers import ManualClock, Peer, screen_text, until
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from gcs.app import GcsApp, HelpScreen, ParamScreen
from gcs.link_worker import LinkWorker
from mavhil.contract import FORCE_DISARM, MODE_NAMES
from gcs.pilot import PilotBoard, PilotConfig, PilotInput
from gcs.widgets import LinkPanel

SIZE = (120, 40)


@pytest.fixture
def peer():
    p = Peer()
    yield p
    p.close()


def make_app(peer: Peer, clock=time.monotonic, **kw) -> GcsApp:
    worker = LinkWorker(f"udpout:127.0.0.1:{peer.port}", clock=clock, rate_hz=50.0)
    pilot = PilotInput(PilotConfig(step=0.1, max_tilt=0.6, slew_per_s=8.0, release_s=0.15))
    return GcsApp(worker=worker, pilot=pilot, clock=clock, **kw)


def last_mc(peer: Peer):
    mc = peer.of("MANUAL_CONTROL")
    return (mc[-1].x, mc[-1].y, mc[-1].z, mc[-1].r) if mc else None


@pytest.mark.parametrize(
    "keys,expect",
    [
        (("up",), (100, 0)), (("w", "w"), (200, 0)), (("down",), (-100, 0)),
        (("right",), (0, 100)), (("a", "a", "a"), (0, -300)),
        (("up",) * 10, (600, 0)),  # clamped at max_tilt 0.6
    ],
)
async def test_keys_become_manual_control(peer, keys, expect):
    clock = ManualClock()
    app = make_app(peer, clock)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: last_mc(peer) == (0, 0, 0, 0), peer)
        await pilot.press(*keys)
        clock.advance(0.1)  # within release_s: still held; the slew limit reaches the target
        await until(pilot, lambda: last_mc(peer) == (*expect, 0, 0), peer)
        m = peer.of("MANUAL_CONTROL")[-1]
        assert m.target == 1 and m.get_srcSystem() == 255 and m.get_srcComponent() == 190
        # released: springs back to centre
        clock.advance(0.2)
        await until(pilot, lambda: last_mc(peer) == (0, 0, 0, 0), peer)
    hb = peer.of("HEARTBEAT")
    assert hb and hb[0].type == mavutil.mavlink.MAV_TYPE_GCS


async def test_rate_limit_yaw_and_thrust_on_the_wire(peer):
    clock = ManualClock()
    app = make_app(peer, clock)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press(*("right",) * 6)  # target 0.6
        clock.advance(0.05)  # slew 8 /s · 0.05 s = 0.4
        await until(pilot, lambda: last_mc(peer) == (0, 400, 0, 0), peer)
        await pilot.press("right", "e", "r", "r", "pageup")
        clock.advance(0.05)
        await until(pilot, lambda: last_mc(peer) == (0, 600, 150, 200), peer)
        clock.advance(0.3)  # released: tilt and yaw centre, thrust holds
        await until(pilot, lambda: last_mc(peer) == (0, 0, 150, 0), peer)


async def test_the_flight_letters_work_in_capitals_too(peer):
    """Shift or Caps Lock: R/F and WASD as the footer writes them."""
    clock = ManualClock()
    app = make_app(peer, clock)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("D", "D", "R", "R")
        clock.advance(0.05)
        await until(pilot, lambda: last_mc(peer) == (0, 200, 100, 0), peer)


async def test_a_terminal_smaller_than_80_by_24_is_told_so(peer):
    app = make_app(peer, ManualClock())
    told = []
    app.notify = lambda message, **kw: told.append(message)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause()
        assert told == []
        await pilot.resize_terminal(70, 20)
        await pilot.pause()
        assert any("is 70 × 20: the console needs 80 × 24" in m for m in told), told
        await pilot.resize_terminal(72, 20)  # still too small: said once
        await pilot.pause()
        assert len(told) == 1


async def test_mouse_drag_on_pad(peer):
    clock = ManualClock()
    app = make_app(peer, clock)
    async with app.run_test(size=SIZE) as pilot:
        pad = app.screen.query_one("#pad")
        h, w, rx, ry = pad._geometry()
        # drag to the right rim: full right tilt, clamped to 0.6
        gx, gy = pad.gutter.top_left  # border + padding
        await pilot.mouse_down("#pad", offset=(gx + int(2 * rx), gy + int(ry)))
        clock.advance(0.5)
        await until(pilot, lambda: last_mc(peer) is not None and last_mc(peer)[1] == 600, peer)
        assert abs(last_mc(peer)[0]) <= 10
        await pilot.mouse_up("#pad")
        clock.advance(0.5)
        await until(pilot, lambda: last_mc(peer)[:2] == (0, 0), peer)


def estops(peer: Peer) -> list:
    return [m for m in peer.of("COMMAND_LONG")
            if m.command == 400 and m.param1 == 0 and m.param2 == FORCE_DISARM]


@pytest.mark.parametrize("where", ["main", "params", "help"])
async def test_space_is_emergency_stop_everywhere(peer, where):
    app = make_app(peer)
    async with app.run_test(size=SIZE) as pilot:
        if where == "params":
            await pilot.press("p")
            await until(pilot, lambda: isinstance(app.screen, ParamScreen))
        elif where == "help":
            await pilot.press("question_mark")
            await until(pilot, lambda: isinstance(app.screen, HelpScreen))
        await pilot.press("space")
        await until(pilot, lambda: len(estops(peer)) >= 3, peer)  # at once, then repeated
        assert estops(peer)[0].target_system == 1
        peer.ack_estop = True
        await until(pilot, lambda: app.worker.estop_acked, peer)
        n = len(estops(peer))
        await until(pilot, lambda: len(peer.of("HEARTBEAT")) >= 2, peer, loops=400)
        assert len(estops(peer)) <= n + 1  # repetition stopped once acknowledged
        if where != "main":
            assert not isinstance(app.screen, type(None))
        assert "EMERGENCY STOP" in "".join(e.text for e in app.telemetry.log)


async def test_param_screen_lists_and_sets(peer):
    peer.refuse = {"ATT_KD"}
    app = make_app(peer)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("p")
        await until(pilot, lambda: isinstance(app.screen, ParamScreen))
        table = app.screen.query_one("#params")
        await until(pilot, lambda: table.row_count == 3, peer)
        text = screen_text(app)
        assert "ATT_KP" in text and "ALT_KP" in text and "4.5" in text
        # search
        app.screen.query_one("#search").focus()
        await pilot.press(*"att_k")
        await until(pilot, lambda: table.row_count == 2)
        await pilot.press("enter")  # to the table
        await pilot.press("enter")  # edit the first row (ATT_KP)
        edit = app.screen.query_one("#edit")
        await until(pilot, lambda: edit.has_focus)
        assert edit.value == "4.5"
        edit.value = ""
        await pilot.press(*"5.25", "enter")
        await until(pilot, lambda: any(m.param_id == "ATT_KP" for m in peer.of("PARAM_SET")),
                    peer)
        ps = peer.of("PARAM_SET")[-1]
        assert ps.param_value == pytest.approx(5.25) and ps.target_system == 1
        await until(pilot, lambda: "echo 5.25 ✓" in screen_text(app), peer)
        assert app.telemetry.params["ATT_KP"].value == pytest.approx(5.25)
        # a refused value
        await pilot.press("down", "enter")
        await until(pilot, lambda: edit.has_focus)
        edit.value = ""
        await pilot.press(*"9", "enter")
        await until(pilot, lambda: "REFUSED" in screen_text(app), peer)
        assert app.telemetry.params["ATT_KD"].refused


async def test_link_panel_shows_loss_and_rtt_from_a_lossy_peer(peer):
    app = make_app(peer)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: bool(peer.conn.clients), peer)
        mav = peer.conn.mav
        for k in range(150):  # one in three dropped: 33 % loss
            if k % 3 == 2:
                mav.seq = (mav.seq + 1) % 256
            else:
                mav.attitude_send(k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            if k % 10 == 0:
                await pilot.pause(0.005)
                peer.poll()
        panel = app.screen.query_one(LinkPanel)
        await until(pilot, lambda: app.telemetry.rtt_s is not None, peer)
        await until(pilot, lambda: "loss 3" in screen_text(app) and "RTT —" not in
                    screen_text(app), peer)
        loss = float(re.search(r"loss (\d+\.\d) %", screen_text(app)).group(1))
        assert 28.0 <= loss <= 36.0
        assert re.search(r"RTT \d+\.\d ms", screen_text(app))
        assert panel.has_class("red")


async def test_link_lost_after_one_second_of_silence(peer):
    clock = ManualClock()
    app = make_app(peer, clock)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: bool(peer.conn.clients), peer)
        peer.conn.mav.heartbeat_send(2, 12, 0, 1, 4)
        await until(pilot, lambda: app.telemetry.received >= 1, peer)
        # served meanwhile: a TIMESYNC answered late on a busy host reads as RTT > 0.15 s (amber)
        await until(pilot, lambda: "GCS OK" in screen_text(app), peer)
        clock.advance(0.9)
        await until(pilot, lambda: "GCS AMBER" in screen_text(app))
        assert "LINK LOST" not in screen_text(app)
        clock.advance(0.2)
        await until(pilot, lambda: "LINK LOST" in screen_text(app))
        assert app.screen.query_one(LinkPanel).has_class("red")


async def test_pilot_board_over_a_pty_points_the_command_east(peer):
    master, slave = os.openpty()
    path = os.ttyname(slave)

    class _Out:
        def write(self, buf):
            os.write(master, buf)

    board_tx = mavlink.MAVLink(_Out(), srcSystem=1, srcComponent=1)
    worker = LinkWorker(f"udpout:127.0.0.1:{peer.port}", pilot_board=f"{path},57600",
                        rate_hz=50.0)
    board = PilotBoard(full_scale_deg=30.0, timeout_s=0.5)
    app = GcsApp(worker=worker, pilot=PilotInput(PilotConfig(max_tilt=1.0)), board=board)
    expect_y = round(1000 * math.sin(math.radians(10)) / math.sin(math.radians(30)))
    try:
        async with app.run_test(size=SIZE) as pilot:
            def tilted() -> bool:
                # facing east, nose down 10°: tilted 10° towards the east
                board_tx.attitude_send(0, 0.0, math.radians(-10), math.radians(90), 0, 0, 0)
                mc = last_mc(peer)
                return mc is not None and abs(mc[1] - expect_y) <= 2 and abs(mc[0]) <= 2

            await until(pilot, tilted, peer, loops=500)
            # the stream stops: the command centres and the console warns
            await until(pilot, lambda: last_mc(peer)[:2] == (0, 0), peer, loops=300)
            await until(pilot, lambda: "BOARD LOST" in screen_text(app))
    finally:
        os.close(master)
        os.close(slave)


def _scripted(clock):
    """An app with no link: the test feeds the model and calls tick() itself."""
    from gcs_helpers import Feed

    from gcs.telemetry import TelemetryModel

    tm = TelemetryModel()
    app = GcsApp(telemetry=tm, clock=clock, refresh_hz=1.0)  # its own timer stays out of the way
    return app, tm, Feed()


@pytest.mark.parametrize("mode,name,armed", [(n, name, True) for n, name in MODE_NAMES.items()]
                         + [(0, "ATTITUDE", False)])  # disarmed: the mode arming will enter
async def test_banner_follows_the_companions_mode(mode, name, armed):
    clock = ManualClock()
    app, tm, feed = _scripted(clock)
    async with app.run_test(size=SIZE) as pilot:
        tm.update(feed.make("heartbeat", 2, 12, 1, 2 if mode != 2 else 0, 4), clock())
        app.tick()
        await pilot.pause()
        tm.update(feed.make("heartbeat", 2, 12, 1 | (128 if armed else 0), mode, 4), clock())
        app.tick()
        await pilot.pause()
        banner = app.screen.query_one("#state")
        text = screen_text(app)
        assert name in text and ("D I S A R M E D" in text) != armed
        assert banner.has_class("armed") == armed


async def test_only_changed_rows_are_repainted():
    clock = ManualClock()
    app, tm, feed = _scripted(clock)
    async with app.run_test(size=SIZE) as pilot:
        tm.update(feed.make("local_position_ned", 0, 0, 0, -1.0, 0, 0, 0), clock())
        for _ in range(30):  # every panel has had its turn
            app.tick()
        await pilot.pause()
        attitude = app.screen.query_one("#attitude")
        before, total = attitude.repainted, app.rows_repainted
        for _ in range(30):  # nothing changed: nothing is repainted
            app.tick()
        assert app.rows_repainted == total
        tm.update(feed.make("local_position_ned", 0, 0, 0, -1.5, 0, 0, 0), clock())
        app.tick()
        # the altitude figure changed: one row of the attitude panel, not the horizon
        assert attitude.repainted - before == 1
        await pilot.pause()
        assert "ALT     1.50 m" in screen_text(app)


async def test_signed_link_and_tlog(tmp_path):
    from mavhil.link import Signing, open_link

    key = tmp_path / "key"
    signing = Signing.from_key_file(key)  # creates it, as the companion does
    tlog = tmp_path / "gcs.tlog"
    vehicle = open_link("udpin:127.0.0.1:0", source_system=1, source_component=1,
                        signing=Signing.from_key_file(key, create=False), timesync_period_s=None)
    try:
        worker = LinkWorker(f"udpout:127.0.0.1:{vehicle.local_address[1]}", signing=str(key),
                            tlog=str(tlog))
        assert worker.signing.key == signing.key
        app = GcsApp(worker=worker)
        got: list = []

        def serve() -> bool:
            for m in vehicle.recv(0.0):
                got.append(m)
                if m._type == "HEARTBEAT":
                    vehicle.mav.heartbeat_send(2, 12, 1, 0, 4)  # custom 0: ATTITUDE
            return any(m._type == "MANUAL_CONTROL" for m in got) and \
                "signed" in screen_text(app) and "unsigned" not in screen_text(app)

        async with app.run_test(size=SIZE) as pilot:
            await until(pilot, serve, loops=400)
            assert all(getattr(m, "_signed", False) for m in got)
            assert vehicle.stats.signature_errors == 0
            assert app.telemetry.mode == "ATTITUDE"
    finally:
        vehicle.close()
    assert tlog.stat().st_size > 0


async def test_link_panel_shows_each_links_signing():
    from gcs.telemetry import LinkReport, TelemetryModel
    from gcs_helpers import Feed

    clock = ManualClock(10.0)
    tm = TelemetryModel()
    f = Feed()
    tm.update(f.make("heartbeat", 2, 12, 0, 1, 4), 10.0)
    tm.update(f.make("named_value_int", 0, b"sign_veh", 0), 10.0)
    tm.update(f.make("named_value_int", 0, b"sign_gcs", 2), 10.0)
    tm.update_link(LinkReport(signature_errors=1), 10.0)
    app = GcsApp(telemetry=tm, clock=clock)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        text = screen_text(app)
        assert "signing rejected 3" in text and "vehicle link signed" in text, text
