"""Shared by every test: no test writes the user's own config folder (``mavhil up`` creates its
signing key in ``$XDG_CONFIG_HOME/mavhil/``; the children a test starts inherit this)."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(autouse=True, scope="session")
def private_config_home(tmp_path_factory):
    """XDG_CONFIG_HOME: a folder of this test session's own, for the whole session."""
    before = os.environ.get("XDG_CONFIG_HOME")
    os.environ["XDG_CONFIG_HOME"] = str(tmp_path_factory.mktemp("xdg-config"))
    yield
    if before is None:
        os.environ.pop("XDG_CONFIG_HOME", None)
    else:
        os.environ["XDG_CONFIG_HOME"] = before
