"""Shared helpers for the console tests: real pymavlink messages, a manual clock, a UDP peer."""

from __future__ import annotations

import asyncio
import inspect

import mavhil  # noqa: F401  (MAVLINK20 before pymavlink)
import pytest
from gcs_helpers import Feed, ManualClock


@pytest.fixture
def clock():
    return ManualClock()


@pytest.fixture
def feed():
    return Feed()


@pytest.hookimpl(tryfirst=True)
def pytest_pyfunc_call(pyfuncitem):
    """Run ``async def`` tests with asyncio.run (no async plugin is installed)."""
    if inspect.iscoroutinefunction(pyfuncitem.obj):
        args = {a: pyfuncitem.funcargs[a] for a in pyfuncitem._fixtureinfo.argnames}
        asyncio.run(pyfuncitem.obj(**args))
        return True
    return None

