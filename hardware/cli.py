"""``hardware``: build the Stick's and the robot mount's printable parts for a phone and a robot model, check
the mount against Hello Robot's meshes, search a robot model's phone pose, list the phones.

hardware build --robot stretch3 --phone "iPhone 15 Pro" --out parts/15pro
hardware check --robot stretch3 --phone "iPhone 15 Pro"
hardware search --robot stretch3
hardware phones
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time

from .design import DEFAULT_ROBOT, MOUNT_VARIANTS, camera_in_wrist, mount_design
from .phones import DEFAULT_PHONE, PHONES, phone, with_lens

HARDWARE_EXTRA_HINT = 'the CAD parts need the hardware extra: pip install -e ".[hardware]"'


def _build(args: argparse.Namespace) -> int:
    try:
        p = with_lens(phone(args.phone), args.lens_from_top, args.lens_from_side)
    except ValueError as e:
        print(f"hardware build: {e}", file=sys.stderr)
        return 2
    try:
        from .build import build
    except ImportError as e:
        print(f"hardware build: {HARDWARE_EXTRA_HINT} ({e})", file=sys.stderr)
        return 2
    d = mount_design(args.robot)
    start = time.perf_counter()
    try:
        manifest = build(p, args.out, d, step=not args.no_step, png=not args.no_png, only=args.part)
    except (ValueError, OSError) as e:
        print(f"hardware build: {e}", file=sys.stderr)
        return 2
    cam = camera_in_wrist(d)[:3, 3]
    print(f"{p.name} on {d.robot}: {len(manifest['parts'])} parts in {args.out} ({time.perf_counter() - start:.1f} s); "
          f"camera at {cam.round(1).tolist()} mm in link_wrist_roll, tilted {d.tilt_deg:g} deg")  # fmt: skip
    for name, info in manifest["parts"].items():
        size = " x ".join(f"{v:.0f}" for v in info["size_mm"])
        print(f"  {info['quantity']} x {name:24s} {info['material']:9s} {size} mm, {info['volume_cm3']:.1f} cm3")
    return 0


def _phone_and_tool(command: str, phone_name: str, module: str, function: str):
    """The phone and one function of a module needing the ``[hardware]`` extra, or None with the reason said."""
    try:
        return phone(phone_name), getattr(importlib.import_module(f"hardware.{module}"), function)
    except ValueError as e:
        print(f"hardware {command}: {e}", file=sys.stderr)
    except ImportError as e:
        print(f"hardware {command}: {HARDWARE_EXTRA_HINT} ({e})", file=sys.stderr)
    return None


def _check(args: argparse.Namespace) -> int:
    loaded = _phone_and_tool("check", args.phone, "mount_check", "mount_report")
    if loaded is None:
        return 2
    p, mount_report = loaded
    report = mount_report(args.robot, p)
    print(report.text())
    return 0 if report.passes() else 1


def _search(args: argparse.Namespace) -> int:
    import numpy as np

    loaded = _phone_and_tool("search", args.phone, "pose_search", "search")
    if loaded is None:
        return 2
    p, search = loaded
    grid = [np.arange(lo, hi + step / 2, step) for lo, hi, step in (args.y, args.z, args.tilt)]
    scores = search(args.robot, p, *grid, margin=args.margin)
    kept = sum(s.acceptable and s.clearance_mm >= args.margin for s in scores)
    print(f"{len(scores)} poses, {sum(s.acceptable for s in scores)} acceptable, {kept} with {args.margin:g} mm to "
          "every link; best first:")  # fmt: skip
    print("  lens y, z (mm)  tilt  clearance  obstruction  position err  size err")
    for s in scores[: args.top]:
        mark = "" if s.acceptable else "  (not acceptable)"
        print(f"  {s.lens_on_wrist[1]:6.1f} {s.lens_on_wrist[2]:6.1f}  {s.tilt_deg:5.1f}  {s.clearance_mm:7.1f} mm  "
              f"{100 * s.obstruction:9.2f} %  {100 * s.position_error:10.2f} %  {100 * s.size_error:6.2f} %{mark}")  # fmt: skip
    return 0


def _phones(_: argparse.Namespace) -> int:
    for p in PHONES.values():
        mark = " (default)" if p.name == DEFAULT_PHONE else ""
        print(f"{p.name:18s} {p.height:6.1f} x {p.width:5.1f} x {p.depth:5.2f} mm, lens {p.lens_from_top:.1f} mm from "
              f"the top, {p.lens_from_side:.1f} mm from the side{mark}")  # fmt: skip
    return 0


def _robot_and_phone(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--robot", default=DEFAULT_ROBOT, choices=sorted(MOUNT_VARIANTS),
                    help=f"the robot model the mount is for (default {DEFAULT_ROBOT})")  # fmt: skip
    ap.add_argument("--phone", default=DEFAULT_PHONE, help=f"a model from `hardware phones` (default {DEFAULT_PHONE})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="hardware", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    b = sub.add_parser("build", help="write STL + STEP + PNG of every part for one phone and robot model")
    _robot_and_phone(b)
    b.add_argument("--out", required=True, help="output folder")
    b.add_argument("--part", action="append", help="build only this part (repeatable)")
    b.add_argument("--lens-from-top", type=float, help="measured main-lens centre from the top edge (mm)")
    b.add_argument("--lens-from-side", type=float, help="measured main-lens centre from the side-button edge (mm)")
    b.add_argument("--no-step", action="store_true", help="skip the STEP files")
    b.add_argument("--no-png", action="store_true", help="skip the previews")
    b.set_defaults(run=_build)
    c = sub.add_parser("check", help="the robot mount against Hello Robot's meshes: clearance, view, fingertips")
    _robot_and_phone(c)
    c.set_defaults(run=_check)
    s = sub.add_parser("search", help="grid-search a robot model's lens pose against the original's view")
    _robot_and_phone(s)
    s.add_argument("--y", type=float, nargs=3, default=(-140.0, -130.0, 2.0), metavar=("FROM", "TO", "STEP"),
                   help="lens y in link_wrist_roll (mm)")  # fmt: skip
    s.add_argument("--z", type=float, nargs=3, default=(64.0, 76.0, 2.0), metavar=("FROM", "TO", "STEP"),
                   help="lens z in link_wrist_roll (mm)")  # fmt: skip
    s.add_argument("--tilt", type=float, nargs=3, default=(28.0, 32.0, 1.0), metavar=("FROM", "TO", "STEP"),
                   help="tilt toward the fingers (deg)")  # fmt: skip
    s.add_argument("--margin", type=float, default=20.0,
                   help="prefer poses whose phone and clamp keep this far (mm) from every link (default 20)")  # fmt: skip
    s.add_argument("--top", type=int, default=15, help="how many poses to print")
    s.set_defaults(run=_search)
    sub.add_parser("phones", help="the phone table").set_defaults(run=_phones)
    args = ap.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
