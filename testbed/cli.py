"""``mavhil`` — the command line: one subcommand per program, each loaded lazily.

``mavhil sitl`` must not import Textual, and ``mavhil gcs`` need not import the physics, so each
subcommand names the module that defines it; a module is imported only when its subcommand
runs. A subcommand module provides ``add_arguments(parser)`` and ``run(args) -> int``.

A bad input ends in one line on stderr and exit status 2, never a traceback: a flag argparse
refuses (``mavhil sitl: argument --rate: …``), a setting or file refused (``ConfigError``:
``mavhil companion: FILE: FIELD: problem``) or a link that cannot be opened (``LinkError``).

Help: each flag's default is added to its help once (:class:`HelpFormatter`), not where the
help says its default itself or there is none. Signals: the programs without a terminal UI
(``SIGNALLED``: the plant, the companion, the scripted flights) take SIGTERM and SIGHUP as a
Ctrl-C, so a stopped or hung-up program closes its links and logs as on Ctrl-C. A module with
``EXIT_AT_ONCE`` (``mavhil up``) ends the process as soon as its ``run`` returns.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

from mavhil.errors import ConfigError, LinkError

__all__ = ["main", "SUBCOMMANDS", "HelpFormatter", "SIGNALLED", "UsageError",
           "program_parser"]

# name → (module, one-line help). Only subcommands that work are listed here.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "up": ("testbed.up", "plant and companion in the background, the console in front"),
    "sitl": ("sitl.cli", "the plant: physics, sensors, radio emulation, MAVLink endpoint"),
    "companion": ("companion.cli", "the brain: estimation, control, allocation, modes, failsafes"),
    "gcs": ("gcs.cli", "the pilot console (Textual): fly by tilt, telemetry, parameters"),
    "fly": ("testbed.fly_cli", "a scripted, deterministic flight scored against its criteria"),
    "log": ("testbed.log_cli", "review a flight from its tlogs: summary and plot"),
    "latency": ("testbed.latency_cli", "sweep a radio impairment: where the loop degrades"),
    "campaign": ("testbed.campaign_cli", "fly thousands of scored flights over the envelope, on "
                                         "Dask; report"),
    "tune": ("testbed.tune_cli", "search a control law's gains over a small campaign; write "
                                 "a parameter file"),
    "airframes": ("testbed.airframes_cli", "list the bundled airframes and their key figures"),
    "modes": ("testbed.modes_cli", "the flight modes and their numbers for other ground stations"),
}


#: the subcommands that take SIGTERM and SIGHUP as Ctrl-C (module docstring)
SIGNALLED = ("sitl", "companion", "fly", "latency")


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Adds "(default: …)" to a flag's help unless its help already says "default", or its
    default is nothing (None, False, an empty list)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        help_ = action.help or ""
        default = action.default
        if "default" in help_.lower() or default is None or default is False \
                or default == [] or default is argparse.SUPPRESS:
            return help_
        return super()._get_help_string(action)


def _interrupt(signum, frame):
    raise KeyboardInterrupt(signal.Signals(signum).name)


class UsageError(Exception):
    """A command line argparse refused: ``prog`` and argparse's ``message``."""

    def __init__(self, prog: str, message: str):
        super().__init__(f"{prog}: {message}")
        self.prog, self.message = prog, message


class _Parser(argparse.ArgumentParser):
    """argparse, but a refused command line is a UsageError (one line), not usage text."""

    def error(self, message: str):
        raise UsageError(self.prog, message)


def program_parser(name: str) -> tuple[argparse.ArgumentParser, object]:
    """The parser of ``mavhil NAME`` (its module's ``add_arguments``) and the module."""
    module_name, summary = SUBCOMMANDS[name]
    module = importlib.import_module(module_name)
    sub = _Parser(prog=f"mavhil {name}", description=summary,
                  formatter_class=HelpFormatter)
    module.add_arguments(sub)
    return sub, module


def _exit_now(status: int) -> None:
    """End the process now, its output flushed (a program that has closed what it opened and
    need not wait for the interpreter's teardown: ``EXIT_AT_ONCE`` in its module)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(status)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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
    try:
        if not argv or argv[0] not in SUBCOMMANDS:
            parser.parse_args(argv)  # prints help / refuses an unknown command
            parser.print_help()
            return 2
        name = argv[0]
        sub, module = program_parser(name)
        args = sub.parse_args(argv[1:])
    except UsageError as exc:
        print(exc, file=sys.stderr)
        return 2
    if name in SIGNALLED:
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, _interrupt)
    try:
        status = int(module.run(args) or 0)
        sys.stdout.flush()  # a reader gone (`| head`) raises here, into the handler below
        if getattr(module, "EXIT_AT_ONCE", False):
            _exit_now(status)
        return status
    except UsageError as exc:  # a child's command line, checked before it starts (mavhil up)
        print(f"mavhil {name}: {exc}", file=sys.stderr)
        return 2
    except (ConfigError, LinkError) as exc:
        print(f"mavhil {name}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mavhil {name}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `mavhil modes | head`: the reader has gone, as for any filter
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no flush error at exit
        return 141  # 128 + SIGPIPE, what a shell reports for a command a pipe ended


if __name__ == "__main__":
    from testbed import cli  # this module by its name, so that up.py's UsageError is ours

    sys.exit(cli.main())
