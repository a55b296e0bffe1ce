"""The pilot console: ``GcsApp`` (Textual) and ``run_gcs`` for the CLI.

The app holds the models (``TelemetryModel``, ``PilotInput``, optional ``PilotBoard``), the
parameter metadata and ``ParamSync`` (gcs/params.py) and the ``LinkWorker``; a refresh timer
(``refresh_hz``, 20 Hz) drains the worker's inbox into the models, follows the vehicle's state
with the pilot's z axis (gcs/pilot.py: a throttle in ATTITUDE, a spring-centred climb stick
otherwise), asks for parameters still missing, steps the pilot input, hands the MANUAL_CONTROL
command to the worker, and redraws only the widgets whose data changed. Widgets never see
pymavlink; what the user does comes up as key bindings and messages to the app, which asks the
worker.

**The emergency stop** is SPACE, taken in ``on_event`` before any screen, modal or focused
widget sees the key (a priority binding is not enough: an Input consumes printable keys
before bindings), so it works from every screen, with a text field focused and over a modal.
No field of the console takes a space.

**Layouts.** The flight screen is composed for the terminal's size (``layout_for``): ``full``
from 118 × 32 up (attitude, tilt pad, banner and motors above; plots, link and messages
below), ``compact`` below that, down to 80 × 24 and less (attitude beside the banner and the
link; tilt pad, motors and messages below; no plots). Either way the banner, attitude,
altitude, battery, link state and the E-STOP key stay on screen; it is recomposed when a
resize crosses the boundary.

**Failures.** A widget that fails to draw is counted (``draw_errors``) and said once in the
message log; the link, the pilot's commands and the emergency stop keep going. An error that
ends the app makes ``run_gcs`` raise ``ConsoleError`` (a non-zero exit status).
"""

from __future__ import annotations

import asyncio
import sys
import time
from pathlib import Path
from typing import Any, Callable, Mapping

from rich.text import Text
from textual import events, on
from textual.app import App, ComposeResult
from textual.await_complete import AwaitComplete
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import OptionList, Static
from textual.widgets.option_list import Option

from gcs.param_screen import Modal, ParamScreen, same
from gcs.params import ParamMeta, ParamSync, check_value
from gcs.pilot import KEY_AXES, THRUST_MODES, PilotBoard, PilotConfig, PilotInput
from gcs.telemetry import TelemetryModel
from gcs.widgets import (AttitudePanel, KeyBar, LinkPanel, MessageLog, MotorBars, PlotPanel,
                         StateBanner, TiltPad)

__all__ = ["GcsApp", "FlightScreen", "ParamScreen", "HelpScreen", "ModePicker", "run_gcs",
           "ConsoleError", "layout_for", "ESTOP_KEY", "MIN_SIZE"]

ESTOP_KEY = "space"
MIN_SIZE = (80, 24)  # the smallest terminal every essential fits in (README)
FULL_SIZE = (118, 32)  # from here up: the full layout
MODE_CONFIRM_S = 1.5  # s, a requested mode counts until a heartbeat shows it, at most this
CLIMB_RATE_PARAM = "FLT_CLB_RATE_MAX"  # m/s at full climb stick (companion/flight.py)

HELP = """\
[b]Pilot console — keys[/b]

  [b reverse] SPACE [/]  EMERGENCY STOP — force disarm, from every screen and field,
           repeated until the vehicle acknowledges it

  arrows / W A S D   tilt (each press adds tilt; springs back when released)
  mouse drag on pad  tilt directly
  Q / E              yaw left / right (springs back)
  R / F, PgUp/PgDn   z: in ATTITUDE a throttle (stays where you leave it);
                     in the other modes a climb stick that springs back
                     to the hold detent ◂ (let go: hold altitude)
  ctrl+a             arm (confirm with y)        ctrl+d  disarm
  t / l              take off / land
  m                  mode picker (1–6 choose)    p  parameters
  ?                  this help                   ctrl+q  quit

The sticks panel says what z asks for: "thrust 52 %", "climb +0.6 m/s", "hold alt".
Smallest terminal: 80 × 24.  Press escape or ? to close.
"""

FLIGHT_KEYS = (("^a", "arm"), ("t", "take-off"), ("l", "land"), ("m", "mode"),
               ("p", "params"), ("R/F", "z"), ("WASD", "tilt"), ("?", "help"),
               ("^q", "quit"))


class ConsoleError(RuntimeError):
    """The console stopped on an error (its traceback was shown)."""


def layout_for(width: int, height: int) -> str:
    """``"full"`` or ``"compact"`` for a terminal of this size (module docstring)."""
    return "full" if width >= FULL_SIZE[0] and height >= FULL_SIZE[1] else "compact"


class FlightScreen(Screen):
    """The main screen: attitude, tilt pad, banner, motors, link, plots, log, in the layout
    for the terminal's size. Flight keys live here so they do not fire on the parameter
    screen."""

    # each letter in either case: the help and the footer write them as capitals, and a
    # pilot with Caps Lock on (or Shift held) still flies
    BINDINGS = [
        Binding("w,W,up", "pilot('w')", "Tilt", key_display="WASD"),
        Binding("s,S,down", "pilot('s')", show=False),
        Binding("a,A,left", "pilot('a')", show=False),
        Binding("d,D,right", "pilot('d')", show=False),
        Binding("q,Q", "pilot('q')", "Yaw", key_display="Q/E"),
        Binding("e,E", "pilot('e')", show=False),
        Binding("r,R,pageup", "pilot('r')", "Thrust", key_display="R/F"),
        Binding("f,F,pagedown", "pilot('f')", show=False),
        Binding("ctrl+a", "app.arm", "Arm"),
        Binding("ctrl+d", "app.disarm", "Disarm"),
        Binding("t,T", "app.takeoff", "Take off"),
        Binding("l,L", "app.land", "Land"),
        Binding("m,M", "app.mode", "Mode"),
        Binding("p,P", "app.params", "Params"),
    ]

    TITLES = {"attitude": "attitude", "pad": "sticks", "motors": "motors", "plots": "plots",
              "link": "links", "log": "messages"}

    pad: TiltPad | None = None

    def __init__(self):
        super().__init__()
        self.layout_name = ""
        self.drawn: list = []
        self.too_small = False

    def compose(self) -> ComposeResult:
        app: GcsApp = self.app  # type: ignore[assignment]
        self.layout_name = layout_for(*app.size)
        self.set_class(self.layout_name == "compact", "-compact")
        t, clock = app.telemetry, app.clock
        if self.layout_name == "full":
            with Horizontal(id="top"):
                yield AttitudePanel(t, clock, id="attitude")
                yield TiltPad(app.pilot, id="pad")
                with Vertical(id="right"):
                    yield StateBanner(t, id="state")
                    yield MotorBars(t, id="motors")
            with Horizontal(id="bottom"):
                yield PlotPanel(t, id="plots")
                yield LinkPanel(t, clock, id="link")
                yield MessageLog(t, id="log")
        else:
            with Horizontal(id="top"):
                yield AttitudePanel(t, clock, id="attitude")
                with Vertical(id="right"):
                    yield StateBanner(t, id="state")
                    yield LinkPanel(t, clock, id="link")
            with Horizontal(id="bottom"):
                yield TiltPad(app.pilot, id="pad")
                with Vertical(id="right2"):
                    yield MotorBars(t, id="motors")
                    yield MessageLog(t, id="log")
        yield KeyBar(FLIGHT_KEYS, id="keys")

    def on_mount(self) -> None:
        self._collect()
        self._say_if_too_small()

    def _say_if_too_small(self) -> None:
        """Below 80 × 24 the panels overlap: say so once each time the terminal gets there."""
        w, h = self.app.size
        small = w < MIN_SIZE[0] or h < MIN_SIZE[1]
        if small and not self.too_small:
            self.app.notify(f"The terminal is {w} × {h}: the console needs {MIN_SIZE[0]} × "
                            f"{MIN_SIZE[1]}, and its panels overlap below that.",
                            severity="warning", timeout=8)
        self.too_small = small

    def _collect(self) -> None:
        """The widgets the tick draws, after each compose."""
        self.drawn = list(self.query("AttitudePanel, StateBanner, MotorBars, PlotPanel, "
                                     "LinkPanel, MessageLog").results())
        self.banner = self.query_one(StateBanner)
        self.pad = self.query_one(TiltPad)
        for wid, title in self.TITLES.items():
            for w in self.query("#" + wid):
                w.border_title = title

    async def on_resize(self, event: events.Resize) -> None:
        self._say_if_too_small()
        if layout_for(*self.app.size) != self.layout_name:
            estop = self.banner.estop if self.pad is not None else False
            self.pad = None  # the tick draws nothing until the new layout is up
            await self.recompose()
            self._collect()
            self.banner.estop = estop

    def action_pilot(self, key: str) -> None:
        app: GcsApp = self.app  # type: ignore[assignment]
        app.pilot.press(key, app.clock())

    @on(TiltPad.Drag)
    def _drag(self, event: TiltPad.Drag) -> None:
        app: GcsApp = self.app  # type: ignore[assignment]
        app.pilot.drag(event.x, event.y, app.clock())

    @on(TiltPad.Release)
    def _release(self, event: TiltPad.Release) -> None:
        self.app.pilot.release_drag()  # type: ignore[attr-defined]


class HelpScreen(Modal):
    BINDINGS = [Binding("escape,question_mark", "close", "Close")]

    def compose(self) -> ComposeResult:
        yield Static(HELP, id="help")

    def take_key(self, key: str) -> bool:
        if key in ("escape", "question_mark"):
            self.close(None)
            return True
        return False


class ConfirmArm(Modal):
    """Press y to arm; anything else cancels (SPACE is the emergency stop, taken by the app
    before this sees it)."""

    def compose(self) -> ComposeResult:
        yield Static("[b]ARM?[/b]  press [b]y[/b] to arm, any other key to cancel", id="confirm")

    def on_key(self, event) -> None:
        event.stop()
        self.close(event.key == "y")

    def take_key(self, key: str) -> bool:
        if key in ("ctrl+q", "ctrl+c"):
            return False  # quit stays quit
        self.close(key == "y")
        return True


class ModePicker(Modal):
    """The flight modes, numbered 1…n, the current one highlighted; a number or enter picks,
    escape cancels."""

    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, modes: Mapping[int, str], current: int | None = None):
        super().__init__()
        self.modes = dict(modes)
        self.current = current

    def compose(self) -> ComposeResult:
        options = [Option(Text(f"{i}  {name}" + ("   (now)" if k == self.current else "")),
                          id=str(k)) for i, (k, name) in enumerate(self.modes.items(), 1)]
        yield OptionList(*options, id="modes")

    def on_mount(self) -> None:
        picker = self.query_one(OptionList)
        keys = list(self.modes)
        picker.border_title = "mode: 1–%d or enter" % len(keys)
        if self.current in keys:
            picker.highlighted = keys.index(self.current)
        picker.focus()

    def on_key(self, event: events.Key) -> None:
        if event.character and event.character.isdigit():
            i = int(event.character)
            keys = list(self.modes)
            if 1 <= i <= len(keys):
                event.stop()
                self.close(keys[i - 1])

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        self.close(int(event.option.id))

    def action_cancel(self) -> None:
        self.close(None)

    def take_key(self, key: str) -> bool:
        keys = list(self.modes)
        if key.isdigit() and 1 <= int(key) <= len(keys):
            self.close(keys[int(key) - 1])
        elif key == "escape":
            self.close(None)
        else:  # enter stays the list's: arrows typed before it may not have moved it yet
            return False
        return True


class GcsApp(App):
    """The pilot console.

    Parameters
    ----------
    worker : a ``LinkWorker`` (or any object with its command methods), or None to only draw.
    telemetry, pilot : the models (fresh ones by default).
    clock : the clock in s shared with the worker's receive stamps (injectable for tests).
    board : a ``PilotBoard``; when given, its tilt is the command.
    refresh_hz : refresh tick rate (≥ 20 Hz). 20 Hz by default: a refresh that changes
        anything costs Textual 2–3 ms of compositing (every widget over the bounding box of
        what changed, containers and the screen included), so 25 Hz took a quarter more CPU
        (bench/console.py: 17–19 % of a core against 13–14 %) for a horizon no pilot sees
        move more smoothly. The stick stream to the vehicle is the worker's own 40 Hz.
    param_meta : parameter metadata by name (gcs/params.py), e.g. ``load_meta(path)``.
    param_file : where the parameter screen saves and loads by default.
    """

    CSS_PATH = Path(__file__).with_name("app.tcss")  # absolute: subclasses elsewhere find it
    ENABLE_COMMAND_PALETTE = False
    TITLE = "mavhil pilot console"
    BINDINGS = [
        Binding("space", "emergency_stop", "E-STOP", key_display="SPACE"),  # see on_event
        Binding("question_mark", "help", "Help", key_display="?"),
        Binding("ctrl+q", "quit", "Quit", priority=True),
        Binding("ctrl+c", "quit", "Quit", priority=True, show=False),
    ]

    watch = None  # optional callable polled twice a second; a string it returns quits

    def __init__(self, worker: Any = None, telemetry: TelemetryModel | None = None,
                 pilot: PilotInput | None = None, clock: Callable[[], float] = time.monotonic,
                 board: PilotBoard | None = None, refresh_hz: float = 20.0,
                 takeoff_altitude_m: float = 1.5,
                 param_meta: Mapping[str, ParamMeta] | None = None,
                 param_file: str | Path = "mavhil-params.toml"):
        super().__init__()
        self.worker = worker
        self.telemetry = telemetry or TelemetryModel()
        self.pilot = pilot or PilotInput(PilotConfig())
        self.clock = clock
        self.board = board
        if board is not None:
            self.pilot.board = board
        self.refresh_hz = refresh_hz
        self.takeoff_altitude_m = takeoff_altitude_m
        self.param_meta: dict[str, ParamMeta] = dict(param_meta or {})
        self.param_file = Path(param_file)
        self.param_sync = ParamSync()
        self.ticks = 0
        self.redraws = 0  # ticks that repainted something
        self.rows_repainted = 0
        self.draw_errors = 0
        self._board_was_stale = False
        self._state_seen = -1
        self._mode_request: tuple[str, float] | None = None
        self._was_armed = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self._exit_reason: str | None = None  # asked for before the loop ran
        self.attitude_every = 1  # redraw the horizon every n-th tick

    def get_driver_class(self):
        """Textual's driver for this platform; on Linux the one for a terminal that can close
        under the console (gcs/terminal.py)."""
        base = super().get_driver_class()
        if base.__module__ == "textual.drivers.linux_driver" and base.__name__ == "LinuxDriver":
            from gcs.terminal import ConsoleDriver

            return ConsoleDriver
        return base

    def get_default_screen(self) -> Screen:
        return FlightScreen()

    def on_mount(self) -> None:
        self._loop = asyncio.get_running_loop()
        if self._exit_reason is not None:
            self.exit(self._exit_reason)
        self.install_screen(ParamScreen(), "params")
        if getattr(self, "watch", None) is not None:
            self.set_interval(0.5, self._watch)
        self.set_interval(1.0 / self.refresh_hz, self.tick)
        if self.worker is not None:
            self.worker.start()

    def exit_soon(self, reason: str) -> None:
        """Quit with ``reason``; safe from a signal handler or another thread."""
        loop = self._loop
        if loop is None:
            self._exit_reason = reason
            return
        try:
            loop.call_soon_threadsafe(self.exit, reason)
        except RuntimeError:  # the loop has closed: the app is ending anyway
            pass

    def _watch(self) -> None:
        reason = self.watch()
        if reason:
            self.exit(reason)

    def on_unmount(self) -> None:
        if self.worker is not None:
            self.worker.stop()

    def pop_screen(self):
        """Pop the screen on top, never the flight screen under everything (a key that comes
        after the one that closed a screen finds it already gone)."""
        if len(self.screen_stack) <= 1 or isinstance(self.screen, FlightScreen):
            async def nothing() -> None:
                return None

            return AwaitComplete(nothing())
        return super().pop_screen()

    async def on_event(self, event: events.Event) -> None:
        """SPACE is the emergency stop before anything else sees it (module docstring)."""
        if isinstance(event, events.Key) and event.key == ESTOP_KEY:
            event.stop()
            event.prevent_default()
            self.action_emergency_stop()
            return
        if isinstance(event, events.Key) and isinstance(self.screen, Modal) \
                and self.screen.take_key(event.key):
            event.stop()  # it closed the modal, now: the next key goes to the screen under it
            return
        await super().on_event(event)

    # -------------------------------------------------------------- the refresh tick
    def tick(self) -> None:
        """Drain the link, follow the vehicle's state, step the pilot, send the command,
        fetch missing parameters, redraw what changed."""
        now = self.clock()
        self.ticks += 1
        tm = self.telemetry
        if self.worker is not None:
            board = self.board
            for source, item, t in self.worker.drain():
                if source == "vehicle":
                    tm.update(item, t)
                elif source == "link":
                    tm.update_link(item, t)
                elif source == "board":
                    if board is not None:
                        board.update(item, t)
                elif source == "error":
                    tm.note_local(f"link error: {item}", t, 2)
        if tm.rev["state"] != self._state_seen:
            self._state_seen = tm.rev["state"]
            self._follow_state(now)
        self.pilot.step(now)
        if self.worker is not None:
            self.worker.set_manual(*self.pilot.manual_control())
            self._fetch_params(now)
        if self.board is not None:
            stale = self.board.stale(now)
            if stale and not self._board_was_stale and self.board.t_last is not None:
                self.telemetry.note_local("pilot board lost: command centred", now, 4)
                self.notify("pilot board stream lost — command centred", severity="warning")
            self._board_was_stale = stale
        try:
            self._redraw()
        except Exception as exc:  # a display fault must not take the sticks or E-STOP away
            self.draw_errors += 1
            if self.draw_errors == 1:
                tm.note_local(f"display error: {type(exc).__name__}: {exc}", now, 3)

    def _follow_state(self, now: float) -> None:
        """What the pilot's z means follows the vehicle's mode (gcs/pilot.py); a mode the
        console asked for counts until a heartbeat shows it (or MODE_CONFIRM_S)."""
        tm = self.telemetry
        if not tm.have_heartbeat:
            return  # no vehicle yet: z stays a plain throttle
        if tm.armed and not self._was_armed:  # armed again: the emergency stop is over
            flight = self.get_screen_stack_flight()
            if flight is not None and flight.pad is not None:
                flight.banner.estop = False
        self._was_armed = tm.armed
        mode = tm.mode
        req = self._mode_request
        if req is not None:
            if mode == req[0] or now - req[1] > MODE_CONFIRM_S:
                self._mode_request = None
            else:
                mode = req[0]
        self.pilot.set_flight(tm.armed, mode, self._hover_thrust())

    def _hover_thrust(self) -> float | None:
        """The thrust (0..1) the vehicle flies with now, when airborne (None on the ground)."""
        tm = self.telemetry
        return tm.target_thrust if tm.flight_events.airborne else None

    def _fetch_params(self, now: float) -> None:
        for request in self.param_sync.step(self.telemetry, now):
            if request[0] == "list":
                self.worker.request_params()
            else:
                self.worker.param_read(request[1])

    def _redraw(self) -> None:
        """Update the widgets that are due this tick and whose data changed; each repaints only
        its changed rows. A tick where nothing changed costs a few comparisons."""
        screen = self.screen
        if isinstance(screen, ParamScreen):
            screen.refresh_table()
        flight = self.get_screen_stack_flight()
        if flight is None or flight.pad is None:
            return
        ticks = self.ticks
        rows = 0
        for w in flight.drawn:
            every = self.attitude_every if isinstance(w, AttitudePanel) else w.every
            if ticks % every == w.phase % every and w.dirty():
                rows += w.update()
        pad = flight.pad
        pad.board_warning = self.board is not None and self.board.stale(self.clock())
        climb = self.telemetry.params.get(CLIMB_RATE_PARAM)
        if climb is not None and climb.value > 0:
            pad.climb_rate_max = climb.value
        if pad.dirty():
            rows += pad.update()
        self.redraws += rows > 0
        self.rows_repainted += rows

    def get_screen_stack_flight(self) -> FlightScreen | None:
        for s in self.screen_stack:
            if isinstance(s, FlightScreen):
                return s
        return None

    # -------------------------------------------------------------- commands
    def _say(self, text: str, severity: int = 6) -> None:
        self.telemetry.note_local(text, self.clock(), severity)

    def action_emergency_stop(self) -> None:
        if self.worker is not None:
            self.worker.emergency_stop()
        self.pilot.centre()
        self.pilot.set_thrust(0.0)
        self._say("EMERGENCY STOP: force disarm sent", 2)
        if isinstance(self.screen, ConfirmArm):
            self.screen.close(False)
        flight = self.get_screen_stack_flight()
        if flight is not None and flight.pad is not None:
            banner = flight.banner
            banner.estop = True
            if banner.dirty():
                banner.update()

    def action_arm(self) -> None:
        def done(ok: bool | None) -> None:
            if ok and self.worker is not None:
                self.worker.arm()
                self._say("arm requested")
                flight = self.get_screen_stack_flight()
                if flight is not None and flight.pad is not None:
                    flight.banner.estop = False

        self.push_screen(ConfirmArm(), done)

    def action_disarm(self) -> None:
        if self.worker is not None:
            self.worker.disarm()
        self._say("disarm requested")

    def action_takeoff(self) -> None:
        if self.worker is not None:
            self.worker.takeoff(self.takeoff_altitude_m)
        self._say(f"take-off to {self.takeoff_altitude_m:g} m requested")

    def action_land(self) -> None:
        if self.worker is not None:
            self.worker.land()
        self._say("land requested")

    def action_mode(self) -> None:
        modes = dict(self.telemetry.mode_names)

        def done(mode: int | None) -> None:
            if mode is not None:
                self.request_mode(mode)

        self.push_screen(ModePicker(modes, self.telemetry.custom_mode), done)

    def request_mode(self, custom_mode: int) -> None:
        """Ask for a mode; the z axis takes its meaning at once (a throttle taken over in the
        air starts at the thrust flown now)."""
        name = self.telemetry.mode_names.get(custom_mode, str(custom_mode))
        if self.worker is not None:
            self.worker.set_mode(custom_mode)
        self._say(f"mode {name} requested")
        now = self.clock()
        self._mode_request = (name, now)
        if self.telemetry.armed:
            self.pilot.set_flight(True, name, self._hover_thrust())

    def action_params(self) -> None:
        if not isinstance(self.screen, ParamScreen):
            self.push_screen("params")

    def action_help(self) -> None:
        if not isinstance(self.screen, HelpScreen):
            self.push_screen(HelpScreen())

    def request_params(self) -> None:
        if self.worker is not None:
            self.worker.request_params()

    def reload_params(self) -> None:
        """Fetch the whole list again (ctrl+r on the parameter screen)."""
        self.param_sync.restart()
        self._say("parameters: reloading")

    def param_set(self, name: str, value: float) -> None:
        p = self.telemetry.params.get(name)
        ptype = p.type if p is not None else 9
        self.telemetry.note_param_set(name, value)
        if self.worker is not None:
            self.worker.param_set(name, value, ptype)

    def param_set_many(self, values: Mapping[str, float]) -> tuple[list[str], list[str]]:
        """Send each value that passes ``check_value`` and differs from the vehicle's; returns
        (names sent, "NAME: why" of those refused here). Unknown names are refused."""
        sent, refused = [], []
        for name, value in values.items():
            p = self.telemetry.params.get(name)
            if p is None:
                refused.append(f"{name}: no such parameter on the vehicle")
                continue
            try:
                v = check_value(repr(value), p.type, self.param_meta.get(name))
            except ValueError as exc:
                refused.append(f"{name}: {exc}")
                continue
            if not same(v, p.value):
                self.param_set(name, v)
                sent.append(name)
        return sent, refused


def run_gcs(connect: Any = "udpin:0.0.0.0:14550", signing_key: str | bytes | None = None,
            tlog: str | None = None, pilot_board: str | None = None,
            print_cpu: bool = False, watch=None,
            param_meta: Mapping[str, ParamMeta] | None = None,
            param_file: str | Path | None = None,
            on_app: Callable[[Callable[[str], None]], None] | None = None) -> str | None:
    """Entry for ``mavhil gcs``: open the link (and the pilot board), run the console.

    ``connect`` is an address or an open `Link` (the console's worker takes it over and
    closes it). ``signing_key`` is a key file path (or the 32 key bytes). ``on_app`` is handed
    the app's ``exit_soon`` (a signal handler's way to quit it). With ``print_cpu`` the console's
    CPU use (process time / wall time) and refresh rate are printed on exit. ``watch``, if
    given, is called twice a second from the UI loop; a string it returns quits the console
    with that reason (``mavhil up`` uses it to stop when a child program dies). Returns that
    reason (None: the pilot quit); raises ``ConsoleError`` when the console stopped on an
    error. What the link refused (unsigned or forged packets on a signed link, MAVLink 1) is
    printed on exit.
    """
    from gcs.link_worker import LinkWorker

    worker = LinkWorker(connect, signing=signing_key, tlog=tlog, pilot_board=pilot_board)
    board = PilotBoard() if pilot_board else None
    app = GcsApp(worker=worker, board=board, param_meta=param_meta,
                 **({"param_file": param_file} if param_file is not None else {}))
    app.watch = watch
    if on_app is not None:
        on_app(app.exit_soon)
    result = None
    w0, c0 = time.monotonic(), time.process_time()
    try:
        result = app.run()
    finally:
        if app.worker is not None and not app.is_running:
            worker.stop()
    refused = worker.link.stats.refused  # what this console's link refused (signing, MAVLink 1)
    if refused:
        print("console: refused on the link: " + ", ".join(f"{why} {n}"
                                                          for why, n in refused.items()),
              file=sys.stderr)
    if print_cpu:
        wall = max(time.monotonic() - w0, 1e-9)
        print(f"console CPU {100 * (time.process_time() - c0) / wall:.1f} % of one core "
              f"(process time / wall: UI, link worker and input threads; the link worker "
              f"{100 * worker.cpu_s / wall:.1f} %), refresh {app.ticks / wall:.1f} Hz")
    if app.draw_errors:
        print(f"console: {app.draw_errors} display errors (the first is in the message log)")
    if app.return_code:
        raise ConsoleError(f"the console stopped on an error (exit status {app.return_code})")
    return result


# keys the pilot model understands, for documentation and tests
PILOT_KEYS = tuple(KEY_AXES)
THRUST_MODE_NAMES = tuple(THRUST_MODES)
