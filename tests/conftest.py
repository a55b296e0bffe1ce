"""Shared by every test: hypothesis draws the same examples on every run; no test writes the
user's own config folder (``mavhil up`` creates its signing key in ``$XDG_CONFIG_HOME/mavhil/``;
the children a test starts inherit this).

The suite keeps Python's bytecode cache on, as a user's Python has it, even where the
environment turns it off (PYTHONDONTWRITEBYTECODE, as this project's CI machine sets it): the
suite starts hundreds of Python processes (plants, companions, Dask workers, the command line),
and without the cache each compiles every module it imports from source, 0.2 s of a
companion's 0.4 s start on that machine.
"""

from __future__ import annotations

import os
import sys

import pytest
from hypothesis import settings

# every property test draws the same examples on every run (the project seeds every random
# thing): a case found once is a bug to fix, not a red CI run now and then
settings.register_profile("mavhil", derandomize=True, database=None)
settings.load_profile("mavhil")

os.environ.pop("PYTHONDONTWRITEBYTECODE", None)  # the children this suite starts
sys.dont_write_bytecode = False  # and this process, from the test modules on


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
