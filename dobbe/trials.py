"""``dobbe eval CKPT --conditions ...``: a checkpoint run by the robot server's loop on the simulated Stretch in
its home under "another day" conditions (``sim.conditions``), enough episodes per condition for a 95 % Wilson
interval no wider than +-15 points.

Episode i of a cell starts from evaluation start ``i % 10`` and meets the conditions drawn from ``(scene seed,
i)``, so the 10 starts are cycled with a new draw each time, and two checkpoints meet the same days. Each
episode's result is written to ``out/CELL/episode_NNN.json`` as it finishes: a rerun skips what is done (an
interrupted evaluation resumes), and episodes run in parallel processes (``workers``).

The policy is loaded once here first, so ``auto`` is resolved once and every worker runs the backend it chose;
``out/run.json`` records, per cell, that backend, its ``policy-quantize`` report and the checkpoint's SHA-256, and
a rerun that would run a cell on another backend is refused: one cell's episodes are all of one backend.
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


class CellResults(dict):
    """Per cell, its episodes' results (oldest first); ``policy``: per cell, what ran them (``run.json``'s record)."""

    def __init__(self, results: dict[str, list[dict]], policy: dict[str, dict]):
        super().__init__(results)
        self.policy = policy


@dataclass(frozen=True)
class CellRate(Rate):
    """A cell's rate and the policy record of the backend its episodes ran on."""

    policy: dict | None = None

    def as_dict(self) -> dict:
        return {**super().as_dict(), "policy": self.policy}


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
    done: bool = False  # episodes end on the policy's done head; success is the sim's check at the end
    retries: int = 0

    @property
    def start(self) -> int:
        return self.index % STARTS


def checkpoint_id(path: Path) -> str:
    return hashlib.sha1(Path(path).read_bytes()).hexdigest()[:16]


def default_out(checkpoint: Path, task: str, seed: int, ending: dict | None = None) -> Path:
    ending = ending or NO_RETRIES
    mode = ("_done" if ending["done"] else "") + (f"_retries{ending['retries']}" if ending["retries"] else "")
    return Path(checkpoint).resolve().parent / "conditions" / f"{task}_seed{seed}{mode}"


def cell_dir(out: Path, cell: str) -> Path:
    return out / cell.replace("/", "_")


def _claim_run(out: Path, checkpoint: Path, task: str, seed: int, rgb_size: tuple[int, int], cells: list[str],
               used: dict, ending: dict | None = None) -> dict[str, dict]:  # fmt: skip
    """Results in ``out`` are only ever of one checkpoint, task, scene, camera size and way of ending episodes
    (``ending``: done and retries), and each cell's of one backend: ``used`` (``robot_server.runner.policy_record``)
    is recorded for the cells that have none yet, and a cell recorded with another backend is refused. Returns the
    record of each of ``cells``."""
    ending = ending or dict(NO_RETRIES)
    identity = {"checkpoint": checkpoint_id(checkpoint), "task": task, "seed": seed, "rgb_size": list(rgb_size),
                **ending}  # fmt: skip
    f = out / RUN_FILE
    run = json.loads(f.read_text()) if f.is_file() else dict(identity)
    old = {key: run.get(key, NO_RETRIES.get(key)) for key in identity}
    if old != identity:
        raise ValueError(f"{f}: results of another evaluation ({old}); pass another --out or delete it")
    recorded = run.setdefault("cells", {})
    for cell in cells:
        if cell in recorded:
            _same_backend(f, cell, recorded[cell], used)
        else:
            _unrecorded_episodes(out, cell, used)
            recorded[cell] = used
    write_bytes_atomic(f, json.dumps(run, indent=1).encode())
    return {cell: recorded[cell] for cell in cells}


def _same_backend(where: Path, cell: str, recorded: dict, used: dict) -> None:
    if recorded.get("backend") != used["backend"]:
        raise ValueError(f"{where}: cell {cell!r} was run with backend {recorded.get('backend')} "
                         f"({recorded.get('precision')}); this evaluation would run {used['backend']} "
                         f"({used['precision']}): resume it with --backend {recorded.get('backend')}, or pass another "
                         "--out")  # fmt: skip


def _unrecorded_episodes(out: Path, cell: str, used: dict) -> None:
    """A cell without a record (run before backends were recorded, or its run.json lost): an episode of it on disk
    that names another backend is refused; those naming none cannot be checked, and are counted as ``used``'s."""
    unnamed = 0
    for f in sorted(cell_dir(out, cell).glob("episode_*.json")):
        named = json.loads(f.read_text()).get("backend")
        if named is None:
            unnamed += 1
        elif named != used["backend"]:
            raise ValueError(f"{f}: cell {cell!r} has an episode run with backend {named}; this evaluation would run "
                             f"{used['backend']}: resume it with --backend {named}, or pass another --out")  # fmt: skip
    if unnamed:
        print(f"{out}: cell {cell!r}: the backend of its {unnamed} earlier episodes was not recorded; they are "
              f"counted as {used['backend']} ({used['precision']})", file=sys.stderr)  # fmt: skip


NO_RETRIES = {"done": False, "retries": 0}  # episodes end on the sim's check, one attempt each

_WORKER: dict = {}  # per process: the loaded policy (under "key": checkpoint, backend) and the kinematics


def _worker_init() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # one process per core: no thread oversubscription


def _load_policy(checkpoint: str, backend: str):
    """The policy as every episode runs it, kept for this process's episodes under the backend it really runs."""
    from robot_server.runner import build_policy

    acting = build_policy({"policy": checkpoint, "policy_backend": backend, "threads": 1})
    _WORKER.update(key=(checkpoint, acting.backend), policy=acting)
    return acting


def _shared(checkpoint: str, backend: str):
    if _WORKER.get("key") != (checkpoint, backend):
        _load_policy(checkpoint, backend)
    if "kinematics" not in _WORKER:
        from robot_server.kinematics import StretchKinematics

        _WORKER["kinematics"] = StretchKinematics()
    return _WORKER["policy"], _WORKER["kinematics"]


def run_episode(job: EpisodeJob) -> dict:
    """One episode of ``job``; its result is also written to ``job.result_file``."""
    import sim  # noqa: F401  (first: chooses MuJoCo's GL backend)
    from sim import conditions

    t0 = time.perf_counter()
    acting, kinematics = _shared(job.checkpoint, job.backend)
    cell = conditions.parse_cell(job.cell)
    env = conditions.episode_env(job.task, job.seed, cell.conditions, [job.seed, job.index], rgb_size=job.rgb_size)
    session = sim_session(env, acting, kinematics, job.task, done=job.done, retries=job.retries)
    try:
        from robot_server.runner import run_one

        r = run_one(session, job.start, job.index)
    finally:
        session.close()
    result = {"cell": job.cell, "index": job.index, **r.summary(), "backend": acting.backend,
              "wall_seconds": round(time.perf_counter() - t0, 2)}  # fmt: skip
    write_bytes_atomic(job.result_file, json.dumps(result).encode())
    return result


def sim_session(env, acting, kinematics, task: str, done: bool = False, retries: int = 0):
    """The robot server's session (default safety, nothing recorded) around a prepared simulated Stretch,
    keeping the worker's policy and kinematics; ``done``/``retries`` as ``robot-server``'s settings."""
    from robot_server.cameras.sim import SimCamera
    from robot_server.robots.sim import SimRobot
    from robot_server.runner import assemble_session

    robot = SimRobot(env)
    # a loaded policy has no close(): the session's close leaves it to the worker's next episode
    cfg = {"task": task, "record": False, "done": done, "retries": retries}
    return assemble_session(cfg, acting, robot, SimCamera(env), robot.success, kinematics)


def plan(checkpoint: Path, task: str, seed: int, cells: list[str], episodes: int, out: Path,
         rgb_size: tuple[int, int], backend: str,
         ending: dict | None = None) -> tuple[list[EpisodeJob], dict[str, list[dict]]]:  # fmt: skip
    """The jobs still to run and the results already on disk, per cell. Jobs go episode by episode across the
    cells, so an interrupted (or still running) evaluation has every cell's first episodes."""
    jobs, done = [], {cell: [] for cell in cells}
    for i in range(episodes):
        for cell in cells:
            f = cell_dir(out, cell) / f"episode_{i:03d}.json"
            if f.is_file():
                done[cell].append(json.loads(f.read_text()))
            else:
                jobs.append(EpisodeJob(str(checkpoint), task, seed, cell, i, rgb_size, backend, str(f),
                                       **(ending or NO_RETRIES)))  # fmt: skip
    return jobs, done


def evaluate_conditions(checkpoint: Path, task: str, cells: list[str], seed: int = 0, episodes: int = EPISODES,
                        out: Path | None = None, rgb_size: tuple[int, int] = (640, 480), backend: str = "auto",
                        workers: int = 0, progress: bool = True, done: bool = False,
                        retries: int = 0) -> CellResults:  # fmt: skip
    """Per cell, the results of its ``episodes`` episodes (run now or read back from ``out``), with the record of
    the policy that ran them. ``done``: episodes end on the policy's done head (success judged at the end);
    ``retries``: attempts after one that ends without it (``robot_server.runner.RETRY_ON``)."""
    from robot_server.runner import policy_record
    from sim import conditions

    for c in cells:
        conditions.parse_cell(c)  # unknown names fail here, before any work
    checkpoint = Path(checkpoint).resolve()
    ending = {"done": bool(done), "retries": int(retries)}
    out = Path(out) if out is not None else default_out(checkpoint, task, seed, ending)
    out.mkdir(parents=True, exist_ok=True)
    used = policy_record(_load_policy(str(checkpoint), backend))
    records = _claim_run(out, checkpoint, task, seed, rgb_size, cells, used, ending)
    jobs, results = plan(checkpoint, task, seed, cells, episodes, out, rgb_size, used["backend"], ending)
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
    return CellResults(results, records)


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


def rates(results: dict[str, list[dict]]) -> dict[str, CellRate]:
    """Per cell, its successes out of its episodes, with the policy record when ``results`` carries one."""
    policy = getattr(results, "policy", {})
    return {cell: CellRate(sum(bool(r["success"]) for r in rs), len(rs), policy.get(cell))
            for cell, rs in results.items()}  # fmt: skip


def done_scores(results: list[dict]) -> dict:
    """The done head against the simulator's check, over the episodes of one attempt (a retry changes what the
    next attempt sees): precision = P(the check holds | done ended it), recall = P(done ended it | the check held
    at some step); and the mean number of attempts over every episode."""
    single = [r for r in results if int(r.get("tries") or 1) == 1]
    done = [r for r in single if r["end_reason"] == "done"]
    tp = sum(bool(r["success"]) for r in done)
    missed = sum(r["end_reason"] != "done" and r.get("success_seen_at") is not None for r in single)
    tries = [int(r.get("tries") or 1) for r in results]
    return {"episodes": len(single), "done": len(done), "done_and_success": tp, "success_but_no_done": missed,
            "precision": tp / len(done) if done else None, "recall": tp / (tp + missed) if tp + missed else None,
            "mean_tries": sum(tries) / len(tries) if tries else None}  # fmt: skip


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
    """The evaluation's JSON summary; ``policy``: the record every cell shares (each cell also carries its own)."""
    cells = {cell: r.as_dict() for cell, r in per_cell.items()}
    records = [c.get("policy") for c in cells.values()]
    shared = records[0] if records and all(r == records[0] for r in records) else None
    return {"checkpoint": str(checkpoint), "task": task, "seed": seed, "wall_seconds": round(seconds, 1),
            "policy": shared, "conditions": cells}  # fmt: skip
