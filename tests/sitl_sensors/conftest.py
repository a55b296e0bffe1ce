"""Fixtures for the sensor tests (helpers live in sensor_helpers.py)."""

from __future__ import annotations

import pytest

from mavhil.airframe import load_airframe


@pytest.fixture(scope="session")
def quad():
    return load_airframe("quad-1250")
