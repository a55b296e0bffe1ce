"""Shared by the campaign tests: one embedded Dask LocalCluster for the module that asks for
it, and no Dask thread left behind after a module (the small campaign they fly is
tests/helpers/campaign_files.py)."""

from __future__ import annotations

import threading

import pytest

import mavhil  # noqa: F401  (MAVLINK20=1 before pymavlink)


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
