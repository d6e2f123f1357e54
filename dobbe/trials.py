"""``dobbe eval CKPT --conditions ...``: a checkpoint run by the robot server's loop on the simulated Stretch in
its home under "another day" conditions (``sim.conditions``), enough episodes per condition for a 95 % Wilson
interval no wider than +-15 points.

Episode i of a cell starts from evaluation start ``i % 10`` and meets the conditions drawn from ``(scene seed,
i)``, so the 10 starts are cycled with a new draw each time, and two checkpoints meet the same days. Each
episode's result is written to ``out/CELL/episode_NNN.json`` as it finishes: a rerun skips what is done (an
interrupted evaluation resumes), and episodes run in parallel processes (``workers``).
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from stick_data.atomic import write_bytes_atomic
from stick_data.progress import progress_bar

from .intervals import Rate

EPISODES = 50  # per cell: a 95 % Wilson half-width of 13.6 points at a 50 % rate (45 give 14.3)
STARTS = 10  # sim.robot_env.EVAL_STARTS, cycled
RUN_FILE = "run.json"
# The harder default evaluation: today's recipe (dobbe demo) lands between 40 % and 80 % on it (docs/results.md),
# so it has room above and below, unlike the nominal starts where every variant scores 10/10.
HARDER_TASK, HARDER_CELL = "drawer_open", "lighting"


@dataclass(frozen=True)
class EpisodeJob:
    checkpoint: str
    task: str
    seed: int  # the scene (the demonstrations' home)
    cell: str  # sim.conditions.parse_cell text
    index: int
    rgb_size: tuple[int, int]
    backend: str
    result_file: str

    @property
    def start(self) -> int:
        return self.index % STARTS


def checkpoint_id(path: Path) -> str:
    return hashlib.sha1(Path(path).read_bytes()).hexdigest()[:16]


def default_out(checkpoint: Path, task: str, seed: int) -> Path:
    return Path(checkpoint).resolve().parent / "conditions" / f"{task}_seed{seed}"


def cell_dir(out: Path, cell: str) -> Path:
    return out / cell.replace("/", "_")


def _claim_run(out: Path, checkpoint: Path, task: str, seed: int, rgb_size: tuple[int, int]) -> None:
    """Results in ``out`` are only ever of one checkpoint, task, scene and camera size."""
    run = {"checkpoint": checkpoint_id(checkpoint), "task": task, "seed": seed, "rgb_size": list(rgb_size)}
    f = out / RUN_FILE
    if f.is_file():
        old = json.loads(f.read_text())
        if old != run:
            raise ValueError(f"{f}: results of another evaluation ({old}); pass another --out or delete it")
        return
    write_bytes_atomic(f, json.dumps(run, indent=1).encode())


_WORKER: dict = {}  # per process: the loaded policy and the kinematics, reused by every episode


def _worker_init() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # one process per core: no thread oversubscription


def _shared(checkpoint: str, backend: str):
    key = (checkpoint, backend)
    if key not in _WORKER:
        from robot_server.kinematics import StretchKinematics
        from robot_server.runner import build_policy

        _WORKER.clear()
        _WORKER[key] = (build_policy({"policy": checkpoint, "policy_backend": backend, "threads": 1}),
                        StretchKinematics())  # fmt: skip
    return _WORKER[key]


def run_episode(job: EpisodeJob) -> dict:
    """One episode of ``job``; its result is also written to ``job.result_file``."""
    import sim  # noqa: F401  (first: chooses MuJoCo's GL backend)
    from sim import conditions

    t0 = time.perf_counter()
    acting, kinematics = _shared(job.checkpoint, job.backend)
    cell = conditions.parse_cell(job.cell)
    env = conditions.episode_env(job.task, job.seed, cell.conditions, [job.seed, job.index], rgb_size=job.rgb_size)
    session = sim_session(env, acting, kinematics, job.task)
    try:
        from robot_server.runner import run_one

        r = run_one(session, job.start, job.index)
    finally:
        session.close()
    result = {"cell": job.cell, "index": job.index, **r.summary(), "wall_seconds": round(time.perf_counter() - t0, 2)}
    write_bytes_atomic(job.result_file, json.dumps(result).encode())
    return result


def sim_session(env, acting, kinematics, task: str):
    """The robot server's session (default safety, nothing recorded) around a prepared simulated Stretch,
    keeping the worker's policy and kinematics."""
    from robot_server.backends.sim import SimCamera, SimRobot
    from robot_server.runner import assemble_session

    robot = SimRobot(env)
    # a loaded policy has no close(): the session's close leaves it to the worker's next episode
    return assemble_session({"task": task, "record": False}, acting, robot, SimCamera(env), robot.success, kinematics)


def plan(checkpoint: Path, task: str, seed: int, cells: list[str], episodes: int, out: Path,
         rgb_size: tuple[int, int], backend: str) -> tuple[list[EpisodeJob], dict[str, list[dict]]]:  # fmt: skip
    """The jobs still to run and the results already on disk, per cell. Jobs go episode by episode across the
    cells, so an interrupted (or still running) evaluation has every cell's first episodes."""
    jobs, done = [], {cell: [] for cell in cells}
    for i in range(episodes):
        for cell in cells:
            f = cell_dir(out, cell) / f"episode_{i:03d}.json"
            if f.is_file():
                done[cell].append(json.loads(f.read_text()))
            else:
                jobs.append(EpisodeJob(str(checkpoint), task, seed, cell, i, rgb_size, backend, str(f)))
    return jobs, done


def evaluate_conditions(checkpoint: Path, task: str, cells: list[str], seed: int = 0, episodes: int = EPISODES,
                        out: Path | None = None, rgb_size: tuple[int, int] = (640, 480), backend: str = "auto",
                        workers: int = 0, progress: bool = True) -> dict[str, list[dict]]:  # fmt: skip
    """Per cell, the results of its ``episodes`` episodes (run now or read back from ``out``)."""
    from sim import conditions

    for c in cells:
        conditions.parse_cell(c)  # unknown names fail here, before any work
    checkpoint = Path(checkpoint).resolve()
    out = Path(out) if out is not None else default_out(checkpoint, task, seed)
    out.mkdir(parents=True, exist_ok=True)
    _claim_run(out, checkpoint, task, seed, rgb_size)
    jobs, results = plan(checkpoint, task, seed, cells, episodes, out, rgb_size, backend)
    if jobs:
        skipped = sum(map(len, results.values()))
        if skipped and progress:
            print(f"{out}: {skipped} episodes already done, {len(jobs)} to run", file=sys.stderr)
        bar = progress_bar(total=len(jobs), desc="episodes", unit="ep", disable=not progress, file=sys.stderr)
        try:
            for r in _run(jobs, workers):
                results[r["cell"]].append(r)
                bar.update(1)
        finally:
            bar.close()
    for rs in results.values():
        rs.sort(key=lambda r: r["index"])
    return results


def _run(jobs: list[EpisodeJob], workers: int):
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    if workers == 1:
        _worker_init()
        for job in jobs:
            yield run_episode(job)
        return
    ctx = multiprocessing.get_context("spawn")  # MuJoCo's GL contexts and torch do not survive fork
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init) as pool:
        for future in as_completed([pool.submit(run_episode, j) for j in jobs]):
            yield future.result()


def rates(results: dict[str, list[dict]]) -> dict[str, Rate]:
    return {cell: Rate(sum(bool(r["success"]) for r in rs), len(rs)) for cell, rs in results.items()}


def describe(cell: str) -> str:
    from sim import conditions

    parsed = conditions.parse_cell(cell)
    if len(parsed.conditions) == 1:  # one condition: what it changes
        (c,) = parsed.conditions
        return c.description + ("" if c.severity == 1.0 else f" (severity {c.severity:g} of that)")
    return "; ".join(c.label() for c in parsed.conditions) or "the demonstrations' scene, unchanged"


def rates_table(per_cell: dict[str, Rate], first: str = "condition") -> str:
    lines = [f"| {first} | episodes | successes | success | 95 % Wilson interval |", "| --- | --- | --- | --- | --- |"]
    for cell, r in per_cell.items():
        lo, hi = r.interval
        lines.append(f"| {cell} | {r.episodes} | {r.successes} | {100 * r.rate:.0f} % | "
                     f"[{100 * lo:.0f} %, {100 * hi:.0f} %] |")  # fmt: skip
    return "\n".join(lines)


def summary(checkpoint: Path, task: str, seed: int, per_cell: dict[str, Rate], seconds: float) -> dict:
    return {"checkpoint": str(checkpoint), "task": task, "seed": seed, "wall_seconds": round(seconds, 1),
            "conditions": {cell: r.as_dict() for cell, r in per_cell.items()}}  # fmt: skip
