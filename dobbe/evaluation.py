"""``dobbe eval``: a checkpoint run by ``robot-server`` on the simulated Stretch from the 10 evaluation starts
(``sim.robot_env.EVAL_STARTS``), for one or more scene seeds. Every episode goes through the robot server's
real loop (preprocessing, P.T conversion, safety, IK, synchronous moves) and is logged under ``out``, beside a
``run.json`` per seed that names the backend that ran the policy (``robot_server.runner.write_run_file``)."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robot_server.loop import EpisodeResult


@dataclass
class Episode:
    seed: int
    result: EpisodeResult
    log: Path | None  # the episode's .r3d
    base_pose: np.ndarray  # robot base in the world: maps the logged root-frame camera path into the scene
    policy: dict | None = None  # what computed the actions (robot_server.runner.policy_record)

    @property
    def world_path(self) -> np.ndarray:
        p = np.asarray(self.result.camera_path, dtype=np.float64)
        return p @ self.base_pose[:3, :3].T + self.base_pose[:3, 3]


def evaluate(checkpoint: str | Path, task: str, seeds: tuple[int, ...] = (0,), starts: int = 10,
             out: Path | None = None, rgb_size: tuple[int, int] = (640, 480), backend: str = "auto",
             safety: dict | None = None, depth_faults: str | None = None,
             progress: bool = True) -> list[Episode]:  # fmt: skip
    from robot_server.runner import build_session, policy_record, run_one, write_run_file

    episodes: list[Episode] = []
    for seed in seeds:
        log_dir = None if out is None else out / f"seed{seed}"
        cfg = {"policy": str(checkpoint), "robot": "sim", "task": task, "seed": seed, "rgb_size": list(rgb_size),
               "policy_backend": backend, "safety": safety or {}, "log_dir": str(log_dir) if log_dir else None,
               "record": log_dir is not None, "sim_depth_faults": depth_faults}  # fmt: skip
        session = build_session(cfg)
        try:
            if log_dir is not None:
                write_run_file(log_dir, cfg, session.policy)
            provenance = policy_record(session.policy)
            for i in range(starts):
                r = run_one(session, i, i)
                log = log_dir / f"episode_{i:03d}.r3d" if log_dir else None
                episodes.append(Episode(seed, r, log, session.robot.env.base_pose.copy(), provenance))
                if progress:
                    print(f"  seed {seed} start {i}: {'success' if r.success else 'failure'} ({r.end_reason}, "
                          f"{r.steps} steps, {r.seconds:.1f} s)", file=sys.stderr, flush=True)  # fmt: skip
        finally:
            session.close()
    return episodes


def grasp_camera_position(task: str, seed: int) -> np.ndarray:
    """Where the iPhone camera is while the fingers hold the handle: the paths' destination in the scene."""
    from hardware import DOBBE_MOUNT
    from sim import tasks

    return (tasks.make(task, seed=seed).grasp_pose() @ DOBBE_MOUNT.transform())[:3, 3]


def table(episodes: list[Episode]) -> str:
    lines = ["| seed | start | success | steps | end | seconds |", "| --- | --- | --- | --- | --- | --- |"]
    for e in episodes:
        r = e.result
        lines.append(f"| {e.seed} | {r.start} | {'yes' if r.success else 'no'} | {r.steps} | {r.end_reason} | "
                     f"{r.seconds:.1f} |")  # fmt: skip
    return "\n".join(lines)
