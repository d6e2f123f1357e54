"""Our checkpoint for a LeRobot-trained ACT: ``policy.load`` reads it like any kind's.

    python -m policy.policies.lerobot_act.make_checkpoint --pretrained TRAIN/checkpoints/last/pretrained_model \\
        --dataset HONY_ROOT --export LEROBOT_DATASET [--losses losses.jsonl] --out CKPT

It stores the shared fields ``policy.runtime.load`` reads (method, model, stats, preprocess, config, axis_change,
gripper_threshold, provenance) with the LeRobot folder as the model (relative to the checkpoint when it lies
below its folder), and what LeRobot trained (its train config, the loss curve's summary) under ``lerobot``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from ... import checkpoint, provenance
from ...context import CODE_VERSION
from ...preprocess import SQUASH, PreprocessConfig
from .configuration import LeRobotACTConfig

IMAGE_KEY = "observation.images.wrist"
GRIPPER_THRESHOLD = 0.5  # the gripper label is 0..1, as ours; the planner's open/closed cut


def export_facts(export: Path) -> dict:
    """What the export says about the data ACT learned from: fps, splits, frame shape, the demos' axis change."""
    info = json.loads((export / "meta" / "info.json").read_text())
    episodes = pq.read_table(sorted((export / "meta" / "episodes").rglob("*.parquet"))[0]).to_pydict()
    axis = sorted(set(episodes.get("stick/axis_change", [])))
    if len(axis) != 1:
        raise ValueError(f"{export}: expected one axis change over the episodes, got {axis}")
    shape = info["features"][IMAGE_KEY]["shape"]
    return {"fps": info["fps"], "axis_change": axis[0], "splits": info.get("splits"), "image_shape": shape}


def loss_summary(losses: Path | None) -> dict | None:
    if losses is None or not losses.is_file():
        return None
    rows = [json.loads(line) for line in losses.read_text().splitlines() if line.strip()]
    if not rows:
        return None
    loss = np.array([r["loss"] for r in rows])
    tail = max(1, len(rows) // 10)
    return {"steps": len(rows), "seconds": rows[-1]["seconds"], "first": float(loss[0]),
            "last_tenth_mean": float(loss[-tail:].mean()),
            "l1_last_tenth_mean": float(np.mean([r.get("l1_loss", np.nan) for r in rows[-tail:]]))}  # fmt: skip


def build(pretrained: Path, dataset: Path, export: Path, out: Path, stride: int, losses: Path | None) -> dict:
    pretrained, out = pretrained.resolve(), out.resolve()
    train_config = json.loads((pretrained / "train_config.json").read_text())
    policy_config = json.loads((pretrained / "config.json").read_text())
    if policy_config.get("type") != "act":
        raise ValueError(f"{pretrained}: a LeRobot {policy_config.get('type')!r} policy, not ACT")
    facts = export_facts(export)
    side = facts["image_shape"][0]
    try:
        model_path = str(pretrained.relative_to(out.parent))
    except ValueError:
        model_path = str(pretrained)
    method = {**dataclasses.asdict(LeRobotACTConfig()), "action_stride": stride}
    preprocess = PreprocessConfig(image_size=side, use_depth=False, mean=(0.0, 0.0, 0.0), std=(1.0, 1.0, 1.0),
                                  mode=SQUASH)  # fmt: skip
    return {
        "method": "lerobot_act",
        "model": {"pretrained_model": model_path},
        "stats": {"mean": [0.0] * 7, "std": [1.0] * 7},
        "preprocess": preprocess.to_dict(),
        "config": {
            "method": method,
            "task": None,
            "out_dir": str(out.parent),
            "data": {"root": str(dataset), "k": stride, "lerobot_export": str(export)},
            "model": {
                "encoder": policy_config.get("vision_backbone"),
                "use_depth": False,
                "encoder_weights": policy_config.get("pretrained_backbone_weights"),
            },
            "preprocess": {"image_size": side},
            "gripper_threshold": GRIPPER_THRESHOLD,
        },  # fmt: skip
        "axis_change": facts["axis_change"],
        "gripper_threshold": GRIPPER_THRESHOLD,
        "code_version": CODE_VERSION,
        "provenance": provenance.of_dataset(dataset),
        "lerobot": {
            "export": facts,
            "policy_config": policy_config,
            "train_config": train_config,
            "loss": loss_summary(losses),
        },  # fmt: skip
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m policy.policies.lerobot_act.make_checkpoint", description=__doc__)
    p.add_argument("--pretrained", type=Path, required=True, help="LeRobot's pretrained_model folder")
    p.add_argument("--dataset", type=Path, required=True, help="the HoNY dataset root the export was made from")
    p.add_argument("--export", type=Path, required=True, help="the LeRobot dataset ACT trained on")
    p.add_argument("--stride", type=int, default=8, help="train_lerobot.py --stride (frames per robot step)")
    p.add_argument("--losses", type=Path, default=None, help="train_lerobot.py --losses file")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    try:
        payload = build(args.pretrained, args.dataset, args.export, args.out, args.stride, args.losses)
    except (OSError, ValueError, KeyError) as e:
        print(f"make_checkpoint: {e}", file=sys.stderr)
        return 2
    os.makedirs(args.out.parent, exist_ok=True)
    checkpoint.save(args.out, payload)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
