"""The campaign tests' small campaign: short airborne hovers and a campaign file of them,
written to a folder (a module of its own, not the folder's conftest.py: ``from conftest
import`` takes whichever folder's conftest pytest loaded last, so ``pytest tests/campaign
tests/latency`` could not import it)."""

from __future__ import annotations

from pathlib import Path

from scenario_text import airborne

HOVER_EXTRA = """
[[timeline]]
t = 0.2
action = "pilot"
x = 0.3
name = "tilt"
[[criteria]]
metric = "flight.crashed"
equals = false
[[criteria]]
metric = "tilt.tilt.rise_time_s"
max = 0.5
"""


def hover(duration: float) -> str:
    """The campaigns' base flight: a hover at 5 m with a tilt step at 0.2 s."""
    return airborne(name="hover", duration=duration, estimator="complementary",
                    controller="quaternion", pilot=(0, 0, 0.5, 0), extra=HOVER_EXTRA)

CAMPAIGN = """
name = "small"
seed = 7
seeds = {seeds}
[axes]
controller = ["quaternion", "pid"]
latency_ms = {latency}
[[family]]
name = "hover"
scenario = "hover.toml"
[[family]]
name = "heavy"
scenario = "hover.toml"
seeds = [4]
[family.axes]
mass_scale = {{ uniform = [0.9, 1.1] }}
"""


def write_campaign(folder: Path, *, duration: float = 0.8, seeds: int = 2,
                   latency: str = "[20.0, 60.0]", extra: str = "", criteria: str = "") -> Path:
    """The small campaign (2 controllers × 2 latencies × 2 seeds of ``hover``, and 2 × 2 × 1
    of ``heavy`` with a drawn mass error: 12 flights) in ``folder``, ``criteria`` added to
    the hover's; returns its path."""
    (folder / "hover.toml").write_text(hover(duration) + criteria)
    path = folder / "small.toml"
    path.write_text(CAMPAIGN.format(seeds=seeds, latency=latency) + extra)
    return path
