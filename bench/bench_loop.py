"""The robot server's own time per step, excluding the motion itself, with a ResNet34 RGB-D (224) policy on
2 CPU threads: observe (the sim's render stands in for the phone stream) -> preprocess (``policy.preprocess``)
-> infer -> plan (P.T conversion, safety, FK + IK) -> command (targets handed to the robot).

Baseline in the same run: the same loop with eager fp32 torch inference; ours: ONNX Runtime
(``policy.load(..., backend="onnx")``). Goal (issue 6): <= 100 ms per step, the original's 10 Hz loop.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

import sim  # noqa: F401  first: chooses MuJoCo's GL backend
from policy.data import ActionStats
from policy.preprocess import PreprocessConfig, preprocess_depth, preprocess_rgb
from policy.runtime import OnnxModel, build_model, export_onnx
from robot_server.cameras.sim import SimCamera
from robot_server.kinematics import StretchKinematics
from robot_server.planner import MotionPlanner
from robot_server.robots.sim import SimRobot
from sim.robot_env import StretchEnv

STEPS = 30
STAGES = ("observe", "preprocess", "infer", "plan", "command")


def _measure(env: StretchEnv, infer, pre: PreprocessConfig, stats: ActionStats, planner: MotionPlanner) -> dict:
    camera, robot = SimCamera(env), SimRobot(env)
    times = {s: [] for s in STAGES}
    for i in range(STEPS + 3):  # 3 warm-up steps
        env.reset(i % 10)
        t0 = time.perf_counter()
        frame = camera.read(1.0)
        t1 = time.perf_counter()
        image, d16 = preprocess_rgb(frame.rgb, pre), preprocess_depth(frame.depth)
        t2 = time.perf_counter()
        with torch.inference_mode():
            action = stats.denormalize(infer(image, d16).float().numpy())[0]
        t3 = time.perf_counter()
        plan = planner.plan(np.clip(action, -0.02, 0.02), robot.joints())  # untrained weights: keep steps small
        t4 = time.perf_counter()
        env.command(plan.targets or {}, timeout=0.0)  # hand the targets over; no physics (the motion is excluded)
        t5 = time.perf_counter()
        if i >= 3:
            for s, dt in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4), strict=True):
                times[s].append(1000 * dt)
    out = {s: float(np.median(v)) for s, v in times.items()}
    totals = np.sum([times[s] for s in STAGES], axis=0)
    out["total"], out["total_p90"] = float(np.median(totals)), float(np.percentile(totals, 90))
    compute = np.sum([times[s] for s in STAGES[1:]], axis=0)  # what the robot's computer spends after a frame
    out["compute"], out["compute_p90"] = float(np.median(compute)), float(np.percentile(compute, 90))
    return out


def run() -> dict:
    torch.set_num_threads(2)
    torch.manual_seed(0)
    model = build_model("bc", {"encoder": "resnet34", "use_depth": True}).eval()
    pre = PreprocessConfig(image_size=224, use_depth=True)
    stats = ActionStats(np.zeros(7), np.full(7, 0.01))
    kin = StretchKinematics()
    planner = MotionPlanner(kin, 0.5)
    with tempfile.TemporaryDirectory() as tmp:
        onnx = OnnxModel(export_onnx(model, 224, True, Path(tmp) / "policy.onnx"))
        with StretchEnv("drawer_open", seed=0) as env:  # 640x480 RGB + 256x192 depth, as the iPhone streams
            eager = _measure(env, model, pre, stats, planner)
            fast = _measure(env, onnx, pre, stats, planner)
    return {"eager": eager, "onnx": fast, "steps": STEPS}


def markdown(r: dict) -> str:
    e, o = r["eager"], r["onnx"]
    rows = "\n".join(f"| {s} | {e[s]:.1f} | {o[s]:.1f} |" for s in STAGES)
    verdict = "meets" if o["total"] <= 100 else "misses"
    return f"""## Robot-server loop, per step (ResNet34 RGB-D 224, 2 threads)

Median over {r["steps"]} steps on the simulated Stretch (`bench/bench_loop.py`), the motion itself excluded;
"observe" is the sim's 640x480 render standing in for the phone's USB stream.

| stage (ms) | eager torch (baseline) | ONNX Runtime (robot-server) |
| --- | --- | --- |
{rows}
| **total** (p90) | **{e["total"]:.1f}** ({e["total_p90"]:.1f}) | **{o["total"]:.1f}** ({o["total_p90"]:.1f}) |
| after the frame: preprocess to command (p90) | {e["compute"]:.1f} ({e["compute_p90"]:.1f}) | {o["compute"]:.1f} ({o["compute_p90"]:.1f}) |

ONNX loop / eager loop: **{o["total"] / e["total"]:.2f}x**; {1000 / o["total"]:.1f} Hz with the sim's render, which
{verdict} the 100 ms (10 Hz) goal of the original's loop. The render is the simulator's cost (the whole
Stretch is drawn, twice: RGB and depth); on the robot the frame arrives from the phone, and what the
robot's computer spends after it is {o["compute"]:.1f} ms ({1000 / o["compute"]:.0f} Hz).
"""
