"""``robot-server``: the robot-side command line. So far: ``robot-server urdf --out FILE``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def run_urdf(args: argparse.Namespace) -> int:
    from .urdf import write_urdf

    path = write_urdf(args.out)
    print(f"{path}: Stretch SE3 + dex wrist with the base-x joint and the iPhone camera link")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="robot-server", description="Run trained policies on the Stretch.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    u = sub.add_parser("urdf", help="write the Stretch-with-iPhone URDF the IK uses",
                       description="Write the Stretch URDF with the virtual base-x joint and the iPhone camera "
                       "link at the mount pose (hardware.DOBBE_MOUNT).")  # fmt: skip
    u.add_argument("--out", type=Path, required=True, help="URDF file to write")
    u.set_defaults(handler=run_urdf)
    args = p.parse_args(argv)
    return int(args.handler(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
