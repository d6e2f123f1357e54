"""The demo behind ``make demo``, as far as the stages are built: simulated Stick demos ->
gripper labeler -> dataset -> check and statistics.

Records 24 demonstrations (plus 4 for validation) of a task with the simulated Stick in the
MuJoCo home, trains the gripper labeler on their ground-truth openings, converts them the way a
user converts phone recordings (the gripper read from the frames by the model, not from
metadata), then checks the dataset and prints its statistics. Every step goes through the real
``sim-stick`` and ``stick-data`` command lines. The policy and robot stages come next.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .cli import main as stick_data


def run(out: Path, task: str, demos: int = 24, val_demos: int = 4, seed: int = 0) -> int:
    from sim.cli import main as sim_stick  # the simulator is needed only here

    times: dict[str, float] = {}
    rec = out / "recordings"
    t0 = time.perf_counter()
    # The validation demos are recorded from the same scene, after the 24 training starts.
    code = sim_stick(["record", "--task", task, "--n", str(demos + val_demos), "--seed", str(seed), "--out", str(rec)])
    times["record"] = time.perf_counter() - t0
    if code:
        return code
    files = sorted(rec.glob(f"{task}_*.r3d"))
    train, val = files[:demos], files[demos:]

    t0 = time.perf_counter()
    model = out / "gripper_labeler.pt"
    code = stick_data(["gripper", "train", "--data", *map(str, train), "--out", str(model)])
    times["gripper train"] = time.perf_counter() - t0
    if code:
        return code

    t0 = time.perf_counter()
    dataset = out / "dataset"
    common = ["--out", str(dataset), "--task", task, "--home", "SimHome", "--env", f"Seed{seed}",
              "--gripper-model", str(model)]  # fmt: skip
    code = stick_data(["convert", *map(str, train), *common]) or stick_data(
        ["convert", *map(str, val), *common, "--val"]
    )
    times["convert"] = time.perf_counter() - t0
    if code:
        return code

    t0 = time.perf_counter()
    code = stick_data(["check", str(dataset)]) or stick_data(["stats", str(dataset)])
    times["check + stats"] = time.perf_counter() - t0
    sim_stick(["strip", str(train[0]), "--out", str(out / "demo_strip.png")])

    print("\nstage times: " + ", ".join(f"{k} {v:.1f} s" for k, v in times.items()))
    print(f"dataset: {dataset}   plots: {dataset / 'stats.png'}, {out / 'demo_strip.png'}")
    print("not built yet: pretraining, policy training, the robot server (see the open issues).")
    return code


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m stick_data.demo", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="output folder (default runs/demo)")
    p.add_argument("--task", default="drawer_open", help="simulated task (see `sim-stick tasks`)")
    p.add_argument("--demos", type=int, default=24)
    p.add_argument("--seed", type=int, default=0, help="scene seed")
    args = p.parse_args(argv)
    return run(args.out, args.task, args.demos, seed=args.seed)


if __name__ == "__main__":
    sys.exit(main())
