"""The companion's parameter file (``--params``): saved whole and atomically, loaded whole or not
at all, and a bad one never stops a flight.

Format: TOML, the header line ``# mavhil …``, one ``NAME = value`` a line in table order, then
the end line ``# end: N parameters``, written last, N the number of lines above it. A file
mavhil wrote (its header) that parses but lacks that line, or whose N is not the number of
values it holds, is *incomplete* (a write cut short leaves a file that may still parse: 26 of
48 keys) and is never loaded. A file written by hand (no such header) needs no end line; if it
has one, its N is checked too. A complete file may hold fewer parameters than the stack flies
(one written by hand, or by a stack with fewer): those keep their defaults. Every value must
be a parameter this stack has, a number (not a boolean), finite and within its range
(companion/params.py), or the whole file is refused: a file is checked through before any
value of it is set, so it is never half loaded.

Saving (:meth:`ParamFile.save`): the text goes to a temporary file in the same folder, flushed
and fsynced, renamed over the file (``os.replace``: a reader sees the old file or the new one,
never a part), and the folder fsynced so the rename survives a power cut; then the same again
to ``NAME.bak``, the last good copy. A save that fails (the folder gone or read-only, a
directory at the path, the disk full) leaves the old file as it was and raises nothing: it
returns the problem, for the caller to report; the values stay in force in memory.

Loading at start-up (:meth:`ParamFile.load`):

- no file: nothing to load, the defaults stand (a first run);
- a path that is a directory, or in a folder that does not exist: ``ConfigError`` naming the
  path (it could never be saved — a mistake in the command line, refused before the flight);
- a bad file (unreadable, not UTF-8, not TOML, incomplete, a wrong name, type or value): each
  problem is returned naming the file and the field, and the last good copy ``NAME.bak`` is
  loaded if it is good, else the defaults stand. The bad file is left as it is until the first
  save, which moves it aside to ``NAME.bad`` first (and logs so), so that what it held is
  never destroyed.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import stat
import tempfile
import tomllib
from pathlib import Path

from companion.params import ParamError, ParamTable
from mavhil.errors import ConfigError

__all__ = ["ParamFile", "END_LINE"]

log = logging.getLogger(__name__)
HEADER = "# mavhil companion parameters"
#: the last line of a complete file; ``{n}`` the number of parameters in it
END_LINE = "# end: {n} parameters"
_END = re.compile(r"# end: (\d+) parameters?")
_OURS = "# mavhil"  # how every file mavhil writes begins (HEADER; testbed/tune.py's)


def _fsync_dir(folder: Path) -> None:
    """fsync a folder, so that a rename in it is on disk (where the platform allows it)."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_atomic(path: Path, text: str) -> None:
    """``text`` into ``path`` whole or not at all (the module docstring); OSError on failure,
    the old file untouched and no temporary file left."""
    folder = path.parent
    try:
        mode = stat.S_IMODE(path.stat().st_mode)
    except OSError:
        mode = 0o644
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(folder)


def _os_problem(exc: OSError) -> str:
    if isinstance(exc, IsADirectoryError):
        return "is a directory, not a file"
    if isinstance(exc, FileNotFoundError):
        return "its folder does not exist"
    return (exc.strerror or str(exc)).lower()


class ParamFile:
    """The parameter file at ``path`` and its last good copy ``path.bak``."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.backup = self.path.with_name(self.path.name + ".bak")
        self.aside = self.path.with_name(self.path.name + ".bad")
        self.loaded_from: Path | None = None  # the file load() set the values from
        self._bad = False  # the file was bad at start-up: moved aside before the first save

    # ------------------------------------------------------------ saving

    @staticmethod
    def text(table: ParamTable) -> str:
        values = table.dump()
        lines = [HEADER] + [f"{n} = {v!r}" for n, v in values.items()]
        return "\n".join(lines + [END_LINE.format(n=len(values))]) + "\n"

    def save(self, table: ParamTable) -> str | None:
        """Write every parameter (the file, then its last good copy); None when both are
        written, else the problem ("PATH: is a directory, not a file")."""
        text = self.text(table)
        if self._bad:
            try:
                os.replace(self.path, self.aside)
            except FileNotFoundError:
                pass
            except OSError as exc:
                return f"{self.path}: could not move the bad file aside: {_os_problem(exc)}"
            else:
                log.warning("companion: %s was bad at start-up: moved aside to %s", self.path,
                            self.aside)
            self._bad = False
        for path in (self.path, self.backup):
            try:
                write_atomic(path, text)
            except OSError as exc:
                return f"{path}: {_os_problem(exc)}"
        return None

    # ------------------------------------------------------------ loading

    def check_path(self) -> None:
        """ConfigError when the path can never hold the file: a directory, or in a folder
        that does not exist."""
        source = str(self.path)
        if self.path.is_dir():
            raise ConfigError(source, "params", "is a directory, not a file")
        if not self.path.parent.is_dir():
            raise ConfigError(source, "params", f"folder {self.path.parent} does not exist")

    def read(self, path: Path, table: ParamTable) -> dict[str, float]:
        """The values the file at ``path`` holds, each checked (nothing set);
        ConfigError naming the file and the field for the first problem."""
        source = str(path)
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise ConfigError(source, "params", _os_problem(exc)) from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(source, "toml", f"not a text file (byte "
                                              f"{exc.object[exc.start]:#04x} at offset "
                                              f"{exc.start} is not UTF-8)") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(source, "toml", str(exc)) from None
        self._check_complete(text, data, source)
        values = {}
        for name, value in data.items():
            if name not in table.params:
                raise ConfigError(source, name, "unknown parameter")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(source, name, f"must be a number, got {value!r}")
            try:
                values[name] = table.check(name, float(value))
            except ParamError as exc:
                raise ConfigError(source, name, f"{value!r} {exc.problem}") from None
        return values

    @staticmethod
    def _check_complete(text: str, data: dict, source: str) -> None:
        lines = [line.strip() for line in text.splitlines() if line.strip()]
        end = _END.fullmatch(lines[-1]) if lines else None
        if end is None and lines and not lines[0].startswith(_OURS):
            return  # written by hand: nothing says how long it should be
        if end is None:
            raise ConfigError(source, "end", f"no end line ({END_LINE.format(n='N')}): "
                                             f"incomplete, a write cut short?")
        if int(end.group(1)) != len(data):
            raise ConfigError(source, "end", f"says {end.group(1)} parameters, holds "
                                             f"{len(data)}: incomplete")

    def load(self, table: ParamTable) -> list[str]:
        """Load the file into ``table`` (the module docstring); the problems found, each one
        line naming the file and the field ([] when the file was good or absent).
        ConfigError for a path that can never hold the file."""
        self.check_path()
        if not self.path.exists():
            return []
        try:
            values = self.read(self.path, table)
        except ConfigError as exc:
            problems = [f"{exc}: not loaded"]
        else:
            self.loaded_from = self.path
            return self._apply(table, values, self.path)
        self._bad = True
        try:
            values = self.read(self.backup, table) if self.backup.exists() else None
        except ConfigError as exc:
            problems.append(f"{exc}: not loaded; the defaults are in force")
        else:
            if values is None:
                problems.append(f"no last good copy {self.backup}: the defaults are in force")
            else:
                self.loaded_from = self.backup
                problems += self._apply(table, values, self.backup)
                problems.append(f"loaded the last good copy {self.backup}")
        return problems

    @staticmethod
    def _apply(table: ParamTable, values: dict[str, float], path: Path) -> list[str]:
        """Set the checked ``values``; the problems of any their owner refused."""
        problems = []
        for name, value in values.items():
            try:
                table.set(name, value)
            except ParamError as exc:
                problems.append(f"{path}: {name}: {exc.problem}")
        return problems
