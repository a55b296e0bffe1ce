"""Files the command line writes (a chart, a parameter file): checked before anything flies or
is read, so that a path that cannot be written is a one-line error naming the flag, not a
traceback after the work is done (and its result lost).

A chart's name gets ``.png`` when it has no suffix, as matplotlib would give it, so that what
the command says it wrote is the file that is there.
"""

from __future__ import annotations

from pathlib import Path

from mavhil.errors import ConfigError

__all__ = ["output_file", "output_png"]


def output_file(path: str, field: str) -> str:
    """``path`` if a file can be created there: its folder exists and it is not a folder;
    else a ConfigError naming ``path`` and ``field`` (the flag without its dashes)."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(path, field, "is a directory, not a file")
    if not p.parent.is_dir():
        raise ConfigError(path, field, f"folder {p.parent} does not exist")
    return path


def output_png(path: str, field: str) -> str:
    """:func:`output_file` for a chart (an error names the path as given); ``NAME`` without
    a suffix becomes ``NAME.png``."""
    output_file(path, field)
    return path if Path(path).suffix else f"{path}.png"
