"""``stick-data gripper train``: fit the gripper-opening labeler and write its checkpoint."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .model import save_checkpoint
from .train import DataError, TrainConfig, train

_DEFAULTS = TrainConfig()

_DESCRIPTION = """\
Train the small CNN that reads the gripper opening (0 closed .. 1 fully open) off each
256x256 frame; `stick-data convert --gripper-model OUT` then uses it to label recordings.

--data takes any mix of:
  * .r3d files, or folders of them, that carry the ground-truth "gripper" metadata key;
  * converted dataset roots (or trajectory folders) converted with --gripper-from-metadata;
  * CSV files of hand-marked gripper tips, columns source,frame,x1,y1,x2,y2: source is a
    .r3d file or trajectory folder (relative to the CSV's folder), frame its frame index,
    (x1,y1) and (x2,y2) the two tip pixels in the 256x256 frame; the opening is the tip
    distance divided by --max-tip-distance.
Whole recordings are held out for validation; the validation MSE (0..1 scale) is printed
at the end and stored in the checkpoint."""

_EPILOG = """\
examples:
  stick-data gripper train --data recordings/ --out gripper.pt
  stick-data gripper train --data marks.csv dataset/ --out gripper.pt --epochs 20"""


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must lie strictly between 0 and 1, got {value}")
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {value}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    gripper = subparsers.add_parser("gripper", help="train the gripper-opening labeler",
                                    description="Tools for the gripper-opening labeler.")  # fmt: skip
    sub = gripper.add_subparsers(dest="gripper_command", required=True, metavar="COMMAND")
    p = sub.add_parser("train", help="train a labeler from frames with known openings",
                       description=_DESCRIPTION, epilog=_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--data", nargs="+", required=True, type=Path, metavar="PATH",
                   help=".r3d files or folders, dataset roots, or tip-mark CSV files")  # fmt: skip
    p.add_argument("--out", required=True, type=Path, metavar="MODEL.pt", help="checkpoint to write (atomically)")
    p.add_argument("--epochs", type=_positive_int, default=_DEFAULTS.epochs, metavar="N",
                   help=f"passes over the training frames (default {_DEFAULTS.epochs})")  # fmt: skip
    p.add_argument("--val-fraction", type=_fraction, default=_DEFAULTS.val_fraction, metavar="F",
                   help=f"share of recordings held out for validation, at least one (default {_DEFAULTS.val_fraction})")  # fmt: skip
    p.add_argument("--seed", type=int, default=_DEFAULTS.seed, metavar="S",
                   help=f"seed for the split, initialization and augmentation (default {_DEFAULTS.seed})")  # fmt: skip
    p.add_argument("--max-tip-distance", type=_positive_float, default=None, metavar="PX",
                   help="CSV sources: tip distance (pixels of the 256x256 frame) of a fully open gripper "
                        "(default: the largest distance in each CSV)")  # fmt: skip
    p.add_argument("--batch-size", type=_positive_int, default=_DEFAULTS.batch_size, metavar="B",
                   help=f"training batch size (default {_DEFAULTS.batch_size})")  # fmt: skip
    p.add_argument("--threads", type=_non_negative_int, default=_DEFAULTS.threads, metavar="N",
                   help=f"torch threads while training; 0 keeps torch's default (default {_DEFAULTS.threads}: "
                        "this small net trains fastest on one thread)")  # fmt: skip
    p.set_defaults(handler=run_train)


def _error(message: str) -> int:
    print(f"stick-data gripper train: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


def run_train(args: argparse.Namespace) -> int:
    config = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, val_fraction=args.val_fraction,
                         seed=args.seed, max_tip_distance=args.max_tip_distance,
                         threads=args.threads or None)  # fmt: skip
    start = time.perf_counter()
    try:
        result = train(args.data, config)
    except DataError as e:
        return _error(str(e))
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    try:
        path = save_checkpoint(args.out, result.model, result.info)
    except OSError as e:
        return _error(f"{args.out}: cannot write the checkpoint ({e.strerror or e})")
    info = result.info
    print(f"gripper labeler: {info.frames} frames from {info.recordings} recordings "
          f"({info.val_frames} frames of {len(info.val_recordings)} held out), "
          f"val MSE {info.val_mse:.5f}, {time.perf_counter() - start:.1f} s -> {path}")  # fmt: skip
    return 0
