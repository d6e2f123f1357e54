"""``hardware``: build the Stick's and the robot mount's printable parts for a phone, list the phones.

hardware build --phone "iPhone 15 Pro" --out parts/15pro
hardware phones
"""

from __future__ import annotations

import argparse
import sys
import time

from .design import DEFAULT_DESIGN, camera_in_wrist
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
    start = time.perf_counter()
    try:
        manifest = build(p, args.out, step=not args.no_step, png=not args.no_png, only=args.part)
    except (ValueError, OSError) as e:
        print(f"hardware build: {e}", file=sys.stderr)
        return 2
    cam = camera_in_wrist(DEFAULT_DESIGN)[:3, 3]
    print(f"{p.name}: {len(manifest['parts'])} parts in {args.out} ({time.perf_counter() - start:.1f} s); "
          f"camera at {cam.round(1).tolist()} mm in link_wrist_roll")  # fmt: skip
    for name, info in manifest["parts"].items():
        size = " x ".join(f"{v:.0f}" for v in info["size_mm"])
        print(f"  {info['quantity']} x {name:24s} {info['material']:9s} {size} mm, {info['volume_cm3']:.1f} cm3")
    return 0


def _phones(_: argparse.Namespace) -> int:
    for p in PHONES.values():
        mark = " (default)" if p.name == DEFAULT_PHONE else ""
        print(f"{p.name:18s} {p.height:6.1f} x {p.width:5.1f} x {p.depth:5.2f} mm, lens {p.lens_from_top:.1f} mm from "
              f"the top, {p.lens_from_side:.1f} mm from the side{mark}")  # fmt: skip
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="hardware", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    b = sub.add_parser("build", help="write STL + STEP + PNG of every part for one phone")
    b.add_argument("--phone", default=DEFAULT_PHONE, help=f"a model from `hardware phones` (default {DEFAULT_PHONE})")
    b.add_argument("--out", required=True, help="output folder")
    b.add_argument("--part", action="append", help="build only this part (repeatable)")
    b.add_argument("--lens-from-top", type=float, help="measured main-lens centre from the top edge (mm)")
    b.add_argument("--lens-from-side", type=float, help="measured main-lens centre from the side-button edge (mm)")
    b.add_argument("--no-step", action="store_true", help="skip the STEP files")
    b.add_argument("--no-png", action="store_true", help="skip the previews")
    b.set_defaults(run=_build)
    sub.add_parser("phones", help="the phone table").set_defaults(run=_phones)
    args = ap.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
