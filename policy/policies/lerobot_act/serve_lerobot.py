"""A LeRobot policy answering observations over stdin/stdout, run by the LeRobot venv's Python.

    .venv-lerobot/bin/python serve_lerobot.py PRETRAINED_MODEL_DIR [--threads N]

Never imported by this project: LeRobot's torch cannot be loaded beside ours. ``process.LeRobotProcess`` starts
it. The policy and its pre/post-processors are LeRobot's own (``PreTrainedPolicy.from_pretrained``,
``make_pre_post_processors`` from the same folder), called as ``lerobot-eval`` calls them, so ACT's action
chunking and temporal ensembling run inside its ``select_action``.

Protocol, one request at a time. Each request is one JSON line on stdin, a step's line followed by its frame:

- ``{"op": "step", "shape": [1, 3, H, W], "nbytes": N}`` then N bytes of little-endian float32 (the frame,
  RGB in [0, 1], channels first) -> ``{"action": [7 floats], "ms": compute milliseconds}``;
- ``{"op": "first", ...}`` as ``step`` -> the first row of the chunk ``predict_action_chunk`` gives for that frame
  alone, de-normalized: the action without ACT's memory, which it neither reads nor changes;
- ``{"op": "reset"}`` -> ``{"ok": true}`` (``policy.reset()``: a new episode, the ensembler emptied);
- ``{"op": "close"}`` -> exits.

Each answer is one JSON line on stdout; ``{"error": "..."}`` when a request fails. The first line, before any
request, is ``{"ready": true, ...}`` with what was loaded. Everything else LeRobot prints goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("pretrained")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()

    # Only the answers may reach the parent's pipe: anything printed by a library goes to stderr.
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "w", buffering=1)
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    requests = sys.stdin.buffer

    import numpy as np
    import torch
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    torch.set_num_threads(args.threads)
    config = PreTrainedConfig.from_pretrained(args.pretrained)
    config.device = "cpu"
    policy = get_policy_class(config.type).from_pretrained(args.pretrained, config=config).eval()
    preprocessor, postprocessor = make_pre_post_processors(
        policy.config, pretrained_path=args.pretrained, preprocessor_overrides={"device_processor": {"device": "cpu"}}
    )
    images = list(policy.config.image_features)
    if len(images) != 1:
        raise SystemExit(f"serve_lerobot: expected one camera among the policy's inputs, got {images}")
    policy.reset()

    def answer(obj: dict) -> None:
        answers.write(json.dumps(obj) + "\n")

    answer({"ready": True, "type": config.type, "image_key": images[0], "inputs": sorted(policy.config.input_features),
            "chunk_size": getattr(config, "chunk_size", None), "n_action_steps": getattr(config, "n_action_steps", None),
            "temporal_ensemble_coeff": getattr(config, "temporal_ensemble_coeff", None),
            "torch": torch.__version__, "threads": torch.get_num_threads()})  # fmt: skip

    while True:
        line = requests.readline()
        if not line:
            return
        try:
            request = json.loads(line)
            op = request.get("op")
            if op == "close":
                return
            if op == "reset":
                policy.reset()
                answer({"ok": True})
                continue
            if op not in ("step", "first"):
                answer({"error": f"unknown op {op!r}"})
                continue
            data = requests.read(int(request["nbytes"]))
            t0 = time.perf_counter()
            frame = torch.from_numpy(np.frombuffer(data, dtype="<f4").reshape(request["shape"]).copy())
            with torch.inference_mode():
                batch = preprocessor({images[0]: frame})
                # ACT 0.4.4 takes the device of its zero latent (no VAE at inference) from observation.state even
                # when the robot state is not among its inputs: an empty tensor gives the device and nothing else.
                batch.setdefault("observation.state", torch.zeros(1, 0))
                chosen = policy.select_action(batch) if op == "step" else policy.predict_action_chunk(batch)[:, 0]
                action = postprocessor(chosen)
            ms = 1000 * (time.perf_counter() - t0)
            answer({"action": action.reshape(-1).float().tolist(), "ms": round(ms, 2)})
        except Exception as e:  # the parent decides what a failed step means; this process stays up
            answer({"error": f"{type(e).__name__}: {e}"})


if __name__ == "__main__":
    main()
