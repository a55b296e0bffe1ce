"""The parameter screen: every parameter with its value, unit, range, default and a modified
marker; search, edit, save to and load from a file.

The top line says how far the list is and the vehicle's state (ARMED / DISARMED and the
mode), so a pilot here still sees it. It is one screen for the app's life (installed once), so it opens any number of times and keeps
its search and cursor. What it shows comes from the telemetry model (the values, the state of
each PARAM_SET) and the metadata (gcs/params.py); the list is fetched by the app's
``ParamSync`` whether or not the screen is open, and its progress is shown at the top ("loading
12 of 50 …, asked again 2×"). Enter on a row puts the value in the edit field, selected, so a
typed or pasted value replaces it; enter sends it, if ``check_value`` passes (else the reason
shows under the field and nothing is sent). The state column follows the echo: awaiting it,
the value the vehicle confirmed (``echo 0.58 ✓``), or REFUSED with the value it kept. ``ctrl+s`` saves every
value to a file, ``ctrl+o`` loads one: each value checked, the ones that pass and differ sent,
the rest named. SPACE stays the emergency stop here too (the app takes it before any field).
"""

from __future__ import annotations

import math
from pathlib import Path

from rich.text import Text
from textual import on
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen, Screen
from textual.validation import ValidationResult, Validator
from textual.widgets import DataTable, Input, Static

from gcs.params import ParamMeta, check_value, read_params, save_params
from gcs.widgets import KeyBar
from mavhil.errors import ConfigError

__all__ = ["ParamScreen", "FilePrompt", "Modal", "COLUMNS"]

#: (key, heading, width): 78 cells with the cells' padding, so 80 columns show them all,
#: the echo of a PARAM_SET beside the value
COLUMNS = (("name", "name", 16), ("value", "value", 9), ("mod", "", 1), ("state", "echo", 14),
           ("unit", "unit", 6), ("range", "range", 11), ("default", "default", 7))
#: the range column's bounds: 3 significant digits fit its 11 cells (0.0126…5.26), where
#: 6 cut the upper bound off at 80 columns (0.012636…5.)
RANGE_DIGITS = ".3g"
KEYS = (("esc", "back"), ("enter", "edit/send"), ("/", "search"), ("^s", "save"),
        ("^o", "load"), ("^r", "reload"))


def _g(v: float | None) -> str:
    return "" if v is None or not math.isfinite(v) else f"{v:g}"


def same(a: float, b: float) -> bool:
    """Equal at float32 precision (PARAM_VALUE's)."""
    return abs(a - b) <= 1e-6 * max(1.0, abs(a), abs(b))


class ValueCheck(Validator):
    """The edit field's check: ``check_value`` for the parameter being edited."""

    def __init__(self, screen: "ParamScreen"):
        super().__init__()
        self.screen = screen

    def validate(self, value: str) -> ValidationResult:
        try:
            self.screen.checked(value)
        except ValueError as exc:
            return self.failure(str(exc))
        return self.success()


class Modal(ModalScreen):
    """A modal screen that closes once: ``close(result)`` dismisses it only while it is the
    screen on top and not closed yet, so a second key that was already on its way (two quick
    escapes, a double enter) does nothing rather than close what lies under it.

    The keys that close it are taken by the app as they come (``take_key``, called before the
    app hands a key to the screen): a key queued for a modal arrives after the one that closed
    it, so "y" then "p" typed quickly lost the "p" to the closing confirmation; taken by the
    app, the "y" closes it at once and the "p" goes to the screen under it. Only keys whose
    meaning needs no widget's state are taken (not enter in a list or a field: what was typed
    before it may still be on its way there)."""

    _dismissed = False  # (not _closed: that is the message pump's own)

    def close(self, result=None) -> None:
        if self._dismissed or self.app.screen is not self:
            return
        self._dismissed = True
        self.dismiss(result)

    def action_close(self) -> None:
        self.close(None)

    def take_key(self, key: str) -> bool:
        """True when ``key`` closed this modal (the app then hands it to no one)."""
        return False


class FilePrompt(Modal):
    """Asks for a file path (enter: that path; escape: None)."""

    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, title: str, path: str):
        super().__init__()
        self.title_text, self.path = title, path

    def compose(self) -> ComposeResult:
        with Vertical(id="file-prompt"):
            yield Static(Text(self.title_text), id="file-title")
            yield Input(value=self.path, id="file-path")

    @on(Input.Submitted)
    def _done(self, event: Input.Submitted) -> None:
        self.close(event.value.strip() or None)

    def action_cancel(self) -> None:
        self.close(None)

    def take_key(self, key: str) -> bool:
        if key == "escape":  # (enter stays the field's: it submits what it holds by then)
            self.close(None)
            return True
        return False


class ParamScreen(Screen):
    """See the module docstring."""

    BINDINGS = [Binding("escape", "back", "Back"),
                Binding("ctrl+r", "reload", "Reload"),
                Binding("ctrl+s", "save", "Save"),
                Binding("ctrl+o", "load", "Load"),
                Binding("slash", "search", "Search", show=False)]

    def __init__(self):
        super().__init__()
        self._seen: tuple = ()
        self._editing: str | None = None
        self._filter = ""
        self._ready = False

    def compose(self) -> ComposeResult:
        yield Static("", id="param-status")
        yield Input(placeholder="search parameters (/)", id="search")
        table = DataTable(id="params", cursor_type="row", zebra_stripes=True)
        for key, heading, width in COLUMNS:
            table.add_column(heading, key=key, width=width)
        yield table
        yield Static("", id="param-help")
        yield Input(placeholder="select a parameter and press enter to edit", id="edit",
                    validators=[ValueCheck(self)], validate_on=["changed", "submitted"])
        yield KeyBar(KEYS, id="param-keys")

    def on_mount(self) -> None:
        self._ready = True
        self.refresh_table(force=True)
        self.query_one(DataTable).focus()

    def on_screen_resume(self) -> None:
        self.refresh_table(force=True)

    # ------------------------------------------------------------ what it shows
    @property
    def model(self):
        return self.app.telemetry  # type: ignore[attr-defined]

    @property
    def meta(self) -> dict[str, ParamMeta]:
        return self.app.param_meta  # type: ignore[attr-defined]

    def refresh_table(self, force: bool = False) -> None:
        """Redraw what changed since the last call (the app's tick calls it while open)."""
        if not self._ready or not self.is_mounted:
            return
        model = self.model
        sync = self.app.param_sync  # type: ignore[attr-defined]
        seen = (model.rev["params"], model.rev["state"], self._filter, sync.retries)
        if not force and seen == self._seen:
            return
        self._seen = seen
        self._status(model, sync)
        table = self.query_one(DataTable)
        wanted = [p for p in model.sorted_params() if self._filter in p.name.lower()]
        keys = [p.name for p in wanted]
        if [str(k.value) for k in table.rows] != keys:
            table.clear()
            for p in wanted:
                table.add_row(*self._cells(p), key=p.name)
        else:
            for p in wanted:
                for (col, _, _), val in zip(COLUMNS, self._cells(p)):
                    table.update_cell(p.name, col, val)

    def _status(self, model, sync) -> None:
        have, of = sync.progress(model)
        status = self.query_one("#param-status", Static)
        if of is None:
            text = Text("loading parameters: waiting for the vehicle", style="bold #ffaf00")
            if sync.retries:
                text.append(f" (asked {sync.retries + 1}×)")
        elif have < of:
            text = Text(f"loading parameters: {have} of {of}", style="bold #ffaf00")
            if sync.retries:
                text.append(f" (asked again {sync.retries}×)")
        else:
            text = Text(f"{of} parameters", style="bold green")
            if self.meta:
                modified = sum(1 for p in model.params.values() if self._modified(p))
                text.append(f" · {modified} changed from default")
        if model.have_heartbeat:  # the vehicle's state stays in sight here too
            text.append("  vehicle ")
            text.append(f"{'ARMED' if model.armed else 'DISARMED'} {model.mode}",
                        style="bold white on #af0000" if model.armed else "bold green")
        status.update(text)

    def _modified(self, p) -> bool:
        m = self.meta.get(p.name)
        return m is not None and m.default is not None and math.isfinite(p.value) \
            and not same(p.value, m.default)

    def _cells(self, p) -> tuple:
        m = self.meta.get(p.name) or ParamMeta()
        if p.requested is not None:
            state = Text(f"sent {p.requested:g} …", style="#ffaf00")
        elif p.refused:
            state = Text(f"REFUSED, kept {p.value:g}", style="bold red")
        elif p.accepted:
            state = Text(f"echo {p.value:g} ✓", style="green")
        else:
            state = Text("")
        value = f"{p.value:g}" if math.isfinite(p.value) else "?"
        mod = Text("●", style="bold #ffd000") if self._modified(p) else Text("")
        return (Text(p.name), Text(value, style="bold" if mod else ""), mod, state,
                Text(m.unit), Text(m.range_text(RANGE_DIGITS)), Text(_g(m.default)))

    def _describe(self, name: str) -> Text:
        m = self.meta.get(name)
        t = Text(name, style="bold")
        if m is None:
            return t.append("  (no metadata: any finite value of its type)", style="dim")
        if m.description:
            t.append(f"  {m.description}")
        for label, value in (("unit", m.unit), ("range", m.range_text()),
                             ("default", _g(m.default))):
            if value:
                t.append(f"  {label} {value}", style="dim")
        return t

    # ------------------------------------------------------------ editing
    def checked(self, text: str) -> float:
        """The value ``text`` asks for the parameter being edited; ValueError when it may not
        be sent."""
        if self._editing is None:
            raise ValueError("select a parameter first")
        p = self.model.params.get(self._editing)
        return check_value(text, p.type if p is not None else 9, self.meta.get(self._editing))

    @on(Input.Changed, "#search")
    def _search(self, event: Input.Changed) -> None:
        self._filter = event.value.strip().lower()
        self.refresh_table(force=True)

    @on(Input.Submitted, "#search")
    def _search_done(self, event: Input.Submitted) -> None:
        self.query_one(DataTable).focus()

    @on(DataTable.RowHighlighted)
    def _highlight(self, event: DataTable.RowHighlighted) -> None:
        if event.row_key is not None and self._editing is None:
            self.query_one("#param-help", Static).update(self._describe(str(event.row_key.value)))

    @on(DataTable.RowSelected)
    def _edit(self, event: DataTable.RowSelected) -> None:
        name = str(event.row_key.value)
        p = self.model.params.get(name)
        if p is None:
            return
        self._editing = name
        edit = self.query_one("#edit", Input)
        edit.placeholder = f"new value for {name}"
        edit.value = f"{p.value:g}" if math.isfinite(p.value) else ""
        self.query_one("#param-help", Static).update(self._describe(name))
        edit.focus()  # the value selected: what is typed or pasted replaces it

    @on(Input.Changed, "#edit")
    def _check(self, event: Input.Changed) -> None:
        if self._editing is None:
            return
        result = event.validation_result
        help_ = self.query_one("#param-help", Static)
        if result is not None and not result.is_valid:
            help_.update(Text(" ".join(result.failure_descriptions), style="bold red"))
        else:
            help_.update(self._describe(self._editing))

    @on(Input.Submitted, "#edit")
    def _send(self, event: Input.Submitted) -> None:
        if self._editing is None:
            return
        try:
            value = self.checked(event.value)
        except ValueError as exc:
            self.query_one("#param-help", Static).update(
                Text(f"not sent: {exc}", style="bold red"))
            return
        self.app.param_set(self._editing, value)  # type: ignore[attr-defined]
        self._stop_editing()

    def _stop_editing(self) -> None:
        self._editing = None
        edit = self.query_one("#edit", Input)
        edit.placeholder = "select a parameter and press enter to edit"
        edit.clear()
        self.query_one(DataTable).focus()

    # ------------------------------------------------------------ actions
    def action_back(self) -> None:
        if self.app.screen is not self:
            return  # a second escape on its way after the first closed this screen
        if self._editing is not None or self.focused is self.query_one("#search"):
            self._stop_editing()
            return
        self.app.pop_screen()

    def action_search(self) -> None:
        self.query_one("#search", Input).focus()

    def action_reload(self) -> None:
        self.app.reload_params()  # type: ignore[attr-defined]

    def action_save(self) -> None:
        self.app.push_screen(FilePrompt("save every parameter to (enter: save, esc: cancel)",
                                        str(self.app.param_file)),  # type: ignore[attr-defined]
                             self._save)

    def action_load(self) -> None:
        self.app.push_screen(FilePrompt("load parameters from (enter: load and send, esc: "
                                        "cancel)", str(self.app.param_file)),  # type: ignore
                             self._load)

    def _save(self, path: str | None) -> None:
        if path is None:
            return
        values = [(p.name, p.value) for p in self.model.sorted_params()
                  if math.isfinite(p.value)]
        try:
            save_params(path, values)
        except OSError as exc:
            self.notify(f"not saved: {exc}", severity="error", markup=False)
            return
        self.app.param_file = Path(path)  # type: ignore[attr-defined]
        self.notify(f"saved {len(values)} parameters to {path}", markup=False)

    def _load(self, path: str | None) -> None:
        if path is None:
            return
        try:
            values = read_params(path)
        except ConfigError as exc:
            self.notify(f"not loaded: {exc}", severity="error", markup=False)
            return
        sent, refused = self.app.param_set_many(values)  # type: ignore[attr-defined]
        text = f"{path}: {len(sent)} sent, {len(values) - len(sent) - len(refused)} unchanged"
        if refused:
            text += f", {len(refused)} not sent: " + "; ".join(refused[:4])
        self.notify(text, severity="warning" if refused else "information", markup=False,
                    timeout=8)
