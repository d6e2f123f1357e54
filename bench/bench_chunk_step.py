"""What one robot step costs the chunked, temporal policy (``method=chunk``) beside behaviour cloning, both as the
``cpu`` recipe builds them (small CNN, 96 px, RGB-D) on 2 CPU threads: ``Policy.act`` on a 640x480 camera frame
and its depth, preprocessing included, each step after the first reading the remembered history and chunks.

Baseline in the same run: the BC policy through the same ``Policy.act`` on torch. The chunked policy encodes only
the new frame per step (the history's older tokens are kept), so its step should cost about BC's plus the head.
Camera rate: Record3D streams at 30 fps at most, so a step under 33 ms keeps up with it.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from policy.data import ActionStats
from policy.policies import kind_for
from policy.preprocess import PreprocessConfig
from policy.runtime import Policy

STEPS = 200
MODEL = {"encoder": "small_cnn", "use_depth": True}
CAMERA_FRAME_MS = 1000 / 30


def _policy(method: dict) -> Policy:
    kind = kind_for(method)
    model = kind.build(MODEL).eval()
    return Policy(kind, model, ActionStats(np.zeros(7), np.ones(7)), PreprocessConfig(image_size=96), 0.5,
                  "landscape", {"method": method, "model": MODEL}, torch.device("cpu"))  # fmt: skip


def _step_ms(p: Policy, frames: np.ndarray, depth: np.ndarray) -> tuple[float, float]:
    times = []
    p.reset()
    for i in range(STEPS + 5):
        t0 = time.perf_counter()
        p.act(frames[i % len(frames)], depth[i % len(depth)])
        if i >= 5:  # warm-up
            times.append(1000 * (time.perf_counter() - t0))
    return float(np.median(times)), float(np.percentile(times, 90))


def run() -> dict:
    torch.set_num_threads(2)
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (8, 480, 640, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 3.0, (8, 192, 256)).astype(np.float32)
    bc = _step_ms(_policy({"name": "bc"}), frames, depth)
    chunk = _step_ms(_policy({"name": "chunk", "history": 2, "chunk": 4}), frames, depth)
    return {"bc": bc, "chunk": chunk, "steps": STEPS}


def markdown(r: dict) -> str:
    (bc, bc90), (ch, ch90) = r["bc"], r["chunk"]
    verdict = "keeps up with" if ch90 < CAMERA_FRAME_MS else "falls behind"
    return f"""## One robot step of the chunked policy (small CNN, 96 px, RGB-D, 2 threads)

`Policy.act` on a 640x480 frame and its depth, preprocessing included, median (p90) over {r["steps"]} steps
(`bench/bench_chunk_step.py`; untrained weights, which cost what trained ones do).

| policy | ms per step (p90) |
| --- | --- |
| behaviour cloning (baseline) | {bc:.2f} ({bc90:.2f}) |
| chunk (history 2, chunk 4, temporal ensembling) | {ch:.2f} ({ch90:.2f}) |

chunk / BC: **{ch / bc:.2f}x**; at p90 it {verdict} a 30 fps camera ({CAMERA_FRAME_MS:.1f} ms a frame).
"""


if __name__ == "__main__":
    print(markdown(run()))
