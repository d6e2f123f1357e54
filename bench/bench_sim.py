"""Simulator speed: RGB-D render rate of the iPhone camera, physics rate, and the time to record
24 drawer_open demos with `sim-stick record` (target: under 2 minutes on 2 cores)."""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sim import tasks  # first: `sim` picks MuJoCo's offscreen GL backend
from sim.cli import RecordJob, record
from sim.stick import SUBSTEPS, StickSim


def render_rate(size: tuple[int, int], shadows: bool, frames: int = 60) -> float:
    task = tasks.make("drawer_open", seed=0, shadows=shadows)
    start = task.stick_starts()[12]
    stick = StickSim(task, start, rgb_size=size)
    stick.camera.render(stick.data)
    t0 = time.perf_counter()
    for _ in range(frames):
        stick.camera.render(stick.data)
    dt = time.perf_counter() - t0
    stick.close()
    return frames / dt


def physics_rate(frames: int = 300) -> float:
    import mujoco

    task = tasks.make("drawer_open", seed=0)
    stick = StickSim(task, task.stick_starts()[0], render=False)
    t0 = time.perf_counter()
    mujoco.mj_step(stick.model, stick.data, nstep=frames * SUBSTEPS)
    return frames * SUBSTEPS / (time.perf_counter() - t0)


def run(workdir: Path) -> dict:
    out = {"render": {}}
    for size in ((1280, 720), (640, 480)):
        for shadows in (True, False):
            out["render"][f"{size[0]}x{size[1]} RGB + 256x192 depth, shadows {'on' if shadows else 'off'}"] = (
                render_rate(size, shadows)
            )
    out["physics_steps_per_s"] = physics_rate()
    shutil.rmtree(workdir, ignore_errors=True)
    jobs = [RecordJob("drawer_open", 0, i, (5, 5), workdir, (640, 480), "landscape", True, False) for i in range(24)]
    t0 = time.perf_counter()
    results = record(jobs, progress=False)
    out["record_24_s"] = time.perf_counter() - t0
    out["record_24_ok"] = sum(r.success for r in results)
    out["record_24_frames"] = int(np.sum([r.frames for r in results]))
    return out


def markdown(r: dict) -> str:
    lines = ["## Simulator (`sim`)", "", "| render (one process) | frames/s |", "| --- | ---: |"]
    lines += [f"| {k} | {v:.1f} |" for k, v in r["render"].items()]
    lines += [
        "",
        f"Physics (drawer scene with the Stick, 1/600 s steps): {r['physics_steps_per_s']:.0f} steps/s "
        f"({r['physics_steps_per_s'] / SUBSTEPS:.0f} frames/s of 30 fps video without rendering).",
        "",
        f"`sim-stick record --task drawer_open --n 24` (640x480, shadows, 2 processes): {r['record_24_s']:.0f} s for "
        f"{r['record_24_ok']}/24 successful demos, {r['record_24_frames']} frames (target: under 120 s).",
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    work = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.gettempdir()) / "sim_bench"
    print(markdown(run(work)))
