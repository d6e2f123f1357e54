"""``sim-stick``: record scripted Stick demonstrations in the simulated home as ``.r3d`` files.

    sim-stick tasks
    sim-stick record --task drawer_open --n 24 --grid 5x5 --seed 0 --out recordings/

Every demo of one run shares the scene (the task seed: one home, one fixture, as a user records
24 demos in one place); demo i starts at grid cell i (row by row, cycling when n exceeds the
grid) with its own expert noise. A demo whose task check fails is reported and not written.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stick_data.progress import progress_bar

from . import tasks


@dataclass(frozen=True)
class RecordJob:
    task: str
    seed: int
    index: int
    grid: tuple[int, int]
    out: Path
    rgb_size: tuple[int, int]
    orientation: str
    shadows: bool
    depth_faults: bool
    home: int | None = None  # a numbered home (sim.homes) instead of the scene seed's room and fixture


@dataclass
class RecordResult:
    index: int
    success: bool
    frames: int
    path: str | None
    seconds: float


def record_one(job: RecordJob) -> RecordResult:
    from .stick import StickSim  # imported in the worker (spawn): keeps the parent light

    t0 = time.perf_counter()
    task = tasks.make(job.task, seed=job.seed, shadows=job.shadows, home=job.home)
    starts = task.stick_starts(job.grid)
    start = starts[job.index % len(starts)]
    rng = np.random.default_rng([job.seed, job.index])
    sim = StickSim(task, start, rgb_size=job.rgb_size)
    try:
        result = sim.play(task.expert(start, rng), start, out=job.out / f"{job.task}_{job.index:03d}.r3d",
                          orientation=job.orientation,
                          depth_faults=np.random.default_rng([job.seed, job.index, 1]) if job.depth_faults else None)  # fmt: skip
    finally:
        sim.close()
    return RecordResult(job.index, result.success, result.frames, str(result.path) if result.path else None,
                        time.perf_counter() - t0)  # fmt: skip


def record(jobs: list[RecordJob], workers: int = 0, progress: bool = True) -> list[RecordResult]:
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    bar = progress_bar(total=len(jobs), desc="record", unit="demo", disable=not progress, file=sys.stderr)
    results = []
    try:
        if workers == 1:
            for job in jobs:
                results.append(record_one(job))
                bar.update(1)
        else:
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
                for r in pool.map(record_one, jobs):
                    results.append(r)
                    bar.update(1)
                    if not r.success:
                        bar.write(f"demo {r.index}: task not completed, not written", file=sys.stderr)
    finally:
        bar.close()
    return sorted(results, key=lambda r: r.index)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH, got {text!r}") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"sizes must be positive, got {text!r}")
    return w, h


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sim-stick", description="The simulated Stick: record demonstrations as .r3d files."
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser("tasks", help="print the task names, one per line").set_defaults(handler=run_tasks)
    r = sub.add_parser("record", help="record scripted demonstrations", description=__doc__.split("\n\n")[1])
    r.add_argument("--task", required=True, help="task name (see `sim-stick tasks`)")
    r.add_argument("--n", type=int, default=24, help="number of demonstrations (default 24)")
    r.add_argument(
        "--grid", type=_size, default=(5, 5), metavar="CxR", help="start grid, lateral x vertical (default 5x5)"
    )
    r.add_argument("--seed", type=int, default=0, help="scene seed: fixture pose, colours, lighting (default 0)")
    r.add_argument("--home", type=int, default=None,
                   help="a numbered home (sim.homes: room, furniture, lights, fixture style) instead of the seed's scene")  # fmt: skip
    r.add_argument("--out", type=Path, required=True, help="folder for the .r3d files")
    r.add_argument("--size", type=_size, default=(640, 480), metavar="WxH",
                   help="RGB size of the landscape camera (default 640x480; depth is always 256x192)")  # fmt: skip
    r.add_argument("--portrait", action="store_true", help="store frames as a phone held upright would")
    r.add_argument("--no-shadows", action="store_true", help="render without shadows (~2x faster)")
    r.add_argument("--depth-faults", action="store_true", help="add LiDAR-like depth noise, holes and edge bleeding")
    r.add_argument("--workers", type=int, default=0, help="parallel processes (default: one per core)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(handler=run_record)
    st = sub.add_parser("strip", help="write a PNG strip of frames (RGB over depth) of a recording")
    st.add_argument("recording", type=Path, help="a .r3d file")
    st.add_argument("--out", type=Path, required=True, help="PNG to write")
    st.add_argument("--frames", type=int, default=6, help="number of evenly spaced frames (default 6)")
    st.set_defaults(handler=run_strip)
    return p


def run_tasks(args: argparse.Namespace) -> int:
    for name in tasks.names():
        print(name)
    return 0


def run_record(args: argparse.Namespace) -> int:
    if args.task not in tasks.names():
        print(f"sim-stick: unknown task {args.task!r}; available: {', '.join(tasks.names())}", file=sys.stderr)
        return 2
    if args.n < 1:
        print("sim-stick: --n must be at least 1", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    jobs = [RecordJob(args.task, args.seed, i, args.grid, args.out, args.size,
                      "portrait" if args.portrait else "landscape", not args.no_shadows, args.depth_faults, args.home)
            for i in range(args.n)]  # fmt: skip
    t0 = time.perf_counter()
    results = record(jobs, args.workers, progress=not args.quiet)
    ok = [r for r in results if r.success]
    frames = sum(r.frames for r in ok)
    print(
        f"{len(ok)}/{len(results)} demos of {args.task} recorded ({frames} frames, {time.perf_counter() - t0:.1f} s) -> {args.out}"
    )
    for r in results:
        if not r.success:
            print(f"  failed  demo {r.index}: task not completed, not written")
    return 0 if len(ok) == len(results) else 1


def frame_strip(recording: Path, frames: int = 6, height: int = 180) -> np.ndarray:
    """Evenly spaced frames of a recording, RGB on top and depth (turbo colour map) below."""
    import cv2

    from stick_data.r3d import R3DReader

    with R3DReader(recording) as r:
        picks = np.linspace(0, len(r) - 1, max(1, frames)).round().astype(int)
        tiles = []
        for i in picks:
            rgb = r.read_rgb(int(i))
            w = round(rgb.shape[1] * height / rgb.shape[0])
            depth = np.nan_to_num(r.read_depth(int(i)), nan=0.0, posinf=0.0)
            d8 = (np.clip(depth / max(float(np.percentile(depth, 99)), 1e-3), 0, 1) * 255).astype(np.uint8)
            depth_rgb = cv2.cvtColor(cv2.applyColorMap(d8, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
            tiles.append(np.concatenate([cv2.resize(rgb, (w, height)), cv2.resize(depth_rgb, (w, height))], axis=0))
    return np.concatenate(tiles, axis=1)


def run_strip(args: argparse.Namespace) -> int:
    import cv2

    from stick_data.r3d import R3DError

    try:
        strip = frame_strip(args.recording, args.frames)
    except R3DError as e:
        print(f"sim-stick: {e}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), cv2.cvtColor(strip, cv2.COLOR_RGB2BGR))
    print(f"{args.out}: {strip.shape[1]}x{strip.shape[0]}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.handler(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
