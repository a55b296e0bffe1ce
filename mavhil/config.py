"""Reading a program's ``--config`` TOML file: one place for the errors that name the file."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from mavhil.errors import ConfigError

__all__ = ["load_toml"]


def load_toml(path: str | Path, known: set[str] | dict[str, Any]) -> dict[str, Any]:
    """The file's table; ConfigError naming the file and the key for a missing file, bad TOML
    or a key not in ``known``."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(str(path), "config", "file not found") from None
    except OSError as exc:
        raise ConfigError(str(path), "config", exc.strerror or str(exc)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), "toml", str(exc)) from None
    for key in data:
        if key not in known or key == "config":
            raise ConfigError(str(path), key, f"unknown key (known: {', '.join(sorted(known))})")
    return data
