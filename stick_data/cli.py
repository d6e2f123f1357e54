"""``stick-data``: one command line for stage 1. Each subcommand lives in its own module and
registers itself here through ``register(subparsers)``; its handler returns the exit code."""

from __future__ import annotations

import argparse
import sys

from . import __version__


def build_parser() -> argparse.ArgumentParser:
    from . import convert, export_lerobot, importers, inspection, stats, view
    from .gripper import cli as gripper_cli

    parser = argparse.ArgumentParser(
        prog="stick-data",
        description="Convert, inspect and check Stick recordings (Record3D .r3d) and HoNY datasets.",
    )
    parser.add_argument("--version", action="version", version=f"stick-data {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (convert, inspection, stats, gripper_cli, export_lerobot, importers, view):
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except KeyboardInterrupt:
        print("stick-data: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
