"""The console's widgets. They only draw the telemetry and pilot models (attributes down) and
post messages for what the user did (messages up); none imports pymavlink.

Each widget names the model sections it draws (``sections``); the app's refresh tick compares
their revision counters and calls ``update()`` only on widgets whose data changed, and
``update()`` repaints only the rows that differ (``LineWidget``), so Textual composites a few
lines per frame instead of whole panels.
"""

from __future__ import annotations

import math
import operator
from typing import Iterable

from rich.cells import cell_len
from rich.segment import Segment
from rich.style import Style
from rich.text import Text
from textual.geometry import Region
from textual.message import Message
from textual.strip import Strip
from textual.widget import Widget

from gcs.pilot import DETENT, PilotInput
from gcs.telemetry import TelemetryModel
from mavhil.contract import Mode

__all__ = [
    "ModelWidget",
    "AttitudePanel",
    "StateBanner",
    "TiltPad",
    "MotorBars",
    "LinkPanel",
    "PlotPanel",
    "MessageLog",
    "KeyBar",
    "braille_plot",
]

SKY = "#2f6fb0"
GROUND = "#7a4a1e"
DEG = 180.0 / math.pi

Line = list  # of rich Segments: one content row

_STYLES: dict[str, Style | None] = {"": None}


def _style(spec: str) -> Style | None:
    """A rich Style for a style string, parsed once per process."""
    st = _STYLES.get(spec)
    if st is None and spec not in _STYLES:
        st = _STYLES[spec] = Style.parse(spec)
    return st


class _Lines:
    """Builds rows of Segments from (chars, style string) pieces, merging neighbours of equal
    style: few segments per row for Textual to compose, and no rich Text to render."""

    __slots__ = ("lines", "_buf", "_spec")

    def __init__(self):
        self.lines: list[Line] = [[]]
        self._buf: list[str] = []
        self._spec = ""

    def add(self, chars: str, spec: str = "") -> None:
        if spec != self._spec:
            self.flush()
            self._spec = spec
        self._buf.append(chars)

    def flush(self) -> None:
        if self._buf:
            self.lines[-1].append(Segment("".join(self._buf), _style(self._spec)))
            self._buf = []

    def newline(self) -> None:
        self.flush()
        self.lines.append([])

    def done(self) -> list[Line]:
        self.flush()
        return self.lines


def _fmt(v: float | None, fmt: str, scale: float = 1.0) -> str:
    return "—" if v is None else format(v * scale, fmt)


class LineWidget(Widget):
    """Draws rows of Segments from ``build()`` through Textual's line API, and repaints only
    the rows that changed.

    ``update()`` rebuilds the rows, compares each with what is on screen and calls
    ``refresh(region)`` for the changed rows only, so Textual re-renders (borders, filters,
    compositing) just those lines; an unchanged widget costs one build and a comparison.
    Textual's own repaints (first paint, resize, a CSS class change) are served from the same
    cache, rebuilt if the size or the base style changed."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self._rows: list[Line] = []  # what build() returned last
        self._lines: list[Strip] = []  # the same rows as strips: width-fitted, base style applied
        self._key: tuple | None = None  # (width, height, base style) the strips were made for
        self._blank = Strip.blank(0)
        self._combined: dict[Style | None, Style] = {}
        self.repainted = 0  # rows repainted by update(), for the bench

    def build(self) -> list[Line]:
        """The content rows (each a list of Segments), at most ``self.size.height`` of them."""
        raise NotImplementedError

    def _strip(self, row: Line, width: int, base: Style) -> Strip:
        """One row as a strip exactly ``width`` cells wide with the widget's base style under
        every segment (what Strip.crop_extend + apply_style do, with the styles combined once
        per style instead of once per segment and frame)."""
        combined = self._combined
        segs = []
        used = 0
        for text, style, _ in row:
            st = combined.get(style)
            if st is None:
                st = combined[style] = base + style if style is not None else base
            n = cell_len(text)
            if used + n > width:
                return Strip(row).crop_extend(0, width, None).apply_style(base)
            segs.append(Segment(text, st))
            used += n
        if used < width:
            segs.append(Segment(" " * (width - used), base))
        return Strip(segs, width)

    def _make(self) -> None:
        """Build the rows and all their strips for the current size and base style."""
        width, height = self.size
        base = self.rich_style
        self._combined = {}
        self._rows = self.build()[:height]
        self._lines = [self._strip(row, width, base) for row in self._rows]
        self._blank = Strip.blank(width, base)
        self._key = (width, height, base)

    def update(self) -> int:
        """Rebuild and repaint the rows that differ from the last build; returns how many."""
        if not self.is_mounted or not self.size:
            return 0
        width, height = self.size
        key = self._key
        if key is None or key[0] != width or key[1] != height:
            self._make()
            super().refresh()
            self.repainted += height
            return height
        base = key[2]
        old = self._rows
        new = self.build()[:height]
        self._rows = new
        lines = self._lines
        regions = []
        n_old, n_new = len(old), len(new)
        y = 0
        for y in range(max(n_old, n_new)):
            if y < n_old and y < n_new and old[y] == new[y]:
                continue
            if y < n_new:
                strip = self._strip(new[y], width, base)
                if y < len(lines):
                    lines[y] = strip
                else:
                    lines.append(strip)
            regions.append(Region(0, y, width, 1))
        del lines[n_new:]
        if regions:
            super().refresh(*regions)
            self.repainted += len(regions)
        return len(regions)

    def refresh(self, *regions, **kw):
        self._key = None  # rebuilt on the next paint
        return super().refresh(*regions, **kw)

    def notify_style_update(self) -> None:
        self._key = None
        super().notify_style_update()

    def render_line(self, y: int) -> Strip:
        size = self.size
        key = self._key
        if key is None or key[0] != size.width or key[1] != size.height:
            self._make()
        lines = self._lines
        if y < len(lines):
            return lines[y]
        return self._blank


class ModelWidget(LineWidget):
    """A widget that draws part of the telemetry model; ``sections`` name what it depends on.
    ``every``/``phase``: the refresh tick looks at it on ticks where ``tick % every == phase``
    (slow or dense panels below the tick rate, in different ticks)."""

    sections: tuple[str, ...] = ()
    every = 1
    phase = 0

    def __init__(self, model: TelemetryModel, **kw):
        super().__init__(**kw)
        self.model = model
        self._seen: tuple[int, ...] = ()

    def dirty(self) -> bool:
        """True (once) when one of its sections changed since the last call."""
        rev = self.model.rev
        now = tuple(rev[s] for s in self.sections)
        if now != self._seen:
            self._seen = now
            return True
        return False


# ---------------------------------------------------------------------- attitude
def _prefix_len(pred, n: int) -> int:
    """Number of leading i in 0..n-1 for which ``pred(i)`` holds, for a predicate that is true
    then false along i (bisection: O(log n) calls)."""
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if pred(mid):
            lo = mid + 1
        else:
            hi = mid
    return lo


def _span(pred, n: int, slope: float) -> tuple[int, int]:
    """The cells [a, b) of 0..n-1 where ``pred`` holds, for ``pred(i) = f(i) > 0`` with f linear
    in i with this slope (decreasing: a prefix; increasing: a suffix; flat: all or none)."""
    if slope == 0.0:
        return (0, n) if pred(0) else (0, 0)
    if slope < 0.0:
        return 0, _prefix_len(pred, n)
    return _prefix_len(lambda i: not pred(i), n), n


def horizon_rows(width: int, height: int, roll: float, pitch: float,
                 target: tuple[float, float] | None = None,
                 pitch_full: float = math.pi / 4) -> list[Line]:
    """An artificial horizon ``width`` × ``height`` cells drawn with half blocks ("▀": the top
    pixel in the foreground colour, the bottom one in the background), two pixels per cell, so
    pixels are about square. A pixel at (u right, v up), unit = half the height, is sky when
    ``v cos φ − u sin φ > −θ / pitch_full`` (the horizon rotates against the roll and drops as
    the nose comes up). The target attitude's horizon is dotted in yellow where it passes
    between a cell's two pixel centres; the aircraft symbol sits fixed in the middle.

    Along a pixel row the sky test is linear in u, so the sky cells form one interval, found by
    bisection with the per-pixel test itself: a row costs O(log width), not O(width)."""
    c, s = math.cos(roll), math.sin(roll)
    off = -pitch / pitch_full
    if target is not None:
        tc, ts = math.cos(target[0]), math.sin(target[0])
        toff = -target[1] / pitch_full
    mid = width // 2
    half = width / 2
    rows: list[Line] = []
    for j in range(height):
        v_top = (height - 2 * j - 0.5) / height
        v_bot = (height - 2 * j - 1.5) / height

        def sky_top(i, v=v_top):
            return v * c - (i - half + 0.5) / height * s > off

        def sky_bot(i, v=v_bot):
            return v * c - (i - half + 0.5) / height * s > off

        top = _span(sky_top, width, -s)
        bot = _span(sky_bot, width, -s)
        dots: tuple[int, int] | set[int] = (0, 0)
        if target is not None:
            def above_top(i, v=v_top):
                return v * tc - (i - half + 0.5) / height * ts - toff > 0

            def above_bot(i, v=v_bot):
                return v * tc - (i - half + 0.5) / height * ts - toff > 0

            if tc > 0.0:  # vt > vb everywhere: the dots are {vt > 0} minus {vb > 0}
                a, b = _span(above_top, width, -ts), _span(above_bot, width, -ts)
                dots = (b[1], a[1]) if ts > 0.0 else (a[0], b[0]) if ts < 0.0 else \
                    ((0, width) if a[1] > b[1] else (0, 0))
            else:  # target rolled past 90°: test every cell
                dots = {i for i in range(width) if above_top(i) != above_bot(i)}
        cuts = {0, width, *top, *bot}
        symbol = j == height // 2
        if isinstance(dots, tuple):
            cuts.update(dots)
        else:
            cuts.update(dots)
            cuts.update(i + 1 for i in dots)
        if symbol:
            cuts.update(range(max(mid - 4, 0), min(mid + 6, width + 1)))
        cuts = sorted(x for x in cuts if 0 <= x <= width)
        lines = _Lines()
        add = lines.add
        for p, q in zip(cuts, cuts[1:]):
            fg = SKY if top[0] <= p < top[1] else GROUND
            bg = SKY if bot[0] <= p < bot[1] else GROUND
            ch = "▀"
            if dots[0] <= p < dots[1] if isinstance(dots, tuple) else p in dots:
                ch, fg = "•", "#ffd000"
            if symbol and abs(p - mid) <= 4:
                if p == mid:
                    ch, fg = "◆", "white"
                elif abs(p - mid) >= 2:
                    ch, fg = "━", "white"
            add(ch * (q - p), f"{fg} on {bg}")
        rows.append(lines.done()[0])
    return rows


FIGURES_W = 29  # cells of the attitude panel's figure column


def _duration(s: float | None) -> str:
    if s is None:
        return ""
    m = int(s // 60)
    return f" {m // 60}h{m % 60:02d}" if m >= 60 else f" {m}:{int(s % 60):02d}"


def attitude_figures(m: TelemetryModel, now: float) -> list[tuple[str, str, str]]:
    """(label, value, style) of the attitude panel's figures, most needed first (a short
    panel keeps the top ones): attitude, altitude and its target, climb, battery (charge,
    ``≈`` when estimated from the voltage, and time left), then the position, velocity and
    ground speed when there is a position estimate. The altitude target only in the modes that
    hold one (ATTITUDE flies the pilot's thrust); headings 0–359°."""
    heading = round(m.yaw * DEG) % 360
    pct = "—" if m.battery_pct is None else \
        f"{'≈' if m.battery_estimated else ''}{m.battery_pct:.0f}"
    low = m.battery_pct is not None and m.battery_pct < 20
    yaw_t = "" if m.target_yaw is None else f" tgt {round(m.target_yaw * DEG) % 360:4d}°"
    alt_t = None if m.mode == Mode.ATTITUDE.name else m.altitude_target
    lines = [
        ("roll ", f"{m.roll * DEG:6.1f}° tgt {_fmt(m.target_roll, '6.1f', DEG):>6}°", ""),
        ("pitch", f"{m.pitch * DEG:6.1f}° tgt {_fmt(m.target_pitch, '6.1f', DEG):>6}°", ""),
        ("HDG  ", f"{heading:5d}° {_compass(heading):<2}{yaw_t}", ""),
        ("ALT  ", f"{_fmt(m.altitude, '6.2f')} m tgt {_fmt(alt_t, '5.2f')} m", ""),
        ("CLIMB", f"{_fmt(m.climb, '+6.2f')} m/s", ""),
        ("BATT ", f"{_fmt(m.voltage, '5.2f')} V {pct} %{_duration(m.battery_time_left_s)}",
         "bold red" if low else ""),
    ]
    if m.has_position(now):
        gs = m.ground_speed(now)
        lines += [("POS  ", f"N {m.north:+7.1f} E {m.east:+7.1f} m", ""),
                  ("VEL  ", f"N {m.v_north:+5.1f} E {m.v_east:+5.1f} m/s", ""),
                  ("GS   ", f"{_fmt(gs, '5.1f')} m/s", "")]
    else:
        lines.append(("POS  ", "— (no estimate)", "dim"))
    return lines


class AttitudePanel(ModelWidget):
    """Artificial horizon (estimate and target) beside the figures of ``attitude_figures``."""

    sections = ("attitude", "position", "battery")
    DEFAULT_CSS = "AttitudePanel { height: 13; }"

    def __init__(self, model: TelemetryModel, clock=None, **kw):
        super().__init__(model, **kw)
        self.clock = clock or (lambda: model.t_last or 0.0)

    def build(self) -> list[Line]:
        m = self.model
        w = max(self.size.width - FIGURES_W, 8)
        h = max(self.size.height, 3)
        tgt = None
        if m.target_roll is not None and m.target_pitch is not None:
            tgt = (m.target_roll, m.target_pitch)
        rows = horizon_rows(w, h, m.roll, m.pitch, tgt)
        lines = attitude_figures(m, self.clock())
        bold = _style("bold")
        out = []
        for j in range(h):
            row = list(rows[j]) if j < len(rows) else []
            label, value, spec = lines[j] if j < len(lines) else ("", "", "")
            row.append(Segment(" "))
            if label:
                row.append(Segment(label, bold))
            row.append(Segment(" " + value, _style(spec)))
            out.append(row)
        return out


def _compass(deg: float) -> str:
    return ("N", "NE", "E", "SE", "S", "SW", "W", "NW")[int((deg + 22.5) // 45) % 8]


class StateBanner(Widget):
    """ARMED / DISARMED and the mode, large and coloured (CSS classes ``armed``/``disarmed``,
    ``estop`` while an emergency stop is pending), and a third line: EMERGENCY STOP, a crash,
    the vehicle's CRITICAL/EMERGENCY state, or the last failsafe or disarm reason. Rarely
    redrawn, so it uses Textual's ``render()`` (for content-align); ``update()`` repaints it
    when the state section or the emergency-stop flag changed. Received text is drawn as
    ``rich.text.Text``, never parsed as markup."""

    sections = ("state",)
    every = 1
    phase = 0
    DEFAULT_CSS = "StateBanner { height: 5; content-align: center middle; text-style: bold; }"

    def __init__(self, model: TelemetryModel, **kw):
        super().__init__(**kw)
        self.model = model
        self.estop = False
        self._seen: tuple = ()

    def dirty(self) -> bool:
        now = (self.model.rev["state"], self.estop)
        if now != self._seen:
            self._seen = now
            return True
        return False

    def update(self) -> int:
        m = self.model
        self.set_class(m.armed, "armed")
        self.set_class(not m.armed, "disarmed")
        self.set_class(self.estop, "estop")
        self.refresh()
        return self.size.height

    def on_mount(self) -> None:
        self.update()

    def render(self) -> Text:
        m = self.model
        word = "A R M E D" if m.armed else "D I S A R M E D"
        t = Text(justify="center", no_wrap=True, overflow="ellipsis")
        t.append(word + "\n", style="bold")
        mode = m.mode if m.have_heartbeat else "no vehicle"
        if m.state_word:
            mode += f" · {m.state_word}"
        elif m.landed_text:
            mode += f" · {m.landed_text}"
        t.append(mode)
        crash = m.events[-1] if m.events and m.events[-1].kind == "crash" else None
        if self.estop:
            t.append("\nEMERGENCY STOP", style="bold blink")
        elif crash is not None and not m.armed:
            t.append("\n" + crash.text, style="bold")
        elif m.last_reason is not None:
            t.append("\n" + m.last_reason.text)
        return t


# ---------------------------------------------------------------------- pilot input
class TiltPad(LineWidget):
    """The commanded tilt as a dot in a circle (full stick on the rim), the z axis as a bar
    beside it (its hold detent marked ``◂`` while z is a climb stick), the yaw below, then what
    z asks for in words ("climb +0.6 m/s", "hold alt", "thrust 52 %") and the raw
    MANUAL_CONTROL numbers. Drag with the mouse to set the tilt directly."""

    DEFAULT_CSS = "TiltPad { height: 13; }"

    class Drag(Message):
        """The pilot dragged on the pad: tilt (x forward, y right), full stick = 1."""

        def __init__(self, x: float, y: float):
            super().__init__()
            self.x, self.y = x, y

    class Release(Message):
        """The mouse button went up."""

    def __init__(self, pilot: PilotInput, **kw):
        super().__init__(**kw)
        self.pilot = pilot
        self._seen: tuple = ()
        self.board_warning = False
        self._bg: list[list[tuple[str, str]]] = []
        self._bg_key: tuple | None = None
        self.climb_rate_max = 1.5  # m/s at full climb stick (the vehicle's FLT_CLB_RATE_MAX)

    def dirty(self) -> bool:
        p = self.pilot
        now = (p.manual_control(), p.target_x, p.target_y, self.board_warning, p.z_mode,
               self.climb_rate_max)
        if now != self._seen:
            self._seen = now
            return True
        return False

    def _geometry(self) -> tuple[int, int, float, float]:
        h = max(self.size.height - 3, 5)
        h -= 1 - h % 2  # odd: a centre row for the centre mark
        ry = (h - 1) / 2
        rx = ry * 2.0  # cells are about twice as tall as wide
        return h, int(2 * rx + 1), rx, ry

    def _background(self, h: int, w: int, rx: float, ry: float) -> list[list[tuple[str, str]]]:
        """The rim (full stick), the max-tilt circle and the centre mark, as (char, style)
        cells; cached per size and max tilt."""
        key = (h, w, self.pilot.config.max_tilt)
        if self._bg_key != key:
            cx, cy = rx, ry
            grid = []
            for j in range(h):
                row = []
                for i in range(w):
                    r = math.hypot((i - cx) / rx, (j - cy) / ry)
                    if abs(r - 1.0) < 0.5 / ry:
                        row.append(("·", "#5f87af"))
                    elif abs(r - key[2]) < 0.5 / ry:
                        row.append(("·", "#444444"))
                    elif i == int(cx) and j == int(cy):
                        row.append(("+", "#5f87af"))
                    else:
                        row.append((" ", ""))
                grid.append(row)
            self._bg, self._bg_key = grid, key
        return self._bg

    def build(self) -> list[Line]:
        p = self.pilot
        h, w, rx, ry = self._geometry()
        cx, cy = rx, ry
        x, y = p.tilt
        dot = (int(round(cy - x * ry)), int(round(cx + y * rx)))
        tgt = (int(round(cy - p.target_x * ry)), int(round(cx + p.target_y * rx)))
        mx, my, mz, mr = p.manual_control()
        bg = self._background(h, w, rx, ry)
        lines = _Lines()
        add = lines.add
        zrows = int(round(p.z * (h - 1)))
        detent = h - 1 - int(round(DETENT * (h - 1))) if p.z_mode == "climb" else -1
        for j in range(h):
            row = bg[j]
            if j == dot[0] or j == tgt[0]:
                row = list(row)
                if j == tgt[0] and 0 <= tgt[1] < w:
                    row[tgt[1]] = ("○", "#888888")
                if j == dot[0] and 0 <= dot[1] < w:
                    row[dot[1]] = ("●", "bold #00ff66")
            for ch, spec in row:
                add(ch, spec)
            # thrust bar on the right, bottom up
            filled = (h - 1 - j) < zrows
            add("  ", "")
            add("█" if filled else "░", "#ffaf00" if filled else "#444444")
            if j == detent:
                add("◂", "bold #00d7ff")
            lines.newline()
        pos = int(round((p.r + 1.0) / 2.0 * (w - 1)))
        bar = ["─"] * w
        bar[w // 2] = "┼"
        bar[pos] = "▲"
        add("".join(bar), "#af87ff")
        lines.newline()
        if self.board_warning:
            add("BOARD LOST — centred", "bold red")
        else:
            add(p.z_meaning(self.climb_rate_max), "bold #ffaf00")
        lines.newline()
        add(f"x{mx:+5d} y{my:+5d} z{mz:4d} r{mr:+5d}", "dim")
        return lines.done()

    def _to_tilt(self, ex: int, ey: int) -> tuple[float, float]:
        _, _, rx, ry = self._geometry()
        return (ry - ey) / ry, (ex - rx) / rx

    def _drag(self, event) -> None:
        off = event.get_content_offset_capture(self)
        self.post_message(self.Drag(*self._to_tilt(off.x, off.y)))

    def on_mouse_down(self, event) -> None:
        self.capture_mouse()
        self._drag(event)

    def on_mouse_move(self, event) -> None:
        if self.app.mouse_captured is self:
            self._drag(event)

    def on_mouse_up(self, event) -> None:
        self.release_mouse()
        self.post_message(self.Release())


# ---------------------------------------------------------------------- motors, link
# The lower row's panels (link, plots) redraw on the same ticks, every 5th (4 Hz at 20 Hz):
# Textual recomposes every widget over the bounding box of what changed in a refresh, so the
# lower row repaints 4 times a second instead of at each panel's own ticks.
SLOW_EVERY, SLOW_PHASE = 5, 2


class MotorBars(ModelWidget):
    """Motor outputs 0..1 as bars (tilt servos −1..1 after the rotors on a tri-rotor)."""

    sections = ("motors",)
    every, phase = 5, 1  # the companion reports them at a few Hz

    def build(self) -> list[Line]:
        m = self.model.motors
        lines = _Lines()
        if not m:
            lines.add("no motor outputs", "dim")
            return lines.done()
        w = max(self.size.width - 12, 4)
        for k, v in enumerate(m):
            n = int(round(min(max(v, 0.0), 1.0) * w))
            lines.add(f"M{k + 1} ")
            lines.add("█" * n, "#00d75f" if v < 0.85 else "#ff5f00")
            lines.add("░" * (w - n), "#3a3a3a")
            lines.add(f" {v * 100:4.0f}%", "")
            if k < len(m) - 1:
                lines.newline()
        return lines.done()


def _signing_line(lines: _Lines, label: str, word: str) -> None:
    """``label signed`` (or unsigned) on one line; a link whose signing refused packets on
    two, "signing rejected N" in amber on the second (the panel is narrow)."""
    lines.add(label, "")
    if word.startswith("signing rejected"):
        lines.newline()
        lines.add(word, "bold #ffaf00")
    else:
        lines.add(f" {word}", "")
    lines.newline()


class LinkPanel(ModelWidget):
    """Both links. The GCS link (console ↔ companion): health, RTT, loss, its signing
    ("signed", "unsigned", "signing rejected N" in amber: what this console's link and the
    companion's GCS links refused); the radio (the vehicle link the companion flies over): its
    loss as the companion counts it (NAMED_VALUE_FLOAT radio_loss), the vehicle radio's RSSI
    local/remote (RADIO_STATUS, SiK units 0..254) and errors, the loop latency the companion
    flies with, with its source (amber when it has none), and the vehicle link's signing once
    the companion says; then bytes/s, refusals, the companion's loop time and the message
    rates. CSS classes ``amber``/``red`` and "LINK LOST" after 1 s of silence.
    Time-dependent (silence), so the tick updates it at a fixed rate (``every``) whether or
    not a report arrived."""

    sections = ("link", "values", "radio")
    every, phase = SLOW_EVERY, SLOW_PHASE  # its figures are window averages: 4 Hz is plenty

    def __init__(self, model: TelemetryModel, clock, **kw):
        super().__init__(model, **kw)
        self.clock = clock
        self.level = "ok"
        self._health = None

    def dirty(self) -> bool:
        return True

    def update(self) -> int:
        h = self._health = self.model.link(self.clock())
        if h.level != self.level:
            self.level = h.level
            self.set_class(h.level == "amber", "amber")
            self.set_class(h.level == "red", "red")
        return super().update()

    def build(self) -> list[Line]:
        m = self.model
        h = self._health or m.link(self.clock())
        lines = _Lines()
        add, nl = lines.add, lines.newline
        rtt = "—" if h.rtt_s is None else f"{h.rtt_s * 1000:.1f} ms"
        if h.lost:
            add("LINK LOST", "bold white on red")
            add(f" silent {h.silence_s:.1f} s" if math.isfinite(h.silence_s)
                else " nothing heard", "")
        else:
            add("GCS ", "bold")
            add(h.level.upper(), {"ok": "bold green", "amber": "bold #ffaf00",
                                  "red": "bold red"}[h.level])
            add(f"  RTT {rtt}", "")
        nl()
        if h.gcs_signing.startswith("signing rejected"):  # the panel is narrow: two lines
            add(f"  loss {h.loss_pct:.1f} %", "")
            nl()
            add(f"  {h.gcs_signing}", "bold #ffaf00")
        else:
            add(f"  loss {h.loss_pct:.1f} % · {h.gcs_signing}", "")
        nl()
        add("radio ", "bold")
        radio_loss = m.radio_loss_pct
        add("loss —" if radio_loss is None else f"loss {radio_loss:.1f} %",
            "bold #ffaf00" if radio_loss is not None and radio_loss > 5.0 else "")
        r = m.radio
        if r is not None:
            add(f" rssi {r.rssi}/{r.remrssi}", "")
        nl()
        vals = m.values
        if "lat_ms" in vals:  # the companion's loop latency and its source (companion/latency.py)
            source = m.latency_source or "?"
            add(f"  latency {vals['lat_ms']:.1f} ms {source}",
                "bold #ffaf00" if source == "none" else "")
        else:
            add("  latency —", "dim")
        nl()
        if h.vehicle_signing is not None:  # the companion's vehicle link, as it says
            _signing_line(lines, "  vehicle link", h.vehicle_signing)
        add(f"{h.bytes_per_s / 1000:.1f} kB/s", "")
        if r is not None:
            add(f" · radio err {r.rxerrors}", "")
        if m.refused:
            add(f" · {m.refused} refused", "bold #ffaf00")
        nl()
        for key in ("loop_us", "loop_ms", "loop", "latency_ms", "latency"):
            if key in vals:
                add(f"{key} {vals[key]:.2f}", "")
                nl()
        for name, hz in sorted(h.rates_hz.items(), key=lambda kv: -kv[1])[:8]:
            add(f"{name[:17]:<17} {hz:5.1f} Hz", "dim")
            nl()
        return lines.done()


# ---------------------------------------------------------------------- plots
_BRAILLE = ((0x01, 0x08), (0x02, 0x10), (0x04, 0x20), (0x40, 0x80))


def braille_plot(series: Iterable[tuple[Iterable[tuple[float, float]], str]], t_end: float,
                 window_s: float, width: int, height: int, lo: float, hi: float,
                 scale: float = 1.0) -> list[Line]:
    """Plot (t, value × ``scale``) series, each in time order, into ``width`` × ``height``
    braille cells (2 × 4 dots each) over ``[t_end − window_s, t_end]`` and ``[lo, hi]``;
    returns the rows. Consecutive points in one pixel column are joined by a vertical run, so
    a column shows the span from its lowest to its highest point: that span is what is found
    per column (one pass over the points), then drawn. A cell takes the colour of the first
    series that put a dot in it, so list the estimate first."""
    pw, ph = 2 * width, 4 * height
    bits = [0] * (width * height)
    colour: list[str | None] = [None] * (width * height)
    t0 = t_end - window_s
    sx = (pw - 1) / window_s
    sy = (ph - 1) / (hi - lo) if hi > lo else 0.0
    for points, style in series:
        for px, (a, b) in _column_spans(points, t0, sx, lo, hi, sy, scale).items():
            half, cell = px % 2, px // 2
            for yy in range(a, b + 1):
                c = (yy // 4) * width + cell
                bits[c] |= _BRAILLE[yy % 4][half]
                if colour[c] is None:
                    colour[c] = style
    lines = _Lines()
    add = lines.add
    for j in range(height):
        row = j * width
        for i in range(width):
            add(chr(0x2800 + bits[row + i]), colour[row + i] or "")
        if j < height - 1:
            lines.newline()
    return lines.done()


def _column_spans(points: Iterable[tuple[float, float]], t0: float, sx: float, lo: float,
                  hi: float, sy: float, scale: float) -> dict[int, tuple[int, int]]:
    """Pixel column → (top, bottom) pixel row of the points from ``t0`` on."""
    cols: dict[int, tuple[int, int]] = {}
    get = cols.get
    for t, v in points:
        if t < t0:
            continue
        px = int((t - t0) * sx)
        v *= scale
        py = int((hi - (lo if v < lo else hi if v > hi else v)) * sy)
        span = get(px)
        if span is None:
            cols[px] = (py, py)
        elif py < span[0]:
            cols[px] = (py, span[1])
        elif py > span[1]:
            cols[px] = (span[0], py)
    return cols


_VALUE = operator.itemgetter(1)


def _extremes(ring) -> tuple[float, float]:
    """The least and the greatest value of a non-empty (t, value) ring."""
    values = list(map(_VALUE, ring))
    return min(values), max(values)


class PlotPanel(ModelWidget):
    """Live plots of roll, pitch (°) and altitude (m), estimate (cyan) against target (yellow),
    redrawn at a few Hz (``every``): a pixel column is 0.18 s of a 20 s window."""

    sections = ("plots",)
    every, phase = SLOW_EVERY, SLOW_PHASE

    def __init__(self, model: TelemetryModel, window_s: float = 20.0, **kw):
        super().__init__(model, **kw)
        self.window_s = window_s

    def build(self) -> list[Line]:
        m = self.model
        rows = max(self.size.height // 3 - 1, 1)
        w = max(self.size.width, 8)
        t_end = max((r[-1][0] for r in m.plots.values() if r), default=0.0)
        out: list[Line] = []
        for name, est, tgt, scale, unit in (
                ("roll", "roll", "roll_target", DEG, "°"),
                ("pitch", "pitch", "pitch_target", DEG, "°"),
                ("alt", "alt", "alt_target", 1.0, "m")):
            e, g = m.plots[est], m.plots[tgt]
            values = [v for ring in (e, g) if ring for v in _extremes(ring)]
            if unit == "°":
                span = max(10.0, max(map(abs, values), default=0.0) * scale * 1.2)
                lo, hi = -span, span
            else:
                lo = min(values, default=0.0) * scale
                hi = max(values, default=1.0) * scale
                pad = max((hi - lo) * 0.1, 0.5)
                lo, hi = lo - pad, hi + pad
            cur = e[-1][1] * scale if e else None
            head = _Lines()
            head.add(f"{name:<5}", "bold")
            head.add(f" {_fmt(cur, '+.1f')}{unit}", "#00d7ff")
            if g:
                head.add(f"  tgt {g[-1][1] * scale:+.1f}{unit}", "#ffd000")
            head.add(f"   [{lo:+.0f} … {hi:+.0f}]", "dim")
            out.extend(head.done())
            out.extend(braille_plot([(e, "#00d7ff"), (g, "#ffd000")], t_end, self.window_s, w,
                                    rows, lo, hi, scale))
        return out


class KeyBar(Widget):
    """The keys, one line, the emergency stop first so that no terminal width hides it."""

    DEFAULT_CSS = "KeyBar { height: 1; background: #1c2630; }"

    def __init__(self, keys: tuple[tuple[str, str], ...], **kw):
        super().__init__(**kw)
        self.keys = keys

    def render(self) -> Text:
        t = Text(no_wrap=True, overflow="crop")
        t.append(" SPACE E-STOP ", style="bold white on #d70000")
        for key, what in self.keys:
            t.append(f" {key}", style="bold #ffd000")
            t.append(f" {what}", style="#c0c0c0")
        return t


class MessageLog(ModelWidget):
    """STATUSTEXT and COMMAND_ACK, newest first, coloured by severity (received text is made
    safe by the telemetry model and drawn as segments: never parsed as markup)."""

    sections = ("log",)

    def build(self) -> list[Line]:
        lines = _Lines()
        n = max(self.size.height, 1)
        w = max(self.size.width, 2)
        for k, e in enumerate(list(self.model.log)[:n]):
            style = "bold red" if e.severity <= 3 else "#ffaf00" if e.severity == 4 else ""
            text = e.text if len(e.text) <= w else e.text[:w - 1] + "…"
            lines.add(text, style)
            if k < n - 1:
                lines.newline()
        if not self.model.log:
            lines.add("no messages", "dim")
        return lines.done()
