"""The console in a pilot's hands (issue 15): the emergency stop from everywhere, a parameter
editor to trust, a throttle a pilot understands, the readouts, the mode picker, text from
outside shown as text, bad values that do not kill it. Textual's run_test pilot against a
loopback peer playing the vehicle (gcs_helpers.Peer)."""

from __future__ import annotations

import math
import time

import pytest
from gcs_helpers import ManualClock, Peer, screen_text, until
from textual import events
from textual.widgets import DataTable, Input, OptionList

from gcs.app import ConfirmArm, FlightScreen, GcsApp, HelpScreen, ModePicker, ParamScreen
from gcs.link_worker import LinkWorker
from gcs.param_screen import FilePrompt
from gcs.params import ParamMeta, read_params
from gcs.pilot import PilotConfig, PilotInput
from mavhil.contract import CUSTOM_MODE, FORCE_DISARM, Mode
from mavhil.geometry import euler_to_quat

SIZE = (120, 40)
ALT_HOLD, ATTITUDE = CUSTOM_MODE[Mode.ALT_HOLD], CUSTOM_MODE[Mode.ATTITUDE]


@pytest.fixture
def peer():
    p = Peer()
    yield p
    p.close()


def make_app(peer: Peer, clock=time.monotonic, **kw) -> GcsApp:
    worker = LinkWorker(f"udpout:127.0.0.1:{peer.port}", clock=clock, rate_hz=50.0)
    pilot = PilotInput(PilotConfig(step=0.1, max_tilt=0.6, slew_per_s=8.0, release_s=0.15))
    return GcsApp(worker=worker, pilot=pilot, clock=clock, **kw)


def estops(peer: Peer) -> list:
    return [m for m in peer.of("COMMAND_LONG")
            if m.command == 400 and m.param1 == 0 and m.param2 == FORCE_DISARM]


def last_mc(peer: Peer):
    mc = peer.of("MANUAL_CONTROL")
    return (mc[-1].x, mc[-1].y, mc[-1].z, mc[-1].r) if mc else None


async def open_params(pilot, app, peer) -> DataTable:
    await pilot.press("p")
    await until(pilot, lambda: isinstance(app.screen, ParamScreen))
    table = app.screen.query_one(DataTable)
    await until(pilot, lambda: table.row_count == len(peer.params), peer)
    return table


async def edit_first(pilot, app, name: str) -> Input:
    """Select ``name`` in the table and press enter: the edit field takes the focus."""
    table = app.screen.query_one(DataTable)
    table.move_cursor(row=table.get_row_index(name))
    await pilot.press("enter")
    edit = app.screen.query_one("#edit", Input)
    await until(pilot, lambda: edit.has_focus)
    return edit


# ------------------------------------------------------------------ the emergency stop
PLACES = ["main", "params table", "params search", "params edit", "help", "arm confirm",
          "mode picker", "file prompt"]


async def go_to(place: str, pilot, app, peer) -> None:
    if place.startswith("params") or place == "file prompt":
        await open_params(pilot, app, peer)
    if place == "params search":
        await pilot.press("slash")
        await until(pilot, lambda: app.screen.query_one("#search").has_focus)
        await pilot.press(*"att")
    elif place == "params edit":
        edit = await edit_first(pilot, app, "ATT_KP")
        await pilot.press("4")
        assert edit.value == "4"
    elif place == "help":
        await pilot.press("question_mark")
        await until(pilot, lambda: isinstance(app.screen, HelpScreen))
    elif place == "arm confirm":
        await pilot.press("ctrl+a")
        await until(pilot, lambda: isinstance(app.screen, ConfirmArm))
    elif place == "mode picker":
        await pilot.press("m")
        await until(pilot, lambda: isinstance(app.screen, ModePicker))
    elif place == "file prompt":
        await pilot.press("ctrl+s")
        await until(pilot, lambda: isinstance(app.screen, FilePrompt))


@pytest.mark.parametrize("place", PLACES)
async def test_space_is_the_emergency_stop_from_everywhere(peer, place):
    """Any screen, any focused widget (a text field too), any modal: SPACE force-disarms at
    once, repeated until acknowledged; the field keeps its text (no space typed, nothing
    erased)."""
    app = make_app(peer)
    async with app.run_test(size=SIZE) as pilot:
        await go_to(place, pilot, app, peer)
        focused = app.screen.focused
        before = focused.value if isinstance(focused, Input) else None
        await pilot.press("space")
        await until(pilot, lambda: len(estops(peer)) >= 3, peer)  # at once, then repeated
        assert estops(peer)[0].target_system == 1
        if before is not None:
            assert focused.value == before  # not erased, no space typed
        peer.ack_estop = True
        await until(pilot, lambda: app.worker.estop_acked, peer)
        assert not peer.of("COMMAND_LONG") or all(m.param1 == 0 for m in peer.of("COMMAND_LONG")
                                                   if m.command == 400)  # never an arm
        assert "EMERGENCY STOP" in "".join(e.text for e in app.telemetry.log)


# ------------------------------------------------------------------ the parameter editor
async def test_the_parameter_screen_opens_and_closes_any_number_of_times(peer):
    app = make_app(peer)
    async with app.run_test(size=SIZE) as pilot:
        for _ in range(5):
            table = await open_params(pilot, app, peer)
            assert "ATT_KP" in screen_text(app)
            await pilot.press("escape")
            await until(pilot, lambda: not isinstance(app.screen, ParamScreen))
            assert table.row_count == 3
        assert app.return_code is None and app.draw_errors == 0


async def test_parameters_load_by_themselves_with_progress_and_retries(peer):
    """The vehicle does not answer the first two lists (not up yet), then loses one value:
    the console asks again until it has them all, and says how far it is."""
    peer.ignore_lists = 2
    peer.skip = {1}
    clock = ManualClock()
    app = make_app(peer, clock)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("p")
        await until(pilot, lambda: isinstance(app.screen, ParamScreen))
        await until(pilot, lambda: "waiting for the vehicle" in screen_text(app), peer)
        for _ in range(2):  # two unanswered lists, 2 s apart
            clock.advance(2.1)
            await until(pilot, lambda: len(peer.of("PARAM_REQUEST_LIST")) >= 2, peer)
        await until(pilot, lambda: "loading parameters: 2 of 3" in screen_text(app), peer)
        clock.advance(2.1)  # the list stalls: the missing one read by index
        await until(pilot, lambda: "3 parameters" in screen_text(app), peer)
        assert [m.param_index for m in peer.of("PARAM_REQUEST_READ")] == [1]
        assert len(peer.of("PARAM_REQUEST_LIST")) == 3


@pytest.mark.parametrize("size", [(80, 24), SIZE], ids=lambda s: f"{s[0]}x{s[1]}")
async def test_a_pasted_value_arrives_whole(peer, size):
    """The value arrives whole and its echo shows beside it, at 80 × 24 too (with every
    metadata column filled)."""
    meta = {"ATT_KD": ParamMeta(unit="rad/s", lo=-1000.0, hi=1000.0, default=0.125)}
    app = make_app(peer, param_meta=meta)
    async with app.run_test(size=size) as pilot:
        await open_params(pilot, app, peer)
        edit = await edit_first(pilot, app, "ATT_KD")
        assert edit.value == "0.2"
        edit.post_message(events.Paste("0.58\n"))  # the clipboard's line, selected text replaced
        await until(pilot, lambda: edit.value == "0.58")
        await pilot.press("enter")
        await until(pilot, lambda: any(m.param_id == "ATT_KD" for m in peer.of("PARAM_SET")),
                    peer)
        assert peer.of("PARAM_SET")[-1].param_value == pytest.approx(0.58)
        await until(pilot, lambda: "echo 0.58 ✓" in screen_text(app), peer)


@pytest.mark.parametrize("typed,why", [("0.", None), ("abc", "not a number"),
                                       ("1e3", "outside 0…10"), ("nan", "not a finite"),
                                       ("-1", "outside 0…10")])
async def test_a_value_that_fails_the_check_is_never_sent(peer, typed, why):
    meta = {"ATT_KP": ParamMeta(unit="1/s", lo=0.0, hi=10.0, default=4.5)}
    app = make_app(peer, param_meta=meta)
    async with app.run_test(size=SIZE) as pilot:
        await open_params(pilot, app, peer)
        edit = await edit_first(pilot, app, "ATT_KP")
        edit.value = typed
        await pilot.press("enter")
        for _ in range(20):
            peer.poll()
            await pilot.pause(0.01)
        sets = peer.of("PARAM_SET")
        if why is None:  # "0." is 0, in range: sent as what was typed
            assert [m.param_value for m in sets] == [0.0]
        else:
            assert sets == []
            assert why in screen_text(app)


async def test_units_ranges_defaults_and_the_modified_marker(peer):
    meta = {"ATT_KP": ParamMeta(unit="1/s", lo=0.0, hi=10.0, default=4.5),
            "ATT_KD": ParamMeta(unit="s", lo=0.0, hi=2.0, default=0.1),
            "ALT_KP": ParamMeta(unit="1/s", lo=0.0126362, hi=5.2631, default=1.0)}
    app = make_app(peer, param_meta=meta)
    async with app.run_test(size=SIZE) as pilot:
        await open_params(pilot, app, peer)
        rows = {line.split()[0]: line for line in screen_text(app).splitlines()
                if line.strip().startswith("ATT_")}
        assert "1/s" in rows["ATT_KP"] and "0…10" in rows["ATT_KP"] and "●" not in rows["ATT_KP"]
        assert "0…2" in rows["ATT_KD"] and "●" in rows["ATT_KD"]  # 0.2, default 0.1
        assert "1 changed from default" in screen_text(app)
        rows = {line.split()[0]: line for line in screen_text(app).splitlines()
                if line.strip().startswith("ALT_")}
        assert "0.0126…5.26" in rows["ALT_KP"]  # whole in its column (6 digits were cut off)


async def test_save_and_load_a_parameter_file(peer, tmp_path):
    path = tmp_path / "set.toml"
    app = make_app(peer, param_file=path)
    async with app.run_test(size=SIZE) as pilot:
        await open_params(pilot, app, peer)
        await pilot.press("ctrl+s")
        await until(pilot, lambda: isinstance(app.screen, FilePrompt))
        await pilot.press("enter")
        await until(pilot, lambda: path.exists())
        assert read_params(path) == pytest.approx({"ATT_KP": 4.5, "ATT_KD": 0.2, "ALT_KP": 1.0})
        path.write_text("ATT_KP = 5.0\nATT_KD = 0.2\nNOPE = 1.0\n")
        await pilot.press("ctrl+o")
        await until(pilot, lambda: isinstance(app.screen, FilePrompt))
        await pilot.press("enter")
        await until(pilot, lambda: any(m.param_id == "ATT_KP" for m in peer.of("PARAM_SET")),
                    peer)
        await until(pilot, lambda: app.telemetry.params["ATT_KP"].value == 5.0, peer)
        assert [m.param_id for m in peer.of("PARAM_SET")] == ["ATT_KP"]  # changed, known only


# ------------------------------------------------------------------ the throttle
async def test_climb_stick_detent_and_throttle_hand_over_on_the_wire(peer):
    clock = ManualClock()
    app = make_app(peer, clock)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: bool(peer.conn.clients), peer)
        peer.heartbeat(True, ALT_HOLD)
        mav = peer.conn.mav
        for z in (0.0, -1.0, -2.0):  # airborne at 2 m
            mav.local_position_ned_send(0, 0, 0, z, 0, 0, 0)
        mav.attitude_target_send(0, 0, [1, 0, 0, 0], 0, 0, 0, 0.52)
        await until(pilot, lambda: last_mc(peer) is not None and last_mc(peer)[2] == 500, peer)
        assert "hold alt" in screen_text(app) and "◂" in screen_text(app)
        await pilot.press("r", "r")
        await until(pilot, lambda: last_mc(peer)[2] == 700, peer)
        assert "climb +0.6 m/s" in screen_text(app)
        clock.advance(0.2)  # released: back on the detent
        await until(pilot, lambda: last_mc(peer)[2] == 500, peer)
        app.request_mode(ATTITUDE)  # taken over in the air at the thrust flown now
        await until(pilot, lambda: last_mc(peer)[2] == 520, peer)
        peer.heartbeat(True, ATTITUDE)
        clock.advance(5.0)
        await until(pilot, lambda: "thrust 52 %" in screen_text(app), peer)
        assert last_mc(peer)[2] == 520  # a throttle stays
        assert any(m.command == 176 and m.param2 == ATTITUDE for m in peer.of("COMMAND_LONG"))


# ------------------------------------------------------------------ the mode picker
async def test_mode_picker_starts_on_the_current_mode_and_numbers_choose(peer):
    app = make_app(peer)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: bool(peer.conn.clients), peer)
        peer.heartbeat(False, ALT_HOLD)
        await until(pilot, lambda: app.telemetry.mode == "ALT_HOLD", peer)
        await pilot.press("m")
        await until(pilot, lambda: isinstance(app.screen, ModePicker))
        picker = app.screen.query_one(OptionList)
        modes = list(app.telemetry.mode_names)
        assert picker.highlighted == modes.index(ALT_HOLD)
        await pilot.press("1")  # the first: ATTITUDE
        await until(pilot, lambda: not isinstance(app.screen, ModePicker))
        await until(pilot, lambda: any(m.command == 176 for m in peer.of("COMMAND_LONG")), peer)
        assert [m.param2 for m in peer.of("COMMAND_LONG") if m.command == 176] == [modes[0]]


# ------------------------------------------------------------------ what comes from outside
async def test_statustext_is_shown_as_text_never_as_control_sequences_or_markup(peer):
    app = make_app(peer)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: bool(peer.conn.clients), peer)
        peer.conn.mav.statustext_send(4, b"\x1b]0;PWNED\x07")
        peer.conn.mav.statustext_send(4, b"[b]x[/b] [red]y")
        await until(pilot, lambda: "[b]x[/b] [red]y" in screen_text(app), peer)
        text = screen_text(app)
        assert "␛]0;PWNED␇" in text
        assert "\x1b" not in text and "\x07" not in text


@pytest.mark.parametrize("bad", [math.nan, math.inf])
async def test_nan_and_inf_in_drawn_messages_do_not_kill_the_console(peer, bad):
    app = make_app(peer)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: bool(peer.conn.clients), peer)
        mav = peer.conn.mav
        mav.attitude_send(0, 0.1, 0.0, 0.0, 0, 0, 0)
        mav.local_position_ned_send(0, 0, 0, -1.5, 0, 0, 0)
        await until(pilot, lambda: "ALT     1.50 m" in screen_text(app), peer)
        for _ in range(5):
            mav.attitude_send(0, bad, bad, bad, bad, bad, bad)
            mav.attitude_quaternion_send(0, bad, 0, 0, 0, 0, 0, 0)
            mav.attitude_target_send(0, 0, [bad, 0, 0, 0], 0, 0, 0, bad)
            mav.local_position_ned_send(0, bad, bad, bad, bad, bad, bad)
            mav.position_target_local_ned_send(0, 1, 0, 0, 0, bad, 0, 0, 0, 0, 0, 0, 0, 0)
        expect = 20 if math.isnan(bad) else 25  # NaN is "unknown" in a position target
        await until(pilot, lambda: app.telemetry.refused == expect, peer)
        await until(pilot, lambda: f"{expect} refused" in screen_text(app), peer)
        assert "ALT     1.50 m" in screen_text(app)  # the last good value kept
        assert app.return_code is None and app.draw_errors == 0


# ------------------------------------------------------------------ the banner
async def test_after_a_reconnect_the_banner_says_what_happened(peer):
    clock = ManualClock()
    app = make_app(peer, clock)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: bool(peer.conn.clients), peer)
        peer.heartbeat(True, ALT_HOLD)
        await until(pilot, lambda: app.telemetry.armed, peer)
        clock.advance(14.0)  # the link was down; the vehicle landed and disarmed meanwhile
        peer.heartbeat(False, ALT_HOLD)
        await until(pilot, lambda: not app.telemetry.armed, peer)
        await until(pilot, lambda: "disarmed while the link was" in screen_text(app))
        assert "no messages" not in screen_text(app)


async def test_the_emergency_stop_banner_goes_when_the_vehicle_arms_again(peer):
    """A take-off arms by itself (no ctrl+a): the banner said EMERGENCY STOP all through the
    next flight."""
    app = make_app(peer)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: bool(peer.conn.clients), peer)
        peer.heartbeat(True, ALT_HOLD)
        await until(pilot, lambda: app.telemetry.armed, peer)
        banner = app.screen.query_one("#state")
        await pilot.press("space")
        peer.heartbeat(False, ALT_HOLD)
        await until(pilot, lambda: not app.telemetry.armed, peer)
        assert "EMERGENCY STOP" in str(banner.render())
        await pilot.press("t")  # the take-off arms
        peer.heartbeat(True, ALT_HOLD)
        await until(pilot, lambda: app.telemetry.armed, peer)
        await until(pilot, lambda: "EMERGENCY STOP" not in str(banner.render()), loops=100)


async def test_a_crash_is_shown(peer):
    app = make_app(peer)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: bool(peer.conn.clients), peer)
        mav = peer.conn.mav
        for z, vz in ((0, 0), (-3.0, 0), (-1.0, 5.2), (0.0, 0.0)):
            mav.local_position_ned_send(0, 0, 0, z, 0, 0, vz)
        peer.heartbeat(False, ALT_HOLD)
        await until(pilot, lambda: "CRASH: touchdown at 5.2 m/s" in screen_text(app), peer)


def test_an_error_that_ends_the_console_is_a_failure(monkeypatch):
    """run_gcs raises ConsoleError (mavhil gcs and up exit non-zero) when the app ended on an
    error; here a worker whose inbox fails."""
    import asyncio

    class Broken:
        def start(self):
            pass

        def stop(self):
            pass

        def drain(self):
            raise RuntimeError("inbox broken")

    app = GcsApp(worker=Broken())

    async def run() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause(0.3)

    with pytest.raises(RuntimeError, match="inbox broken"):
        asyncio.run(run())
    assert app.return_code == 1

    from gcs import app as app_module
    from gcs import cli

    def crashed(self, *a, **kw):
        self._return_code = 1

    monkeypatch.setattr(app_module.GcsApp, "run", crashed)
    monkeypatch.setattr("gcs.link_worker.LinkWorker.start", lambda self: None)
    args = type("A", (), {"connect": "udpout:127.0.0.1:9", "signing_key": None, "tlog": None,
                          "pilot_board": None, "print_cpu": False, "param_meta": None})()
    assert cli.run(args) == 1


# ------------------------------------------------------------------ keys that come in bursts
def burst(app, *keys: str) -> None:
    """Keys queued at once, as a terminal delivers a fast typist's or a script's (a key name,
    or a character: "a", ".", "_")."""
    from textual.keys import _character_to_key

    for key in keys:
        char = key if len(key) == 1 else {"slash": "/", "full_stop": "."}.get(key)
        name = _character_to_key(key) if len(key) == 1 and not key.isalnum() else key
        app.post_message(events.Key(name, char))


@pytest.mark.parametrize("place,keys", [
    ("params table", ("escape", "escape", "escape")),
    ("help", ("escape", "escape")),
    ("mode picker", ("escape", "escape")),
    ("arm confirm", ("n", "n")),
    ("file prompt", ("escape", "escape", "escape")),
])
async def test_a_burst_of_closing_keys_never_closes_the_flight_screen(peer, place, keys):
    """Two quick escapes closed the parameter screen and then tried to close the flight
    screen under it: the console died (ScreenStackError)."""
    app = make_app(peer)
    async with app.run_test(size=SIZE) as pilot:
        await go_to(place, pilot, app, peer)
        burst(app, *keys)
        for _ in range(20):
            await pilot.pause(0.01)
        assert app.is_running and app.return_code is None
        assert isinstance(app.screen, (FlightScreen, ParamScreen))
        assert len(app.screen_stack) >= 1


@pytest.mark.parametrize("place,keys,sent", [
    ("arm confirm", ("y", "p"), "arm"),
    ("mode picker", ("2", "p"), "mode"),
    ("help", ("escape", "p"), None),
])
async def test_the_key_after_the_one_that_closes_a_modal_goes_to_the_screen_under_it(
        peer, place, keys, sent):
    """"y" then "p" typed quickly: the "p" reached the closing confirmation and was lost (the
    parameter screen never opened)."""
    app = make_app(peer)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: bool(peer.conn.clients), peer)
        peer.heartbeat(False, ALT_HOLD)
        await until(pilot, lambda: app.telemetry.have_heartbeat, peer)
        await go_to(place, pilot, app, peer)
        burst(app, *keys)
        await until(pilot, lambda: isinstance(app.screen, ParamScreen), peer)
        if sent == "arm":
            await until(pilot, lambda: any(m.command == 400 and m.param1 == 1
                                           for m in peer.of("COMMAND_LONG")), peer)
        elif sent == "mode":
            await until(pilot, lambda: bool(peer.of("SET_MODE") or [
                m for m in peer.of("COMMAND_LONG") if m.command == 176]), peer)

