"""``dobbe demo`` (what ``make demo`` runs): the Dobb-E loop on the simulated home, as far as the
stages are built.

1. record 24 demonstrations (+ 4 for validation) of a task with the simulated Stick;
2. train the gripper labeler on their ground-truth openings and convert the recordings the way a
   user converts phone recordings (the gripper read from the frames by the model);
3. check the dataset and print its statistics;
4. train the policy with the ``cpu`` fine-tuning config (from scratch: no pretrained encoder yet);
5. run it closed loop from the 10 evaluation starts -- on the simulated Stick, since the robot
   server (IK + safety on the simulated Stretch) is not built yet -- and print a table, the
   success rate and, as the last stdout line, a JSON summary.

Every step goes through the real command lines (``sim-stick``, ``stick-data``, ``policy-train``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def run(out: Path, task: str, demos: int = 24, val_demos: int = 4, seed: int = 0, epochs: int | None = None,
        starts: int = 10, size: str = "640x480", shadows: bool = True) -> int:  # fmt: skip
    from sim.cli import main as sim_stick  # first: chooses MuJoCo's GL backend
    from stick_data.cli import main as stick_data

    times: dict[str, float] = {}
    rec = out / "recordings"

    def stage(name: str, fn) -> int:
        t0 = time.perf_counter()
        code = fn()
        times[name] = round(time.perf_counter() - t0, 1)
        return int(code or 0)

    # The validation demos come from the same scene, after the 24 training starts of the grid.
    n = demos + val_demos
    record = ["record", "--task", task, "--n", str(n), "--seed", str(seed), "--out", str(rec), "--size", size]
    if stage("record", lambda: sim_stick(record + ([] if shadows else ["--no-shadows"]))):
        return 1
    files = sorted(rec.glob(f"{task}_*.r3d"))[:n]
    train, val = files[:demos], files[demos:]
    model = out / "gripper_labeler.pt"
    if stage(
        "gripper labeler", lambda: stick_data(["gripper", "train", "--data", *map(str, train), "--out", str(model)])
    ):
        return 1
    dataset = out / "dataset"
    common = ["--out", str(dataset), "--task", task, "--home", "SimHome", "--env", f"Seed{seed}",
              "--gripper-model", str(model)]  # fmt: skip
    if stage("convert", lambda: stick_data(["convert", *map(str, train), *common])
             or stick_data(["convert", *map(str, val), *common, "--val"])):  # fmt: skip
        return 1
    if stage("check + stats", lambda: stick_data(["check", str(dataset)]) or stick_data(["stats", str(dataset)])):
        return 1
    sim_stick(["strip", str(train[0]), "--out", str(out / "demo_strip.png")])

    summary = {}
    overrides = [f"data.root={dataset}", f"out_dir={out / 'policy'}"] + ([f"train.epochs={epochs}"] if epochs else [])
    if stage("policy train", lambda: summary.update(_train(overrides))):
        return 1

    results = []
    if stage("evaluate", lambda: results.extend(_evaluate(out / "policy" / "best.pt", task, seed, starts))):
        return 1
    print("\nstart  success  steps  seconds (simulated)")
    for r in results:
        print(f"{r.start:5d}  {'yes' if r.success else 'no':>7s}  {r.steps:5d}  {r.seconds:7.1f}")
    successes = sum(r.success for r in results)
    print(f"success rate {successes}/{len(results)} on the simulated Stick; stage times: "
          + ", ".join(f"{k} {v:.0f} s" for k, v in times.items()))  # fmt: skip
    print(f"outputs: {out} (dataset/, policy/best.pt, dataset/stats.png, demo_strip.png)")
    report = {"task": task, "demos": demos, "successes": successes, "starts": len(results),
              "success_rate": successes / max(1, len(results)), "evaluated_on": "simulated Stick",
              "encoder": "small_cnn from scratch", "best_val_loss": summary.get("best_val_loss"),
              "seconds": times}  # fmt: skip
    (out / "summary.json").write_text(json.dumps(report, indent=1))
    print(json.dumps(report))
    return 0


def _train(overrides: list[str]) -> dict:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from policy import train

    config_dir = Path(train.__file__).resolve().parent.parent / "configs" / "finetune"
    with initialize_config_dir(config_dir=str(config_dir), version_base=None):
        cfg = compose(config_name="cpu", overrides=overrides)
    return train.run(OmegaConf.to_container(cfg, resolve=True))


def _evaluate(checkpoint: Path, task: str, seed: int, starts: int):
    import policy
    from sim.stick_eval import evaluate

    return evaluate(policy.load(checkpoint), task, seed=seed, starts=starts)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="dobbe", description="The Dobb-E loop on the simulated home.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    d = sub.add_parser("demo", help="record -> dataset -> policy -> closed-loop evaluation", description=__doc__)
    d.formatter_class = argparse.RawDescriptionHelpFormatter
    d.add_argument("--out", type=Path, default=Path("runs/demo"), help="output folder (default runs/demo)")
    d.add_argument("--task", default="drawer_open", help="simulated task (see `sim-stick tasks`)")
    d.add_argument("--demos", type=int, default=24, help="training demonstrations (default 24)")
    d.add_argument("--seed", type=int, default=0, help="scene seed")
    d.add_argument("--epochs", type=int, default=None, help="override the cpu config's epochs")
    d.add_argument("--starts", type=int, default=10, help="evaluation starts (default 10)")
    d.add_argument("--size", default="640x480", help="recording RGB size (default 640x480)")
    d.add_argument("--no-shadows", action="store_true", help="render without shadows (faster)")
    args = p.parse_args(argv)
    return run(args.out, args.task, args.demos, seed=args.seed, epochs=args.epochs, starts=args.starts,
               size=args.size, shadows=not args.no_shadows)  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
