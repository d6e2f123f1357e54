"""LeRobot's own trainer (``lerobot-train``, lerobot 0.4.4) with two settings its CLI has no option for.

Run by the LeRobot venv's Python, never imported by this project (its torch is not ours):

    .venv-lerobot/bin/python policy/policies/lerobot_act/train_lerobot.py --stride 8 --inputs observation.images.wrist \
        --losses OUT/losses.jsonl -- <lerobot-train arguments>

- ``--stride S``: ACT's action chunk holds every S-th frame's action (frames t, t+S, t+2S, ...) instead of
  consecutive frames. Our robot takes one action per step and each action spans ``data.k`` frames (the
  export's ``--action-steps``), so with S = k row j of a chunk is the action of the robot's step j from now,
  which is what ACT's temporal ensembling (in ``select_action``) assumes of its rows.
- ``--inputs KEY[,KEY...]``: the observation features ACT reads. ``lerobot-train`` takes every
  ``observation.*`` feature of the dataset; the robot's policy sees only the camera frames, not the
  exported camera pose or gripper opening.
- ``--losses FILE``: one JSON line per optimizer step (step, loss, l1, kld, seconds), the loss curve.

Everything else is ``lerobot.scripts.lerobot_train.train`` as released.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--stride", type=int, default=1)
    p.add_argument("--inputs", default="")
    p.add_argument("--losses", default=None)
    args, rest = p.parse_known_args()
    if rest and rest[0] == "--":
        rest = rest[1:]

    from lerobot.datasets.utils import dataset_to_policy_features
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.scripts import lerobot_train

    stride = args.stride
    ACTConfig.action_delta_indices = property(lambda self: list(range(0, stride * self.chunk_size, stride)))

    keys = [k for k in args.inputs.split(",") if k]
    if keys:
        original_make_policy = lerobot_train.make_policy

        def make_policy(cfg, ds_meta=None, **kwargs):
            features = dataset_to_policy_features(ds_meta.features)
            missing = sorted(set(keys) - set(features))
            if missing:
                raise SystemExit(f"train_lerobot: no feature(s) {missing} in the dataset; it has {sorted(features)}")
            cfg.input_features = {k: features[k] for k in keys}
            return original_make_policy(cfg=cfg, ds_meta=ds_meta, **kwargs)

        lerobot_train.make_policy = make_policy

    if args.losses:
        original_update = lerobot_train.update_policy
        log = open(args.losses, "a", buffering=1)  # noqa: SIM115  (open for the whole run)
        counter = {"step": 0, "t0": time.perf_counter()}

        def update_policy(metrics, *a, **kw):
            metrics, output = original_update(metrics, *a, **kw)
            counter["step"] += 1
            row = {"step": counter["step"], "loss": float(metrics.loss.val),
                   "seconds": round(time.perf_counter() - counter["t0"], 2)}  # fmt: skip
            row.update({k: float(v) for k, v in (output or {}).items() if isinstance(v, int | float)})
            log.write(json.dumps(row) + "\n")
            return metrics, output

        lerobot_train.update_policy = update_policy

    sys.argv = [sys.argv[0], *rest]
    lerobot_train.main()


if __name__ == "__main__":
    main()
