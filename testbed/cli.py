"""``mavhil`` — the command line: one subcommand per program, each loaded lazily.

``mavhil sitl`` must not import Textual, and ``mavhil gcs`` need not import the physics, so each
subcommand names the module that defines it; a module is imported only when its subcommand
runs. A subcommand module provides ``add_arguments(parser)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from mavhil.errors import ConfigError, LinkError

__all__ = ["main", "SUBCOMMANDS"]

# name → (module, one-line help). Only subcommands that work are listed here.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "up": ("testbed.up", "plant and companion in the background, the console in front"),
    "sitl": ("sitl.cli", "the plant: physics, sensors, radio emulation, MAVLink endpoint"),
    "companion": ("companion.cli", "the brain: estimation, control, allocation, modes, failsafes"),
    "gcs": ("gcs.cli", "the pilot console (Textual): fly by tilt, telemetry, parameters"),
    "fly": ("testbed.fly_cli", "a scripted, deterministic flight scored against its criteria"),
    "latency": ("testbed.latency_cli", "sweep a radio impairment: where the loop degrades"),
    "campaign": ("testbed.campaign_cli", "fly thousands of scored flights over the envelope, on "
                                         "Dask; report"),
    "tune": ("testbed.tune_cli", "search a control law's gains over a small campaign; write "
                                 "a parameter file"),
    "airframes": ("testbed.airframes_cli", "list the bundled airframes and their key figures"),
    "modes": ("testbed.modes_cli", "the flight modes and their numbers for other ground stations"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mavhil",
        description="MAVLink hardware-in-the-loop stack for multirotors: plant (sitl), "
                    "companion and pilot console (gcs).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, summary) in SUBCOMMANDS.items():
        sub.add_parser(name, help=summary, description=summary, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] not in SUBCOMMANDS:
        args = parser.parse_args(argv)  # prints help / errors for unknown commands
        parser.print_help()
        return 2
    name = argv[0]
    module_name, summary = SUBCOMMANDS[name]
    module = importlib.import_module(module_name)
    sub = argparse.ArgumentParser(prog=f"mavhil {name}", description=summary,
                                  formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    module.add_arguments(sub)
    args = sub.parse_args(argv[1:])
    try:
        return int(module.run(args) or 0)
    except (ConfigError, LinkError) as exc:
        print(f"mavhil {name}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mavhil {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
