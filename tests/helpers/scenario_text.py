"""The scenario TOML the tests fly: an airborne start (``[initial]`` at ``altitude`` m in
``mode``), an airframe, the companion's estimator and law (the scenario defaults when not
given), a radio, and whatever tables the test adds after it (``extra``: timeline, disturbances,
criteria, scoring). One builder instead of a template per test module."""

from __future__ import annotations


def airborne(*, duration: float = 5.0, seed: int = 1, name: str | None = None,
             airframe: str = "quad-1250", vehicle: str = "", estimator: str | None = None,
             controller: str | None = None, link: str = "latency_ms = 20.0",
             altitude: float = 5.0, mode: str = "ALT_HOLD", pilot: tuple | None = None,
             extra: str = "") -> str:
    """The scenario as TOML text. ``vehicle``: more lines of the [vehicle] table; ``link``:
    the body of the [link] table; ``pilot`` (x, y, z, r): the sticks at the start."""
    lines = [] if name is None else [f'name = "{name}"']
    lines += [f"duration_s = {duration}", f"seed = {seed}",
              "[vehicle]", f'airframe = "{airframe}"', vehicle]
    if estimator is not None or controller is not None:
        lines.append("[companion]")
        lines += [f'estimator = "{estimator}"'] if estimator is not None else []
        lines += [f'controller = "{controller}"'] if controller is not None else []
    lines += ["[link]", link, "[initial]", f"position = [0.0, 0.0, {-float(altitude)}]",
              f'mode = "{mode}"']
    if pilot is not None:
        lines.append(f"pilot = [{', '.join(str(float(v)) for v in pilot)}]")
    return "\n".join(lines) + "\n" + extra
