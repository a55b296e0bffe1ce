"""``mavhil up``: the plant and the companion as child processes on loopback, the console in front.

The children are ``python -m testbed.cli sitl …`` and ``… companion …``; the console runs in
this process. **The session's folder** (``--log-dir``, else a new one named by the start time
under ``$XDG_STATE_HOME/mavhil/sessions``, printed at start) keeps the children's output
(``sitl.log``, ``companion.log``), the three programs' tlogs (``console.tlog``,
``companion.gcs.tlog`` and ``companion.vehicle.tlog``, ``sitl.tlog``: ``mavhil log`` reads
them), the parameter metadata the console shows (``params-meta.json``) and, with ``--params
FILE``, the companion loads that file at start and saves every PARAM_SET to it.

**Start-up.** The console waits (at most ``STARTUP_S``) until the companion's telemetry comes,
which needs both children up and talking; a child that exits meanwhile has its own words
printed here (its log's last lines) and ``up`` exits with its status, the console never shown.

**Stopping.** On quit, Ctrl-C, SIGTERM, SIGHUP (the terminal closed, ``tmux kill-session``) or
a child dying, every child is stopped (SIGTERM at once on a signal; else SIGINT, then SIGTERM,
then SIGKILL, each with a deadline), and the reason printed. Each child runs in its own session
(a Ctrl-C is ``up``'s to pass on) and is told by the kernel to stop if ``up`` dies
(``PR_SET_PDEATHSIG``, Linux), so not even a ``kill -9`` of ``up`` leaves one running; the
children turn SIGTERM and SIGHUP into their Ctrl-C path (testbed/cli.py), so they close their
links and logs. Once they have stopped and its own files are closed, ``up`` ends at once
(``EXIT_AT_ONCE``: the interpreter's teardown of Textual and pymavlink, 0.5–1 s of freeing
objects, is skipped), with 128 + the signal's number after a signal; a closed terminal's
EIO on its last words is no error.
Ports, all on 127.0.0.1: the vehicle link on ``--vehicle-port`` (14540), the console on
``--gcs-port`` (14551), and a second ground-station link for another tool on
``--gcs-extra-port`` (14550): the companion sends its telemetry there too, where
QGroundControl listens by default and MAVProxy with ``--master=udpin:127.0.0.1:14550``; their
commands are obeyed as the console's. Other ports let several stacks run side by side.
``--params FILE`` is the companion's parameter file (``mavhil tune`` writes one), checked
before any child starts. ``--controller`` / ``--estimator`` name what the companion flies
(companion/registry.py: bundled, an installed entry point, or ``module:factory``); both are
checked for the airframe,
each child's whole command line (``--sitl-arg`` included) by that program's own reader, the
signing key read (or created), and the ports this binds for being free, before any child
starts: a bad name, value or file or a busy port is one line and exit 2.

**Signing, by default.** Both links are signed (MAVLink 2 message signing,
mavhil/link/signing.py): the vehicle link (plant ↔ companion) and the GCS links (companion ↔
console, companion ↔ the extra port), all with one key. The key is the file
``$XDG_CONFIG_HOME/mavhil/signing.key`` (``~/.config/mavhil/`` when unset), created on first
use with mode 0600 in a folder made 0700, 64 hex digits from ``os.urandom``; ``--signing-key
FILE`` chooses another (created the same way if missing), ``--no-signing`` signs nothing. The
children are handed the file's *path* (``--signing-key PATH``): the key itself is never on a
command line (``ps`` shows those to every user). On a signed link every unsigned packet but a
radio's RADIO_STATUS is refused, and so are replays, forgeries and timestamps from the future;
each refusal is counted, said in a STATUSTEXT (rate-limited) and listed in the programs' exit
summaries.

**A stock ground station on the extra port** (QGroundControl, MAVProxy) is read-only unless it
has the key. It sees everything the companion sends — the packets are signed, and a ground
station without a key reads signed packets as any other (the MAVLink libraries check a
signature only when they have a key) — but what it sends unsigned is refused: its commands
(arm, modes, take-off), parameter sets, sticks and its heartbeat, which therefore never holds
off the GCS-loss failsafe either; each refusal comes back to it as a STATUSTEXT ("gcs2:
unsigned COMMAND_LONG refused"), so its user sees why. To command from it, give it the key:
MAVProxy's ``signing key PASSPHRASE`` uses SHA-256 of the passphrase, so write that as the key
file (``printf %s PASSPHRASE | sha256sum | cut -c1-64 > FILE; chmod 600 FILE``) and start
``mavhil up --signing-key FILE``. Why not accept it unsigned:
the MAVLink spec leaves unsigned acceptance to the implementation, naming a secure channel
(USB, a wired link) as one reason — ArduPilot accepts everything unsigned on its USB port, PX4
up to v1.17 could (``MAV_SIGN_CFG`` 1, all but USB), PX4 v1.18 signs every link and admits only
HEARTBEAT, RADIO_STATUS, ADSB_VEHICLE and COLLISION unsigned — but UDP on 127.0.0.1 is no
secure channel: any local program, any user's, can send to it, and would then fly the vehicle.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

from companion.assembly import CompanionSpec, build_node
from companion.param_file import ParamFile
from gcs.app import ConsoleError, run_gcs
from gcs.link_worker import load_signing
from gcs.params import meta_from_dict, read_params
from mavhil.airframe import load_airframe
from mavhil.config import flag_type
from mavhil.contract import GCS_COMPID, GCS_SYSID
from mavhil.errors import ConfigError, LinkError
from mavhil.link import open_link
from mavhil.link.signing import user_key
from mavhil.link.transport import ADDRESS_IN_USE, check_free
from sitl.cli import IMPAIRMENTS
from testbed.cli import program_parser
from testbed.fly_cli import add_companion_arguments
from testbed.param_meta import param_meta
from testbed.processes import end_processes
from testbed.scenario import check_companion_name

__all__ = ["add_arguments", "run", "Children", "companion_choice", "check_ports",
           "gcs_links", "busy_ports", "joining", "session_dir", "check_params_file",
           "wait_for_flight", "STARTUP_S", "signing_key", "child_commands", "signed",
           "preflight", "params_flags"]

#: testbed/cli.py ends the process at once after ``run`` returns (module docstring)
EXIT_AT_ONCE = True
HOST = "127.0.0.1"
QGC_PORT = 14550  # where QGroundControl listens by default
#: the links' UDP ports: the companion's vehicle link, the console, another ground station
PORT_DEFAULTS = {"--vehicle-port": 14540, "--gcs-port": 14551, "--gcs-extra-port": QGC_PORT}
STARTUP_S = 20.0  # s, at most, for the children's telemetry to reach the console
LOG_LINES = 12  # a child's last log lines printed when it stops on an error
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--airframe", default="quad-1250", help="airframe preset or TOML file")
    add_companion_arguments(p)  # --controller, --estimator; default: the airframe's
    p.add_argument("--output", default="motors", choices=("motors", "attitude"),
                   help="what the companion sends the plant: motors (HIL_ACTUATOR_CONTROLS) "
                        "or attitude (SET_ATTITUDE_TARGET, the plant closes the inner loop)")
    p.add_argument("--latency-ms", type=flag_type(**IMPAIRMENTS["latency-ms"][3]), default=20.0,
                   metavar="MS", help="radio latency each way, ms, 0..10000")
    p.add_argument("--loss", type=flag_type(**IMPAIRMENTS["loss"][3]), default=0.0, metavar="P",
                   help="radio packet loss probability each way, 0..1")
    p.add_argument("--baud", type=flag_type(int, **IMPAIRMENTS["baud"][3]), default=0,
                   metavar="BAUD", help="radio bandwidth, baud, at most 10000000 (0 = unlimited)")
    p.add_argument("--seed", type=flag_type(int, ge=0), default=0, metavar="N",
                   help="seed of the plant's random draws (sensor noise, radio), ≥ 0")
    port = flag_type(int)  # in range and each its own: check_ports
    p.add_argument("--vehicle-port", type=port, default=PORT_DEFAULTS["--vehicle-port"],
                   metavar="PORT",
                   help="UDP port of the vehicle link (the companion listens), 1..65535")
    p.add_argument("--gcs-port", type=port, default=PORT_DEFAULTS["--gcs-port"], metavar="PORT",
                   help="UDP port of the console (it listens; the companion sends to it), "
                        "1..65535")
    p.add_argument("--gcs-extra-port", type=port, default=PORT_DEFAULTS["--gcs-extra-port"],
                   metavar="PORT",
                   help="UDP port the companion also sends its telemetry to, for another "
                        "ground station: QGroundControl listens on 14550 by default, MAVProxy "
                        "with --master=udpin:127.0.0.1:PORT (0: none)")
    sign = p.add_mutually_exclusive_group()
    sign.add_argument("--signing-key", default=None, metavar="FILE",
                      help="sign both links with the key in FILE (64 hex digits; created 0600 "
                           "if missing); default: ~/.config/mavhil/signing.key, created on "
                           "first use ($XDG_CONFIG_HOME/mavhil/ when set)")
    sign.add_argument("--no-signing", action="store_true",
                      help="sign nothing: every program on the machine may command the vehicle")
    p.add_argument("--params", default=None, metavar="FILE",
                   help="the companion's parameters: loaded at start, every PARAM_SET saved "
                        "to it (TOML NAME = value; created at the first change), e.g. the gains "
                        "mavhil tune wrote")
    p.add_argument("--log-dir", default=None, metavar="DIR",
                   help="the session's folder: logs, tlogs, parameter metadata (default: a "
                        "new one under $XDG_STATE_HOME/mavhil/sessions, named by the time)")
    p.add_argument("--sitl-arg", action="append", default=[], metavar="ARG",
                   help="extra argument for mavhil sitl (repeatable), e.g. --sitl-arg=--jitter-ms=5")


def _die_with_parent(parent: int) -> None:
    """In the child, before exec: SIGTERM when the parent dies (Linux; elsewhere nothing), and
    exit at once if it already has."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:
        os._exit(1)


class Children:
    """Child processes that are always ended, whatever happens (module docstring)."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, argv: list[str]) -> None:
        log = open(self.log_dir / f"{name}.log", "w")
        parent = os.getpid()
        self.procs[name] = subprocess.Popen([sys.executable, "-m", "testbed.cli", *argv],
                                            stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, start_new_session=True,
                                            preexec_fn=lambda: _die_with_parent(parent))
        log.close()

    def exited(self) -> tuple[str, int] | None:
        """(name, exit status) of the first child that has exited, or None."""
        for name, proc in self.procs.items():
            code = proc.poll()
            if code is not None:
                return name, code
        return None

    def dead(self) -> str | None:
        gone = self.exited()
        if gone is None:
            return None
        name, code = gone
        log = self.log_dir / f"{name}.log"
        last = _last_line(log)
        said = f": {last}" if last else ""
        return f"{name} exited with code {code}{said} (see {log})"

    def said(self, name: str, lines: int = LOG_LINES) -> list[str]:
        """The last ``lines`` non-empty lines of a child's log."""
        return _last_lines(self.log_dir / f"{name}.log", lines)

    def signal_all(self, sig: int) -> None:
        """Send ``sig`` to every child still running, without waiting (a signal handler's
        part: the waiting is ``stop``'s)."""
        for p in self.procs.values():
            if p.poll() is None:
                try:
                    p.send_signal(sig)
                except OSError:
                    pass

    def stop(self) -> None:
        end_processes(self.procs.values())


def companion_choice(args: argparse.Namespace) -> list[str]:
    """The companion child's ``--controller`` / ``--estimator`` flags (none given: the
    airframe's defaults), each checked by the registry for ``args.airframe`` first: a
    ConfigError names the flag."""
    airframe = load_airframe(args.airframe)
    flags = []
    for key in ("controller", "estimator"):
        name = getattr(args, key)
        if name:
            check_companion_name(key, name, airframe, f"--{key}", key)
            flags += [f"--{key}", name]
    return flags


def params_flags(args: argparse.Namespace) -> list[str]:
    """The companion child's ``--params FILE`` (none without ``--params``); a file that
    exists is loaded into the companion ``up`` will start first, so an unknown name or a
    value out of range is a ConfigError naming the file and the parameter before any child
    starts (a missing file is the companion's to create on the first PARAM_SET)."""
    path = getattr(args, "params", None)
    if not path:
        return []
    if Path(path).exists():
        spec = CompanionSpec(airframe=args.airframe, controller=args.controller,
                             estimator=args.estimator, output=args.output)
        table = build_node(spec, None, None).params
        ParamFile(path).read(Path(path), table)  # ConfigError at its first problem
    return ["--params", str(Path(path).resolve())]


def _last_lines(path: Path, n: int) -> list[str]:
    try:
        lines = [x.rstrip() for x in path.read_text(errors="replace").splitlines()]
    except OSError:
        return []
    return [x for x in lines if x.strip()][-n:]


def _last_line(path: Path) -> str:
    """The last non-empty line of a child's log ("" if none): a child refused to start
    (exit 2) says why in it."""
    lines = _last_lines(path, 1)
    return lines[0].strip() if lines else ""


def session_dir(args: argparse.Namespace, now: datetime | None = None) -> Path:
    """The session's folder: ``--log-dir``, else ``$XDG_STATE_HOME/mavhil/sessions/`` (default
    ``~/.local/state``) and the start time, ``YYYYmmdd-HHMMSS`` (a suffix if taken)."""
    if args.log_dir:
        return Path(args.log_dir)
    base = Path(os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state")
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    folder = base / "mavhil" / "sessions" / stamp
    k = 1
    while folder.exists():
        k += 1
        folder = base / "mavhil" / "sessions" / f"{stamp}-{k}"
    return folder


def check_params_file(args: argparse.Namespace) -> None:
    """``--params FILE``: a readable parameter file, or one that can be made in an existing
    folder; ConfigError naming the flag otherwise (before any child starts)."""
    if not args.params:
        return
    path = Path(args.params)
    if path.exists():
        if not path.is_file():
            raise ConfigError("--params", "params", f"{path} is not a file")
        try:
            read_params(path)
        except ConfigError as exc:
            raise ConfigError("--params", "params", str(exc)) from None
    elif not path.parent.is_dir() or not os.access(path.parent, os.W_OK):
        raise ConfigError("--params", "params", f"{path}: no writable folder {path.parent} "
                                                f"to create it in")


def wait_for_flight(children: "Children", link, timeout_s: float = STARTUP_S,
                    clock=time.monotonic) -> tuple[str, int] | None:
    """Wait until the companion's telemetry comes on the console's ``link`` (both children
    up and talking), at most ``timeout_s``; (name, status) of a child that exited meanwhile,
    else None."""
    end = clock() + timeout_s
    while clock() < end:
        gone = children.exited()
        if gone is not None:
            return gone
        if any(m.get_type() == "ATTITUDE" for m in link.recv(0.1)):
            return None
    return children.exited()


def _say(text: str) -> None:
    """A line on stderr, or nothing once the terminal has gone (closed: writes fail, EIO)."""
    try:
        print(text, file=sys.stderr, flush=True)
    except OSError:
        pass


def _child_failed(children: "Children", name: str, code: int) -> int:
    """Print what a child that stopped on an error said; the status ``up`` exits with."""
    _say(f"mavhil up: {name} stopped with exit status {code}; it said:")
    for line in children.said(name) or ["(nothing)"]:
        _say(f"  {line}")
    _say(f"mavhil up: its log is {children.log_dir / (name + '.log')}")
    return code if code > 0 else 1


class _Signalled(Exception):
    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _on_signals(children: "Children", app_exit) -> None:
    """SIGTERM and SIGHUP: the children are told at once (SIGTERM), the console asked to
    quit (``app_exit(reason)``); a second one raises out of whatever runs."""
    got: list[int] = []

    def handler(signum, frame):
        children.signal_all(signal.SIGTERM)
        if got:
            raise _Signalled(signum)
        got.append(signum)
        app_exit(signal.Signals(signum).name)

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, handler)


def check_ports(args: argparse.Namespace) -> None:
    """Each port a port number (the extra one 0, none, too), no two the same; ConfigError
    naming the flag."""
    seen: dict[int, str] = {}
    for flag in ("--vehicle-port", "--gcs-port", "--gcs-extra-port"):
        key = flag[2:].replace("-", "_")
        port = getattr(args, key)
        low = 0 if key == "gcs_extra_port" else 1
        if not low <= port <= 65535:
            raise ConfigError(flag, key, f"must be a UDP port in {low}..65535, got {port}")
        if port in seen:
            # `--vehicle-port 14551` meets the console's default: say so, or the message
            # blames a flag that was never given
            note = f" ({port} is {flag}'s default: give {flag} another)" \
                if port == PORT_DEFAULTS[flag] else ""
            raise ConfigError(flag, key, f"{port} is the {seen[port]} already; each link "
                                         f"needs a port of its own{note}")
        if port:
            seen[port] = flag


def gcs_links(args: argparse.Namespace) -> list[str]:
    """The companion's ``--gcs`` flags: the console's port, then the extra one (if not 0)."""
    ports = [args.gcs_port] + ([args.gcs_extra_port] if args.gcs_extra_port else [])
    return [flag for port in ports for flag in ("--gcs", f"udpout:{HOST}:{port}")]


def joining(args: argparse.Namespace) -> str:
    """What ``up`` prints at start: where the console is, and how another ground station
    joins."""
    console = f"the console on UDP {HOST}:{args.gcs_port}"
    extra = args.gcs_extra_port
    if not extra:
        return f"{console}; no other ground station (--gcs-extra-port 0)"
    qgc = ("QGroundControl connects by itself" if extra == QGC_PORT
           else f"QGroundControl: add a UDP link on port {extra}")
    return (f"{console}; the companion also sends to UDP {HOST}:{extra} for another ground "
            f"station: {qgc}; MAVProxy: mavproxy.py --master=udpin:{HOST}:{extra}")


def busy_ports(args: argparse.Namespace) -> list[str]:
    """The ports ``up`` will bind (the companion's vehicle link, the console's) that another
    program holds now, each as "UDP 127.0.0.1:PORT (--flag)". The extra port is not bound
    here: another ground station listens there."""
    busy = []
    for flag in ("--vehicle-port", "--gcs-port"):
        port = getattr(args, flag[2:].replace("-", "_"))
        try:
            check_free(f"udpin:{HOST}:{port}")
        except LinkError as e:
            if ADDRESS_IN_USE not in e.problem:
                raise  # another reason (a port below 1024): said as it is
            busy.append(f"UDP {HOST}:{port} ({flag})")
    return busy


def _write_meta(args: argparse.Namespace, folder: Path) -> dict:
    """The companion's parameter metadata for the console, also kept in the session folder
    (``mavhil gcs --param-meta``)."""
    meta = param_meta(args.airframe, args.controller, args.estimator)
    (folder / "params-meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    return meta


def signing_key(args: argparse.Namespace) -> Path | None:
    """The key file the three programs sign with (None: ``--no-signing``): ``--signing-key``,
    else the user's (`mavhil.link.signing.user_key`), made on first use; its key is read, so a
    file that holds none is a ConfigError before any child starts."""
    if args.no_signing:
        return None
    path, _ = user_key(args.signing_key)
    return path


def child_commands(args: argparse.Namespace, key: Path | None,
                   log_dir: Path | None = None) -> dict[str, list[str]]:
    """The children's ``mavhil`` arguments, by name: the companion first (it binds the vehicle
    port the plant sends to), then the plant; each handed the key file's path, the companion
    ``--params``, and with ``log_dir`` each its tlogs there."""
    vehicle = f"{HOST}:{args.vehicle_port}"
    signing = ["--signing-key", str(key)] if key is not None else []
    tlogs = {"companion": ["--tlog", str(log_dir / "companion")] if log_dir else [],
             "sitl": ["--tlog", str(log_dir / "sitl.tlog")] if log_dir else []}
    return {
        "companion": ["companion", "--vehicle", f"udpin:{vehicle}", *gcs_links(args),
                      "--airframe", args.airframe, *companion_choice(args), "--output",
                      args.output, *signing, *params_flags(args), *tlogs["companion"]],
        "sitl": ["sitl", "--link", f"udpout:{vehicle}", "--airframe", args.airframe,
                 "--latency-ms", str(args.latency_ms), "--loss", str(args.loss),
                 "--baud", str(args.baud), "--seed", str(args.seed), *signing,
                 *tlogs["sitl"], *args.sitl_arg],
    }


def preflight(argvs: dict[str, list[str]]) -> None:
    """Each child's command line read by that program's own parser and settings (so a bad
    ``--sitl-arg`` is refused here, naming its flag, not by a child after the console
    started). A UsageError or ConfigError names the flag or file."""
    for argv in argvs.values():
        parser, module = program_parser(argv[0])
        module.settings(parser.parse_args(argv[1:]))


def check_log_dir(path: str) -> None:
    """ConfigError naming ``--log-dir`` when it could not be made or used: a file, or under
    one, or in a folder this user may not write (checked without making it)."""
    p = Path(path)
    while not p.exists() and p != p.parent:
        p = p.parent
    if not p.is_dir():
        raise ConfigError(path, "log_dir", f"{p} is a file, not a folder")
    if not os.access(p, os.W_OK | os.X_OK):
        raise ConfigError(path, "log_dir", f"{p}: permission denied")


def make_log_dir(path: str) -> Path:
    """The ``--log-dir`` folder, made if missing; ConfigError naming it when it cannot be."""
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(path, "log_dir", (exc.strerror or str(exc)).lower()) from None
    return Path(path)


def run(args: argparse.Namespace) -> int:
    companion_choice(args)  # a bad name before anything else
    params_flags(args)  # and a bad parameter file
    check_ports(args)
    check_params_file(args)
    key = signing_key(args)  # read, or created, once: before the children share it
    log_dir = session_dir(args)
    commands = child_commands(args, key, log_dir)
    preflight(commands)
    if args.log_dir:
        check_log_dir(args.log_dir)
    busy = busy_ports(args)
    if busy:
        them = "it" if len(busy) == 1 else "them"
        print(f"mavhil up: address in use: {', '.join(busy)}; another program holds {them}: "
              f"stop it, or choose another port", file=sys.stderr)
        return 2
    if args.log_dir:
        make_log_dir(args.log_dir)
    else:
        log_dir.mkdir(parents=True, exist_ok=True)
    gcs = f"{HOST}:{args.gcs_port}"
    print(f"mavhil up: {joining(args)}", file=sys.stderr)
    print(f"mavhil up: {signed(key)}", file=sys.stderr)
    print(f"mavhil up: session folder {log_dir}", file=sys.stderr)
    meta = meta_from_dict(_write_meta(args, log_dir))
    children = Children(log_dir)
    reason, status = "console closed", 0
    link = None
    try:
        key_file = None if key is None else str(key)
        link = open_link(f"udpin:{gcs}", source_system=GCS_SYSID, source_component=GCS_COMPID,
                         signing=load_signing(key_file),
                         tlog=str(log_dir / "console.tlog"), timesync_period_s=1.0)
        exit_app: list = []
        _on_signals(children, lambda why: exit_app[0](why) if exit_app else None)
        for name, argv in commands.items():
            children.start(name, argv)
        print("mavhil up: waiting for the plant and the companion …", file=sys.stderr)
        gone = wait_for_flight(children, link)
        if gone is not None:
            return _child_failed(children, *gone)
        result = run_gcs(link, key_file, watch=children.dead, param_meta=meta,
                         param_file=args.params or log_dir / "params.toml",
                         on_app=exit_app.append)
        link = None  # the console's worker owned and closed it
        if result:
            reason, status = result, 1
            if result in ("SIGTERM", "SIGHUP"):
                status = 128 + signal.Signals[result]
    except KeyboardInterrupt:
        reason = "interrupted"
    except ConsoleError as exc:
        reason, status = str(exc), 1
    except _Signalled as exc:
        reason, status = exc.args[0], 128 + exc.signum
    finally:
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_DFL)
        children.stop()
        if link is not None:
            link.close()
    gone = children.exited()
    _say(f"mavhil up: stopped ({reason}); session folder {log_dir}")
    if gone is not None and gone[1] not in (0, -signal.SIGINT, -signal.SIGTERM) \
            and status == 1 and reason.startswith(gone[0]):
        return _child_failed(children, *gone)
    return status


def signed(key: Path | None) -> str:
    """What ``up`` prints at start about signing."""
    if key is None:
        return "signing off (--no-signing): any program on this machine may command the vehicle"
    return (f"both links signed with the key in {key}; a ground station without it is "
            f"read-only")
