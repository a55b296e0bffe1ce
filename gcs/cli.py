"""``mavhil gcs``: the pilot console."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", default="udpin:0.0.0.0:14550", metavar="ADDR",
                   help="GCS link to the companion (or any MAVLink vehicle)")
    p.add_argument("--signing-key", default=None, metavar="FILE", help="MAVLink 2 signing key file")
    p.add_argument("--tlog", default=None, metavar="PATH", help="record the GCS link here")
    p.add_argument("--pilot-board", default=None, metavar="ADDR",
                   help="fly by tilting a second MAVLink board (e.g. /dev/ttyACM0,115200)")
    p.add_argument("--print-cpu", action="store_true", help="print CPU use and refresh rate on exit")


def run(args: argparse.Namespace) -> int:
    from gcs.app import run_gcs
    run_gcs(args.connect, args.signing_key, args.tlog, args.pilot_board, print_cpu=args.print_cpu)
    return 0
