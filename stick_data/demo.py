"""Stage-1 demo (what ``make demo`` runs until the simulator, policy and robot stages land).

Records 24 demonstrations plus 4 validation ones with the synthetic Stick, trains the gripper
labeler on them, converts them the way a user converts phone recordings (gripper read by the
model, not from metadata), then checks the dataset and prints its statistics. Every step goes
through the real ``stick-data`` command line.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tqdm import tqdm

from . import synthetic
from .cli import main as stick_data


def run(out: Path, demos: int = 24, val_demos: int = 4, frames: int = 120) -> int:
    times: dict[str, float] = {}
    rec_dir = out / "recordings"

    t0 = time.perf_counter()
    for split, count, seed0 in (("train", demos, 0), ("val", val_demos, 1000)):
        for i in tqdm(range(count), desc=f"record {split}", unit="demo", file=sys.stderr):
            path = rec_dir / split / f"demo_{i:02d}.r3d"
            if not path.exists():
                synthetic.make_recording(path, frames, orientation="portrait" if i % 4 == 3 else "landscape",
                                         seed=seed0 + i)  # fmt: skip
    times["record"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    model = out / "gripper_labeler.pt"
    code = stick_data(["gripper", "train", "--data", str(rec_dir / "train"), "--out", str(model)])
    times["gripper train"] = time.perf_counter() - t0
    if code:
        return code

    t0 = time.perf_counter()
    dataset = out / "dataset"
    common = ["--out", str(dataset), "--task", "Drawer_Opening", "--home", "Home1", "--env", "Env1",
              "--gripper-model", str(model)]  # fmt: skip
    code = stick_data(["convert", str(rec_dir / "train"), *common]) or stick_data(
        ["convert", str(rec_dir / "val"), *common, "--val"]
    )
    times["convert"] = time.perf_counter() - t0
    if code:
        return code

    t0 = time.perf_counter()
    code = stick_data(["check", str(dataset)]) or stick_data(["stats", str(dataset)])
    times["check + stats"] = time.perf_counter() - t0

    print("\nstage times: " + ", ".join(f"{k} {v:.1f} s" for k, v in times.items()))
    print(f"dataset: {dataset}   plot: {dataset / 'stats.png'}")
    print("next stages (pretraining, policy, robot, simulator) are not built yet; see the open issues.")
    return code


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m stick_data.demo", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="output folder (default runs/demo)")
    p.add_argument("--demos", type=int, default=24)
    p.add_argument("--frames", type=int, default=120, help="frames per demo (30 fps)")
    args = p.parse_args(argv)
    return run(args.out, args.demos, frames=args.frames)


if __name__ == "__main__":
    sys.exit(main())
