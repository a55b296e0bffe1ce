"""The console's widgets. They only draw the telemetry and pilot models (attributes down) and
post messages for what the user did (messages up); none imports pymavlink.

Each widget names the model sections it draws (``sections``); the app's refresh tick compares
their revision counters and calls ``refresh()`` only on widgets whose data changed.
"""

from __future__ import annotations

import math
from typing import Iterable

from rich.text import Text
from textual.message import Message
from textual.strip import Strip
from textual.widget import Widget

from gcs.pilot import PilotInput
from gcs.telemetry import TelemetryModel

__all__ = [
    "ModelWidget",
    "AttitudePanel",
    "StateBanner",
    "TiltPad",
    "MotorBars",
    "LinkPanel",
    "PlotPanel",
    "MessageLog",
    "braille_plot",
]

SKY = "#2f6fb0"
GROUND = "#7a4a1e"
DEG = 180.0 / math.pi


class _Runs:
    """Builds a Text from (chars, style) pieces, merging neighbours of equal style: far fewer
    spans and segments for Textual to compose than one per cell."""

    __slots__ = ("text", "_buf", "_style")

    def __init__(self, text: Text | None = None):
        self.text = text if text is not None else Text(no_wrap=True, overflow="crop")
        self._buf: list[str] = []
        self._style = ""

    def add(self, chars: str, style: str = "") -> None:
        if style != self._style:
            self.flush()
            self._style = style
        self._buf.append(chars)

    def flush(self) -> None:
        if self._buf:
            self.text.append("".join(self._buf), style=self._style or None)
            self._buf = []

    def done(self) -> Text:
        self.flush()
        return self.text


def _fmt(v: float | None, fmt: str, scale: float = 1.0) -> str:
    return "—" if v is None else format(v * scale, fmt)


class LineWidget(Widget):
    """Draws a rich ``Text`` from ``build()`` through Textual's line API: the text is turned
    into strips once per ``refresh()`` and each line is served from that cache. This skips
    Textual's Content conversion, several times cheaper than ``render()`` for dense drawings."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self._strips: list[Strip] | None = None
        self._blank = Strip.blank(0)

    def build(self) -> Text:
        raise NotImplementedError

    def render(self) -> Text:  # for snapshot/export paths that ask for it
        return self.build()

    def refresh(self, *args, **kw):
        self._strips = None
        return super().refresh(*args, **kw)

    def on_resize(self, event) -> None:
        self._strips = None

    line_api = True

    def render_line(self, y: int) -> Strip:
        if not self.line_api:
            return super().render_line(y)
        strips = self._strips
        if strips is None:
            width = self.size.width
            base = self.rich_style
            text = self.build()
            console = self.app.console
            strips = [Strip(list(line.render(console, end=""))).crop_extend(0, width, None)
                      .apply_style(base) for line in text.split("\n", allow_blank=True)]
            self._blank = Strip.blank(width, base)
            self._strips = strips
        if y < len(strips):
            return strips[y]
        return self._blank


class ModelWidget(LineWidget):
    """A widget that draws part of the telemetry model; ``sections`` name what it depends on."""

    sections: tuple[str, ...] = ()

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
def horizon(width: int, height: int, roll: float, pitch: float,
            target: tuple[float, float] | None = None, pitch_full: float = math.pi / 4) -> Text:
    """An artificial horizon ``width`` × ``height`` cells drawn with half blocks ("▀": the top
    pixel in the foreground colour, the bottom one in the background), two pixels per cell, so
    pixels are about square. A pixel at (u right, v up), unit = half the height, is sky when
    ``v cos φ − u sin φ > −θ / pitch_full`` (the horizon rotates against the roll and drops as
    the nose comes up). The target attitude's horizon is dotted in yellow; the aircraft symbol
    sits fixed in the middle."""
    h2 = 2 * height
    c, s = math.cos(roll), math.sin(roll)
    off = -pitch / pitch_full
    if target is not None:
        tc, ts = math.cos(target[0]), math.sin(target[0])
        toff = -target[1] / pitch_full
    runs = _Runs()
    add = runs.add
    mid = width // 2
    for j in range(height):
        for i in range(width):
            u = (i - width / 2 + 0.5) / height
            v_top = (height - 2 * j - 0.5) / height
            v_bot = (height - 2 * j - 1.5) / height
            top = SKY if v_top * c - u * s > off else GROUND
            bot = SKY if v_bot * c - u * s > off else GROUND
            ch, fg = "▀", top
            if target is not None:
                vt = v_top * tc - u * ts - toff
                vb = v_bot * tc - u * ts - toff
                if vt > 0 >= vb or vb > 0 >= vt:
                    ch, fg = "•", "#ffd000"
            if j == height // 2 and abs(i - mid) <= 4:
                if i == mid:
                    ch, fg = "◆", "white"
                elif abs(i - mid) >= 2:
                    ch, fg = "━", "white"
            add(ch, f"{fg} on {bot}")
        if j < height - 1:
            add("\n", "")
    return runs.done()


class AttitudePanel(ModelWidget):
    """Artificial horizon (estimate and target), heading, altitude, climb and battery."""

    sections = ("attitude", "position", "battery")
    DEFAULT_CSS = "AttitudePanel { height: 13; }"

    def build(self) -> Text:
        m = self.model
        w = max(self.size.width - 27, 10)
        h = max(self.size.height, 3)
        tgt = None
        if m.target_roll is not None and m.target_pitch is not None:
            tgt = (m.target_roll, m.target_pitch)
        hz = horizon(w, h, m.roll, m.pitch, tgt)
        heading = (m.yaw * DEG) % 360.0
        lines = [
            ("", "    est     tgt"),
            ("roll ", f"{m.roll * DEG:6.1f}° {_fmt(m.target_roll, '6.1f', DEG):>6}°"),
            ("pitch", f"{m.pitch * DEG:6.1f}° {_fmt(m.target_pitch, '6.1f', DEG):>6}°"),
            ("yaw  ", f"{m.yaw * DEG:6.1f}° {_fmt(m.target_yaw, '6.1f', DEG):>6}°"),
            ("", ""),
            ("HDG  ", f"{heading:5.0f}° {_compass(heading)}"),
            ("ALT  ", f"{_fmt(m.altitude, '6.2f')} m"),
            ("  tgt", f"{_fmt(m.altitude_target, '6.2f')} m"),
            ("CLIMB", f"{_fmt(m.climb, '+6.2f')} m/s"),
            ("", ""),
            ("BATT ", f"{_fmt(m.voltage, '5.2f')} V {_fmt(m.battery_pct, '3.0f')} %"),
        ]
        out = Text(no_wrap=True, overflow="crop")
        rows = hz.split("\n")
        for j in range(h):
            if j < len(rows):
                out.append_text(rows[j])
            label, value = lines[j] if j < len(lines) else ("", "")
            out.append("  ")
            out.append(label, style="bold")
            style = ""
            if label.startswith("BATT") and m.battery_pct is not None and m.battery_pct < 20:
                style = "bold red"
            out.append(" " + value, style=style)
            if j < h - 1:
                out.append("\n")
        return out


def _compass(deg: float) -> str:
    return ("N", "NE", "E", "SE", "S", "SW", "W", "NW")[int((deg + 22.5) // 45) % 8]


class StateBanner(ModelWidget):
    """ARMED / DISARMED and the mode, large and coloured (CSS classes ``armed``/``disarmed``,
    ``estop`` while an emergency stop is pending)."""

    sections = ("state",)
    line_api = False  # rarely redrawn; needs content-align
    DEFAULT_CSS = "StateBanner { height: 5; content-align: center middle; text-style: bold; }"

    def __init__(self, model: TelemetryModel, **kw):
        super().__init__(model, **kw)
        self.estop = False

    def build(self) -> Text:
        m = self.model
        self.set_class(m.armed, "armed")
        self.set_class(not m.armed, "disarmed")
        self.set_class(self.estop, "estop")
        word = "A R M E D" if m.armed else "D I S A R M E D"
        t = Text(justify="center")
        t.append(word + "\n", style="bold")
        t.append(m.mode if m.have_heartbeat else "no vehicle")
        if self.estop:
            t.append("\nEMERGENCY STOP", style="bold blink")
        return t


# ---------------------------------------------------------------------- pilot input
class TiltPad(LineWidget):
    """The commanded tilt as a dot in a circle (full stick on the rim), with the yaw and the
    thrust/climb commands beside it. Drag with the mouse to set the tilt directly."""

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

    def dirty(self) -> bool:
        p = self.pilot
        now = (p.manual_control(), p.target_x, p.target_y, self.board_warning)
        if now != self._seen:
            self._seen = now
            return True
        return False

    def _geometry(self) -> tuple[int, int, float, float]:
        h = max(self.size.height - 2, 5)
        ry = (h - 1) / 2
        rx = ry * 2.0  # cells are about twice as tall as wide
        return h, int(2 * rx + 1), rx, ry

    def build(self) -> Text:
        p = self.pilot
        h, w, rx, ry = self._geometry()
        cx, cy = rx, ry
        x, y = p.tilt
        dot_i = int(round(cx + y * rx))
        dot_j = int(round(cy - x * ry))
        tgt_i = int(round(cx + p.target_y * rx))
        tgt_j = int(round(cy - p.target_x * ry))
        mx, my, mz, mr = p.manual_control()
        runs = _Runs()
        add = runs.add
        zrows = int(round(p.z * (h - 1)))
        for j in range(h):
            for i in range(w):
                du, dv = (i - cx) / rx, (j - cy) / ry
                r = math.hypot(du, dv)
                if i == dot_i and j == dot_j:
                    add("●", "bold #00ff66")
                elif i == tgt_i and j == tgt_j:
                    add("○", "#888888")
                elif abs(r - 1.0) < 0.5 / ry:
                    add("·", "#5f87af")
                elif abs(r - p.config.max_tilt) < 0.5 / ry:
                    add("·", "#444444")
                elif i == int(cx) and j == int(cy):
                    add("+", "#5f87af")
                else:
                    add(" ", "")
            # thrust bar on the right, bottom up
            filled = (h - 1 - j) < zrows
            add("  ", "")
            add("█" if filled else "░", "#ffaf00" if filled else "#444444")
            if j < h - 1:
                add("\n", "")
        out = runs.done()
        out.append("\n")
        yaw_w = w
        pos = int(round((p.r + 1.0) / 2.0 * (yaw_w - 1)))
        bar = ["─"] * yaw_w
        bar[yaw_w // 2] = "┼"
        bar[pos] = "▲"
        out.append("".join(bar), style="#af87ff")
        out.append("\n")
        label = f"x{mx:+5d} y{my:+5d} z{mz:4d} r{mr:+5d}"
        if self.board_warning:
            out.append("BOARD LOST — centred", style="bold red")
        else:
            out.append(label)
        return out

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
class MotorBars(ModelWidget):
    """Motor outputs 0..1 as bars (tilt servos −1..1 after the rotors on a tri-rotor)."""

    sections = ("motors",)

    def build(self) -> Text:
        m = self.model.motors
        out = Text(no_wrap=True, overflow="crop")
        if not m:
            out.append("no motor outputs", style="dim")
            return out
        w = max(self.size.width - 12, 4)
        for k, v in enumerate(m):
            n = int(round(min(max(v, 0.0), 1.0) * w))
            style = "#00d75f" if v < 0.85 else "#ff5f00"
            out.append(f"M{k + 1} ")
            out.append("█" * n, style=style)
            out.append("░" * (w - n), style="#3a3a3a")
            out.append(f" {v * 100:4.0f}%")
            if k < len(m) - 1:
                out.append("\n")
        return out


class LinkPanel(ModelWidget):
    """Link health: RTT, loss, rates, bytes/s, signing, the companion's loop time; CSS classes
    ``amber``/``red``, and "LINK LOST" after 1 s of silence."""

    sections = ("link", "values")

    def __init__(self, model: TelemetryModel, clock, **kw):
        super().__init__(model, **kw)
        self.clock = clock
        self.level = "ok"

    def dirty(self) -> bool:  # time-dependent: always redraw when asked
        return True

    def build(self) -> Text:
        h = self.model.link(self.clock())
        self.level = h.level
        self.set_class(h.level == "amber", "amber")
        self.set_class(h.level == "red", "red")
        out = Text(no_wrap=True, overflow="crop")
        if h.lost:
            out.append("LINK LOST", style="bold white on red")
            out.append(f"  silent {h.silence_s:.1f} s\n" if math.isfinite(h.silence_s)
                       else "  nothing heard\n")
        else:
            out.append("link ", style="bold")
            out.append(h.level.upper(), style={"ok": "bold green", "amber": "bold #ffaf00",
                                                "red": "bold red"}[h.level])
            out.append("\n")
        rtt = "—" if h.rtt_s is None else f"{h.rtt_s * 1000:.1f} ms"
        out.append(f"RTT {rtt}   loss {h.loss_pct:.1f} %\n")
        out.append(f"{h.bytes_per_s / 1000:.1f} kB/s  {'signed' if h.signed else 'unsigned'}\n")
        vals = self.model.values
        for key in ("loop_ms", "loop", "latency_ms", "latency"):
            if key in vals:
                out.append(f"{key} {vals[key]:.2f}\n")
        for name, hz in sorted(h.rates_hz.items(), key=lambda kv: -kv[1])[:8]:
            out.append(f"{name[:17]:<17} {hz:5.1f} Hz\n", style="dim")
        return out


# ---------------------------------------------------------------------- plots
_BRAILLE = ((0x01, 0x08), (0x02, 0x10), (0x04, 0x20), (0x40, 0x80))


def braille_plot(series: Iterable[tuple[Iterable[tuple[float, float]], str]], t_end: float,
                 window_s: float, width: int, height: int, lo: float, hi: float) -> Text:
    """Plot (t, value) series into ``width`` × ``height`` braille cells (2 × 4 dots each) over
    ``[t_end − window_s, t_end]`` and ``[lo, hi]``. A cell takes the colour of the first series
    that put a dot in it, so list the estimate first."""
    pw, ph = 2 * width, 4 * height
    bits = [0] * (width * height)
    colour: list[str | None] = [None] * (width * height)
    t0 = t_end - window_s
    sx = (pw - 1) / window_s
    sy = (ph - 1) / (hi - lo) if hi > lo else 0.0
    for points, style in series:
        prev = None
        for t, v in points:
            if t < t0:
                continue
            px = int((t - t0) * sx)
            py = int((hi - min(max(v, lo), hi)) * sy)
            if prev is not None and prev[0] == px:  # fill vertical runs within one column
                a, b = sorted((prev[1], py))
                ys = range(a, b + 1)
            else:
                ys = (py,)
            for yy in ys:
                c = (yy // 4) * width + px // 2
                bits[c] |= _BRAILLE[yy % 4][px % 2]
                if colour[c] is None:
                    colour[c] = style
            prev = (px, py)
    runs = _Runs()
    add = runs.add
    for j in range(height):
        row = j * width
        for i in range(width):
            add(chr(0x2800 + bits[row + i]), colour[row + i] or "")
        if j < height - 1:
            add("\n", "")
    return runs.done()


class PlotPanel(ModelWidget):
    """Live plots of roll, pitch (°) and altitude (m), estimate (cyan) against target (yellow)."""

    sections = ("plots",)

    def __init__(self, model: TelemetryModel, window_s: float = 20.0, **kw):
        super().__init__(model, **kw)
        self.window_s = window_s

    def build(self) -> Text:
        m = self.model
        rows = max(self.size.height // 3 - 1, 1)
        w = max(self.size.width, 8)
        t_end = max((r[-1][0] for r in m.plots.values() if r), default=0.0)
        out = Text(no_wrap=True, overflow="crop")
        for k, (name, est, tgt, scale, unit) in enumerate((
                ("roll", "roll", "roll_target", DEG, "°"),
                ("pitch", "pitch", "pitch_target", DEG, "°"),
                ("alt", "alt", "alt_target", 1.0, "m"))):
            e = [(t, v * scale) for t, v in m.plots[est]]
            g = [(t, v * scale) for t, v in m.plots[tgt]]
            vals = [v for _, v in e] + [v for _, v in g]
            if unit == "°":
                span = max(10.0, max((abs(v) for v in vals), default=0.0) * 1.2)
                lo, hi = -span, span
            else:
                lo = min(vals, default=0.0)
                hi = max(vals, default=1.0)
                pad = max((hi - lo) * 0.1, 0.5)
                lo, hi = lo - pad, hi + pad
            cur = e[-1][1] if e else None
            out.append(f"{name:<5}", style="bold")
            out.append(f" {_fmt(cur, '+.1f')}{unit}", style="#00d7ff")
            if g:
                out.append(f"  tgt {g[-1][1]:+.1f}{unit}", style="#ffd000")
            out.append(f"   [{lo:+.0f} … {hi:+.0f}]\n", style="dim")
            plot = braille_plot([(e, "#00d7ff"), (g, "#ffd000")], t_end, self.window_s, w, rows,
                                lo, hi)
            out.append_text(plot)
            if k < 2:
                out.append("\n")
        return out


class MessageLog(ModelWidget):
    """STATUSTEXT and COMMAND_ACK, newest first, coloured by severity."""

    sections = ("log",)

    def build(self) -> Text:
        out = Text(no_wrap=True, overflow="ellipsis")
        n = max(self.size.height, 1)
        for k, e in enumerate(list(self.model.log)[:n]):
            style = "bold red" if e.severity <= 3 else "#ffaf00" if e.severity == 4 else ""
            out.append(e.text, style=style)
            if k < n - 1:
                out.append("\n")
        if not self.model.log:
            out.append("no messages", style="dim")
        return out
