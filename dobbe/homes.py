"""``dobbe homes``: a corpus of one task recorded in many numbered homes (``sim.homes``), resumable.

Each home is one unit of work, run in its own process (``--workers``): record the missing demonstrations with
the simulated Stick (``sim.cli.record_one``, what ``sim-stick record`` runs), convert them into the corpus's
HoNY dataset (``stick-data convert``: task/Home<N>/Env1/<demo>, openings from the recordings' metadata) and check
every trajectory of the home (``stick_data.inspection.check_trajectory``). Only then is ``homes/home<N>.json``
written (atomically), and a later run skips that home. Everything before it is redone or finished: a recording
is written under a temporary name and renamed when complete (a killed one leaves only a temporary, removed
here), ``stick-data convert`` skips trajectories already converted from the same recording and redoes the
rest. A home recorded with other settings or by another simulator version is recorded again.

    out/recordings/home<N>/<task>_<i>.r3d   the Stick's recordings
    out/dataset/<task>/Home<N>/Env1/...     the HoNY dataset (``hpr-pretrain``'s and ``policy-train``'s input)
    out/homes/home<N>.json                  the home's record: recipe, demos, frames, seconds, check
    out/summary.json                        the last run's summary

The evaluation homes (``sim.homes.EVAL_HOMES``) are refused.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

ENV = "Env1"


@dataclass(frozen=True)
class HomeJob:
    task: str
    home: int
    demos: int
    out: Path
    size: tuple[int, int]
    shadows: bool


def home_name(home: int) -> str:
    return f"Home{home}"


def recordings_recipe(job: HomeJob) -> dict:
    """What a home's recordings depend on (not how many: more demos per home keep those already recorded)."""
    from .demo import simulator_fingerprint

    return {"task": job.task, "home": job.home, "size": "x".join(map(str, job.size)), "shadows": job.shadows,
            "simulator": simulator_fingerprint(job.task)}  # fmt: skip


def recipe(job: HomeJob) -> dict:
    """What a complete home is; a home record naming another recipe is stale."""
    return {**recordings_recipe(job), "demos": job.demos}


def record_path(out: Path, home: int) -> Path:
    return out / "homes" / f"home{home}.json"


def is_done(job: HomeJob, expected: dict) -> bool:
    path = record_path(job.out, job.home)
    try:
        return json.loads(path.read_text())["recipe"] == expected
    except (OSError, ValueError, KeyError, TypeError):
        return False


def _clear_stale(job: HomeJob) -> None:
    """Recordings of another recipe (and their dataset folder) go; so do temporaries a killed writer left."""
    expected = recordings_recipe(job)
    rec = job.out / "recordings" / f"home{job.home}"
    recipe_file = rec / "recipe.json"
    stale = rec.is_dir() and (not recipe_file.is_file() or json.loads(recipe_file.read_text()) != expected)
    if stale:
        shutil.rmtree(rec)
        shutil.rmtree(job.out / "dataset" / job.task / home_name(job.home), ignore_errors=True)
    for tmp in rec.glob(".*.tmp*") if rec.is_dir() else ():
        tmp.unlink(missing_ok=True)


def run_home(job: HomeJob) -> dict:
    """Record, convert and check one home; returns its record (also written to ``homes/home<N>.json``)."""
    from sim.cli import RecordJob, record_one  # first: chooses MuJoCo's GL backend
    from stick_data import inspection
    from stick_data.atomic import write_bytes_atomic
    from stick_data.cli import main as stick_data
    from stick_data.r3d import R3DReader
    from stick_data.trajectory import Trajectory

    from .demo import _check

    t0 = time.perf_counter()
    _clear_stale(job)
    rec = job.out / "recordings" / f"home{job.home}"
    rec.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(rec / "recipe.json", json.dumps(recordings_recipe(job), indent=1).encode())
    # The home's number seeds its demos' noise, as a scene seed seeds a scene's.
    files, recorded, failed = [], 0, []
    for i in range(job.demos):
        path = rec / f"{job.task}_{i:03d}.r3d"
        if not path.is_file():
            r = record_one(
                RecordJob(job.task, job.home, i, (5, 5), rec, job.size, "landscape", job.shadows, False, job.home)
            )
            if not r.success:
                failed.append(i)
                continue
            recorded += 1
        files.append(path)
    if failed:
        raise RuntimeError(f"home {job.home}: the scripted Stick failed {job.task} from start(s) {failed}")
    dataset = job.out / "dataset"
    _check(stick_data(["convert", *map(str, files), "--out", str(dataset), "--task", job.task, "--home",
                       home_name(job.home), "--env", ENV, "--gripper-from-metadata", "--workers", "1", "--quiet"]),
           "stick-data convert")  # fmt: skip
    folder = dataset / job.task / home_name(job.home) / ENV
    checks = [inspection.check_trajectory(Trajectory(folder / f.stem)) for f in files]
    problems = [p for c in checks for p in c.problems]
    if problems:
        raise RuntimeError(f"home {job.home}: stick-data check: " + "; ".join(problems[:5]))
    frames = 0
    for f in files:
        with R3DReader(f) as r:
            frames += len(r)
    result = {"recipe": recipe(job), "demos": len(files), "recorded_now": recorded, "frames": frames,
              "seconds": round(time.perf_counter() - t0, 1), "check": f"{len(checks)} trajectories good"}  # fmt: skip
    write_bytes_atomic(record_path(job.out, job.home), json.dumps(result, indent=1).encode())
    return result


def _worker_init() -> None:
    import torch

    torch.set_num_threads(1)  # one core per home: the workers are the parallelism


def record_homes(out: Path, task: str, homes: list[int], demos: int | dict[int, int], size: tuple[int, int] = (640, 480),
                 shadows: bool = True, workers: int = 0, progress: bool = True) -> dict:  # fmt: skip
    """Every home of ``homes`` complete and checked (those already so are skipped); returns the summary.
    ``demos``: per home, or one count for all; the homes with the most demonstrations start first."""
    from sim import homes as sim_homes
    from sim import tasks
    from stick_data.atomic import write_bytes_atomic
    from stick_data.progress import progress_bar

    sim_homes.refuse_eval_homes(homes)
    if task not in tasks.names():
        raise ValueError(f"unknown task {task!r}; available: {', '.join(tasks.names())}")
    wanted = demos if isinstance(demos, dict) else dict.fromkeys(homes, demos)
    if not homes or min(wanted.get(h, 0) for h in homes) < 1:
        raise ValueError("need at least one home and one demo per home")
    t0 = time.perf_counter()
    jobs = sorted((HomeJob(task, h, wanted[h], out, size, shadows) for h in homes), key=lambda j: -j.demos)
    expected = {j.home: recipe(j) for j in jobs}
    skipped = [j.home for j in jobs if is_done(j, expected[j.home])]
    todo = [j for j in jobs if j.home not in skipped]
    done: dict[int, dict] = {}
    errors: dict[int, str] = {}
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    bar = progress_bar(total=len(jobs), initial=len(skipped), desc=f"homes ({task})", unit="home",
                       disable=not progress, file=sys.stderr)  # fmt: skip
    if skipped:
        bar.write(f"{len(skipped)} home(s) already complete and checked, skipped", file=sys.stderr)

    def finished(home: int, result: dict | None, error: BaseException | None) -> None:
        if error is None:
            done[home] = result
            bar.write(f"home {home}: {result['demos']} demos ({result['recorded_now']} recorded now), "
                      f"{result['frames']} frames, {result['seconds']:.0f} s", file=sys.stderr)  # fmt: skip
        else:
            errors[home] = str(error)
            bar.write(f"home {home}: FAILED: {error}", file=sys.stderr)
        bar.update(1)

    try:
        if workers == 1:
            for j in todo:
                try:
                    finished(j.home, run_home(j), None)
                except Exception as e:  # one home's failure is reported; the others go on
                    finished(j.home, None, e)
        elif todo:
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init) as pool:
                pending = {pool.submit(run_home, j): j.home for j in todo}
                while pending:
                    ready, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for f in ready:
                        home = pending.pop(f)
                        finished(home, f.result() if f.exception() is None else None, f.exception())
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    per_home = [r["seconds"] for r in done.values()]
    summary = {
        "task": task, "homes": len(homes), "first_home": homes[0],
        "demos_per_home": demos if isinstance(demos, int) else {str(h): wanted[h] for h in homes},
        "done_now": sorted(done), "skipped": skipped, "failed": errors, "workers": workers,
        "demos": sum(r["demos"] for r in done.values()), "frames": sum(r["frames"] for r in done.values()),
        "wall_seconds": round(wall, 1),
        "seconds_per_home": round(sum(per_home) / len(per_home), 1) if per_home else None,
        "wall_seconds_per_home": round(wall / len(done), 1) if done else None,
        "dataset": str(out / "dataset"),
    }  # fmt: skip
    write_bytes_atomic(out / "summary.json", json.dumps(summary, indent=1).encode())
    return summary


def describe(summary: dict) -> str:
    s = summary
    line = (f"{s['task']}: {len(s['done_now'])} home(s) recorded now, {len(s['skipped'])} skipped (complete), "
            f"{len(s['failed'])} failed; {s['demos']} demos, {s['frames']} frames in {s['wall_seconds']:.0f} s "
            f"with {s['workers']} worker(s)")  # fmt: skip
    if s["seconds_per_home"] is not None:
        line += f"; {s['seconds_per_home']:.0f} s per home in its worker, {s['wall_seconds_per_home']:.0f} s of wall time per home"
    return line + f" -> {s['dataset']}"
