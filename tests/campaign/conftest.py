"""Shared by the campaign tests: a small campaign of short airborne hovers written to a
folder, and one embedded Dask LocalCluster for the module that asks for it."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)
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


@pytest.fixture(autouse=True, scope="module")
def no_thread_left_behind():
    """After each module: a LocalCluster's scheduler runs in this process, and Dask's offload
    executor keeps its thread for the life of the process. The lockstep flights over UDP fork
    their companion child only from a process with one thread (testbed/pipeline.py), so the
    tests after these would spawn it instead: end that thread, leaving a fresh executor
    (threads start on first use) in its place."""
    yield
    from concurrent.futures import ThreadPoolExecutor

    import distributed.utils as dask_utils

    if any(t.name.startswith("Dask-Offload") for t in threading.enumerate()):
        dask_utils._offload_executor.shutdown(wait=True)
        dask_utils._offload_executor = ThreadPoolExecutor(max_workers=1,
                                                          thread_name_prefix="Dask-Offload")


@pytest.fixture(scope="module")
def local_client():
    """A Dask client of an embedded LocalCluster (2 single-threaded worker processes on
    127.0.0.1), ended after the module."""
    from testbed.campaign.runner import cluster_client

    with cluster_client(workers=2) as client:
        yield client
