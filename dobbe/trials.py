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
# The harder default evaluation: today's recipe (dobbe demo) lands at 80 % on it (docs/results.md), so it has room
# above and below, unlike the nominal starts where every variant scores 10/10 (and lighting alone, now at 98 %).
HARDER_TASK, HARDER_CELL = "drawer_open", "another_day"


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
    home: int | None = None  # a numbered home (sim.homes) instead of scene ``seed``

    @property
    def draw_seed(self) -> list[int]:
        """Where the conditions' draws come from: the scene (or home) and the episode."""
        return [self.seed if self.home is None else self.home, self.index]

    @property
    def start(self) -> int:
        return self.index % STARTS


def checkpoint_id(path: Path) -> str:
    return hashlib.sha1(Path(path).read_bytes()).hexdigest()[:16]


def default_out(checkpoint: Path, task: str, seed: int, ending: dict | None = None, home: int | None = None) -> Path:
    ending = ending or NO_RETRIES
    mode = ("_done" if ending["done"] else "") + (f"_retries{ending['retries']}" if ending["retries"] else "")
    scene = f"seed{seed}" if home is None else f"home{home}"
    return Path(checkpoint).resolve().parent / "conditions" / f"{task}_{scene}{mode}"


def cell_dir(out: Path, cell: str) -> Path:
    return out / cell.replace("/", "_")


def _claim_run(out: Path, checkpoint: Path, task: str, seed: int, rgb_size: tuple[int, int], cells: list[str],
               used: dict, ending: dict | None = None, home: int | None = None) -> dict[str, dict]:  # fmt: skip
    """Results in ``out`` are only ever of one checkpoint, task, scene (or home), camera size and way of ending episodes
    (``ending``: done and retries), and each cell's of one backend: ``used`` (``robot_server.runner.policy_record``)
    is recorded for the cells that have none yet, and a cell recorded with another backend is refused. Returns the
    record of each of ``cells``."""
    ending = ending or dict(NO_RETRIES)
    identity = {"checkpoint": checkpoint_id(checkpoint), "task": task, "seed": seed, "home": home,
                "rgb_size": list(rgb_size), **ending}  # fmt: skip
    f = out / RUN_FILE
    run = json.loads(f.read_text()) if f.is_file() else dict(identity)
    old = {key: run.get(key, NO_RETRIES.get(key)) for key in identity}  # absent: what runs before it meant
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
    env = conditions.episode_env(
        job.task, job.seed, cell.conditions, job.draw_seed, rgb_size=job.rgb_size, home=job.home
    )
    session = sim_session(env, acting, kinematics, job.task, done=job.done, retries=job.retries)
    try:
        from robot_server.runner import run_one

        r = run_one(session, job.start, job.index)
    finally:
        session.close()
    scene = {"seed": job.seed} if job.home is None else {"home": job.home}
    result = {"cell": job.cell, "index": job.index, **scene, **r.summary(), "backend": acting.backend,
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
         rgb_size: tuple[int, int], backend: str, ending: dict | None = None,
         home: int | None = None) -> tuple[list[EpisodeJob], dict[str, list[dict]]]:  # fmt: skip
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
                                       **(ending or NO_RETRIES), home=home))  # fmt: skip
    return jobs, done


def evaluate_conditions(checkpoint: Path, task: str, cells: list[str], seed: int = 0, episodes: int = EPISODES,
                        out: Path | None = None, rgb_size: tuple[int, int] = (640, 480), backend: str = "auto",
                        workers: int = 0, progress: bool = True, done: bool = False,
                        retries: int = 0) -> CellResults:  # fmt: skip
    """Per cell, the results of its ``episodes`` episodes (run now or read back from ``out``), with the record of
    the policy that ran them. ``done``: episodes end on the policy's done head (success judged at the end);
    ``retries``: attempts after one that ends without it (``robot_server.runner.RETRY_ON``)."""
    ending = {"done": bool(done), "retries": int(retries)}
    scene = Scene(seed, None, Path(out) if out is not None else None)
    return _evaluate(checkpoint, task, cells, [scene], episodes, rgb_size, backend, workers, progress, ending)[scene]


def evaluate_homes(checkpoint: Path, task: str, homes: list[int], cells: list[str] = ("nominal",),
                   episodes: int = STARTS, out: Path | None = None, rgb_size: tuple[int, int] = (640, 480),
                   backend: str = "auto", workers: int = 0, progress: bool = True, done: bool = False,
                   retries: int = 0) -> dict[int, CellResults]:  # fmt: skip
    """``evaluate_conditions`` in each numbered home of ``homes`` (``sim.homes``; the zero-shot protocol uses the
    held-out ``EVAL_HOMES``), every home's episodes in one pool; each home's results under ``out/home<N>``."""
    ending = {"done": bool(done), "retries": int(retries)}
    scenes = [Scene(0, h, Path(out) / f"home{h}" if out is not None else None) for h in homes]
    found = _evaluate(checkpoint, task, cells, scenes, episodes, rgb_size, backend, workers, progress, ending)
    return {s.home: found[s] for s in scenes}


@dataclass(frozen=True)
class Scene:
    """Where episodes run: scene ``seed`` or numbered ``home``, their results under ``out`` (None: the default)."""

    seed: int
    home: int | None
    out: Path | None


def _evaluate(checkpoint: Path, task: str, cells: list[str], scenes: list[Scene], episodes: int,
              rgb_size: tuple[int, int], backend: str, workers: int, progress: bool,
              ending: dict) -> dict[Scene, CellResults]:  # fmt: skip
    from robot_server.runner import policy_record
    from sim import conditions

    for c in cells:
        conditions.parse_cell(c)  # unknown names fail here, before any work
    checkpoint = Path(checkpoint).resolve()
    used = policy_record(_load_policy(str(checkpoint), backend))
    jobs, results, records = [], {}, {}
    for scene in scenes:
        out = scene.out or default_out(checkpoint, task, scene.seed, ending, scene.home)
        out.mkdir(parents=True, exist_ok=True)
        records[scene] = _claim_run(out, checkpoint, task, scene.seed, rgb_size, cells, used, ending, scene.home)
        todo, results[scene] = plan(checkpoint, task, scene.seed, cells, episodes, out, rgb_size, used["backend"],
                                    ending, scene.home)  # fmt: skip
        skipped = sum(map(len, results[scene].values()))
        if todo and skipped and progress:
            print(f"{out}: {skipped} episodes already done, {len(todo)} to run", file=sys.stderr)
        jobs += todo
    if jobs:
        by_job = {(s.seed, s.home): results[s] for s in scenes}
        bar = progress_bar(total=len(jobs), desc="episodes", unit="ep", disable=not progress, file=sys.stderr)
        try:
            for job, r in _run(jobs, workers):
                by_job[(job.seed, job.home)][r["cell"]].append(r)
                bar.update(1)
        finally:
            bar.close()
    for per_cell in results.values():
        for rs in per_cell.values():
            rs.sort(key=lambda r: r["index"])
    return {s: CellResults(results[s], records[s]) for s in scenes}


def _run(jobs: list[EpisodeJob], workers: int):
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    if workers == 1:
        _worker_init()
        for job in jobs:
            yield job, run_episode(job)
        return
    ctx = multiprocessing.get_context("spawn")  # MuJoCo's GL contexts and torch do not survive fork
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init) as pool:
        futures = {pool.submit(run_episode, j): j for j in jobs}
        for future in as_completed(futures):
            yield futures[future], future.result()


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


def homes_summary(checkpoint: Path, task: str, results: dict[int, CellResults], seconds: float) -> dict:
    """The zero-shot evaluation's JSON summary: per cell, the rate pooled over the homes (its Wilson interval, and
    the interval from resampling whole homes, which counts how much homes differ) and each home's rate."""
    from .intervals import cluster_bootstrap

    cells = list(next(iter(results.values())).keys()) if results else []
    pooled = {}
    for cell in cells:
        per_home = {h: rates(rs)[cell] for h, rs in results.items()}
        total = Rate(sum(r.successes for r in per_home.values()), sum(r.episodes for r in per_home.values()))
        lo, hi = cluster_bootstrap([(r.successes, r.episodes) for r in per_home.values() if r.episodes])
        pooled[cell] = {**total.as_dict(), "homes_bootstrap95": [round(lo, 4), round(hi, 4)],
                        "per_home": {str(h): r.as_dict() for h, r in per_home.items()}}  # fmt: skip
    return {"checkpoint": str(checkpoint), "task": task, "homes": sorted(results), "wall_seconds": round(seconds, 1),
            "conditions": pooled}  # fmt: skip


def homes_table(report: dict) -> str:
    """One row per cell: pooled k/n, its Wilson interval, the homes-resampled interval, and the homes' own rates."""
    lines = [
        "| condition | homes | success | 95 % Wilson | 95 % over homes | per home |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for cell, c in report["conditions"].items():
        (wlo, whi), (blo, bhi) = c["wilson95"], c["homes_bootstrap95"]
        each = " ".join(f"{h}:{r['successes']}/{r['episodes']}" for h, r in c["per_home"].items())
        lines.append(f"| {cell} | {len(c['per_home'])} | {c['successes']}/{c['episodes']} = "
                     f"{100 * c['success_rate']:.0f} % | [{100 * wlo:.0f}, {100 * whi:.0f}] | "
                     f"[{100 * blo:.0f}, {100 * bhi:.0f}] | {each} |")  # fmt: skip
    return "\n".join(lines)
