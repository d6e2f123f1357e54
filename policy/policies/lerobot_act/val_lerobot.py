"""ACT's open-loop error on held-out demonstrations, as our checkpoints measure ``val_loss``; run by the LeRobot
venv's Python, never imported by this project:

    .venv-lerobot/bin/python val_lerobot.py PRETRAINED_MODEL_DIR EXPORT_DIR --episodes 24 25 26 27 \\
        --stats '{"mean": [7 numbers], "std": [7 numbers]}' --action-steps 8

For every frame of those episodes that has an action (the last ``action-steps`` frames hold still and are left
out, as our dataset leaves them out) the first row of ACT's chunk for that frame alone against the label, both
normalized with our checkpoint's ``stats``: the mean squared error over the 7 numbers (what
``val_loss`` is for behaviour cloning), per axis too, and the gripper command's agreement at 0.5. One JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("pretrained")
    p.add_argument("export")
    p.add_argument("--episodes", type=int, nargs="+", required=True)
    p.add_argument("--stats", type=json.loads, required=True, help="our checkpoint's action statistics, JSON")
    p.add_argument("--action-steps", type=int, default=8)
    args = p.parse_args()

    import numpy as np
    import torch
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    torch.set_num_threads(1)
    config = PreTrainedConfig.from_pretrained(args.pretrained)
    config.device = "cpu"
    policy = get_policy_class(config.type).from_pretrained(args.pretrained, config=config).eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=args.pretrained,
                                         preprocessor_overrides={"device_processor": {"device": "cpu"}})  # fmt: skip
    key = next(iter(policy.config.image_features))
    ds = LeRobotDataset("local/export", root=args.export, episodes=args.episodes, video_backend="pyav")
    lengths = {int(e["episode_index"]): int(e["length"]) for e in ds.meta.episodes}
    predicted, labels = [], []
    for i in range(len(ds)):
        item = ds[i]
        if int(item["frame_index"]) >= lengths[int(item["episode_index"])] - args.action_steps:
            continue
        with torch.inference_mode():
            batch = pre({key: item[key][None]})
            batch.setdefault("observation.state", torch.zeros(1, 0))  # see serve_lerobot.py
            predicted.append(post(policy.predict_action_chunk(batch)[:, 0]).reshape(-1).numpy())
        labels.append(item["action"].numpy())
    mean, std = np.array(args.stats["mean"]), np.array(args.stats["std"])
    a, y = (np.array(predicted) - mean) / std, (np.array(labels) - mean) / std
    per_axis = ((a - y) ** 2).mean(axis=0)
    agree = float(((np.array(predicted)[:, 6] < 0.5) == (np.array(labels)[:, 6] < 0.5)).mean())
    json.dump({"frames": len(a), "mse_normalized": float(per_axis.mean()), "per_axis": per_axis.round(4).tolist(),
               "gripper_agreement": round(agree, 4)}, sys.stdout)  # fmt: skip
    print()


if __name__ == "__main__":
    main()
