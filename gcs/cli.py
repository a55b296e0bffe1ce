"""``mavhil gcs``: the pilot console. Exit status 0 when the pilot quits, 1 when the console
stopped on an error."""

from __future__ import annotations

import argparse
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", default="udpin:0.0.0.0:14550", metavar="ADDR",
                   help="GCS link to the companion (or any MAVLink vehicle)")
    p.add_argument("--signing-key", default=None, metavar="FILE", help="MAVLink 2 signing key file")
    p.add_argument("--tlog", default=None, metavar="PATH", help="record the GCS link here")
    p.add_argument("--pilot-board", default=None, metavar="ADDR",
                   help="fly by tilting a second MAVLink board (e.g. /dev/ttyACM0,115200)")
    p.add_argument("--param-meta", default=None, metavar="FILE",
                   help="parameter metadata (JSON: unit, min, max, default per name; "
                        "mavhil up writes one for its companion)")
    p.add_argument("--print-cpu", action="store_true", help="print CPU use and refresh rate on exit")


def run(args: argparse.Namespace) -> int:
    from gcs.app import ConsoleError, run_gcs
    from gcs.params import load_meta

    meta = load_meta(args.param_meta) if getattr(args, "param_meta", None) else None
    try:
        run_gcs(args.connect, args.signing_key, args.tlog, args.pilot_board,
                print_cpu=args.print_cpu, param_meta=meta)
    except ConsoleError as exc:
        print(f"mavhil gcs: {exc}", file=sys.stderr)
        return 1
    return 0
