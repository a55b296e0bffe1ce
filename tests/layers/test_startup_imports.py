"""What the programs' start-up imports: none of the heavy modules a flight may never need.

``mavhil companion --help`` and ``import companion.node`` (every companion start, every test
process, every flight a campaign starts) must not wait for filterpy and scipy.stats (0.75–1.4 s
on the project's machine: issue 17): the estimators and the LQR law import them when one is
built (companion/registry.py resolves the names on first use), and nothing here imports a
compiler (numba). Checked in a fresh interpreter, by what it holds in ``sys.modules``."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("scipy", "filterpy", "numba", "textual", "matplotlib")
HELP = ("from testbed.cli import main\ntry:\n    main(['companion', '--help'])\n"
        "except SystemExit:\n    pass")


def loaded_after(code: str, heavy=HEAVY) -> list[str]:
    """The modules of ``heavy`` a fresh interpreter holds after running ``code``: a top-level
    package's name stands for the package and its modules."""
    probe = (f"{code}\nimport json, sys\nheavy = {tuple(heavy)!r}\n"
             "print(json.dumps(sorted({h for h in heavy for m in sys.modules\n"
             "                         if m == h or m.startswith(h + '.')})))")
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("code", [
    "import companion.node",
    "import companion.cli",
    HELP,
])
def test_companion_start_up_imports_nothing_heavy(code):
    assert loaded_after(code) == []


def test_companion_help_imports_no_stack_and_no_numpy():
    """``--help`` builds the argument parser only: the stack (and numpy) when a node is built."""
    assert loaded_after(HELP, ("numpy", "companion.flight", "companion.node")) == []


def test_the_node_imports_no_part_of_the_stack():
    """The node does I/O only; the stack it flies is built by companion/assembly.py."""
    assert loaded_after("import companion.node", ("companion.flight", "companion.control",
                                                  "companion.estimators",
                                                  "companion.allocation")) == []


@pytest.mark.parametrize("code", [
    "import sitl.cli",
    "from testbed.cli import main\ntry:\n    main(['sitl', '--help'])\nexcept SystemExit:\n    pass",
])
def test_plant_start_up_imports_no_compiler(code):
    """numba (sitl/jit.py) is imported when a plant builds its flight loop, not before."""
    assert loaded_after(code) == []


def test_the_probe_sees_a_heavy_import():
    """Not vacuous: building the EKF does import filterpy and scipy."""
    code = ("from companion import registry\nfrom mavhil.airframe import load_airframe\n"
            "registry.make_estimator('ekf', load_airframe('quad-1250'))")
    assert {"scipy", "filterpy"} <= set(loaded_after(code))
