"""``dobbe zero-shot``: policies taught in many numbered homes (``sim.homes``), scored in homes they never saw.

Each point of the curve is ``H x D``: the first ``D`` demonstrations of each of homes ``0 .. H-1``. One corpus
(``dobbe homes``, resumable) holds every point's demonstrations, each home recorded as many times as the most
demanding point needs; a point's dataset is a folder of links into it, so points share recordings and frame
caches. Each point trains one policy (the ``cpu`` config plus ``train_overrides``; reused when trained already
from the same dataset and settings) and is evaluated by ``robot-server`` on the simulated Stretch in the held-out
``EVAL_HOMES`` (``dobbe eval --homes``, resumable). Every point reports what it cost: recording (the worker
seconds of its demonstrations), training and evaluation.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

from .demo import Stages
from .experiments import _train_once
from .homes import ENV, home_name, record_homes, record_path
from .trials import evaluate_homes, homes_summary

ANOTHER_DAY = ["augment=another_day"]  # the best recipe measured on another day (docs/results.md)


@dataclass(frozen=True)
class Point:
    homes: int
    demos_per_home: int

    @classmethod
    def parse(cls, text: str) -> Point:
        """``HxD``, e.g. ``20x2``."""
        try:
            homes, demos = (int(v) for v in text.lower().split("x"))
        except ValueError:
            raise ValueError(f"point {text!r}: want HOMESxDEMOS, e.g. 20x2") from None
        if homes < 1 or demos < 1:
            raise ValueError(f"point {text!r}: needs at least one home and one demo per home")
        return cls(homes, demos)

    @property
    def label(self) -> str:
        return f"{self.homes}x{self.demos_per_home}"


def demos_needed(points: list[Point]) -> dict[int, int]:
    """Per home, the most demonstrations any point takes from it."""
    need: dict[int, int] = {}
    for p in points:
        for h in range(p.homes):
            need[h] = max(need.get(h, 0), p.demos_per_home)
    return need


def record_corpus(corpus: Path, task: str, points: list[Point], workers: int = 0, size: tuple[int, int] = (640, 480),
                  shadows: bool = True) -> float:  # fmt: skip
    """Every home's demonstrations for ``points``, recorded (or found) in ``corpus``; the worker seconds one
    demonstration took to record, convert and check, averaged over the homes whose last run recorded some."""
    need = demos_needed(points)
    record_homes(corpus, task, sorted(need), need, size=size, shadows=shadows, workers=workers)
    records = [json.loads(record_path(corpus, h).read_text()) for h in need]
    recorded = [(r["seconds"], r["recorded_now"]) for r in records if r["recorded_now"]]
    return sum(s for s, _ in recorded) / sum(n for _, n in recorded) if recorded else 0.0


def subset(corpus: Path, out: Path, task: str, point: Point) -> Path:
    """A dataset of the first ``demos_per_home`` trajectories of each of the point's homes: links into the
    corpus's dataset, rebuilt each time so it never holds another point's demonstrations."""
    root = out / "dataset"
    for h in range(point.homes):
        src = corpus / "dataset" / task / home_name(h) / ENV
        names = sorted(p.name for p in src.iterdir() if p.is_dir() and not p.name.startswith("."))[
            : point.demos_per_home
        ]
        if len(names) < point.demos_per_home:
            raise ValueError(f"{src}: {len(names)} trajectories, point {point.label} needs {point.demos_per_home}")
        dst = root / task / home_name(h) / ENV
        dst.mkdir(parents=True, exist_ok=True)
        for old in dst.iterdir():
            if old.name not in names:
                old.unlink()
        for name in names:
            link = dst / name
            if not link.is_symlink():
                link.symlink_to(os.path.relpath((src / name).resolve(), dst))
    for stale in (root / task).iterdir():
        if stale.name not in {home_name(h) for h in range(point.homes)}:
            for link in (stale / ENV).iterdir():
                link.unlink()
            (stale / ENV).rmdir()
            stale.rmdir()
    return root


def refuse_seen(checkpoint_path: Path, eval_homes: list[int]) -> None:
    """ValueError when a held-out home went into the policy: its demonstrations or its encoder's pretraining
    frames (``policy.provenance.seen_homes``). A score there would not be zero-shot."""
    from policy import checkpoint
    from policy.provenance import seen_among, seen_homes

    for source, overlap in seen_among(seen_homes(checkpoint.read(checkpoint_path)), eval_homes).items():
        raise ValueError(
            f"{checkpoint_path}: held-out home(s) {overlap} are among its {source}' homes: "
            "a score there is not zero-shot"
        )


def run_point(corpus: Path, out: Path, task: str, point: Point, eval_homes: list[int], episodes: int,
              overrides: list[str], seconds_per_demo: float, workers: int = 0,
              size: tuple[int, int] = (640, 480)) -> dict:  # fmt: skip
    """Train the point's policy (or reuse it) and evaluate it zero-shot in ``eval_homes``; its row."""
    folder = out / point.label
    dataset = subset(corpus, folder, task, point)
    trained = _train_once(dataset, folder / "policy", overrides, Stages())
    refuse_seen(folder / "policy" / "best.pt", eval_homes)
    t0 = time.perf_counter()
    results = evaluate_homes(folder / "policy" / "best.pt", task, eval_homes, episodes=episodes,
                             out=folder / "zero_shot", rgb_size=size, workers=workers)  # fmt: skip
    report = homes_summary(folder / "policy" / "best.pt", task, results, time.perf_counter() - t0)
    demos = point.homes * point.demos_per_home
    return {"point": point.label, "homes": point.homes, "demos_per_home": point.demos_per_home,
            "demos": demos, "record_seconds": round(seconds_per_demo * demos, 1),
            "train_seconds": round(trained.get("seconds", 0.0), 1), "best_val_loss": trained.get("best_val_loss"),
            "eval_seconds": report["wall_seconds"], "zero_shot": report["conditions"]["nominal"]}  # fmt: skip


def scaling(task: str, corpus: Path, out: Path, points: list[Point], eval_homes: list[int], episodes: int,
            overrides: list[str], workers: int = 0, size: tuple[int, int] = (640, 480),
            shadows: bool = True) -> list[dict]:  # fmt: skip
    """Every point's row (``run_point``), the corpus recorded first (at the camera ``size`` the held-out homes are
    then seen at); each row also lands in ``out/rows.json`` (``save_rows``)."""
    from sim.homes import refuse_eval_homes

    taught = range(max(p.homes for p in points))
    refuse_eval_homes(taught)
    overlap = sorted(set(taught) & set(eval_homes))
    if overlap:
        raise ValueError(f"held-out home(s) {overlap} are among the points' training homes 0..{taught[-1]}: "
                         "a score there is not zero-shot")  # fmt: skip
    per_demo = record_corpus(corpus, task, points, workers, size, shadows)
    rows = []
    for p in points:
        rows.append(run_point(corpus, out, task, p, eval_homes, episodes, overrides, per_demo, workers, size))
        save_rows(out / "rows.json", rows[-1])
    return rows


def save_rows(path: Path, row: dict) -> list[dict]:
    """``row`` into the rows file at ``path``, in place of an earlier row of its point: a later invocation with
    other points adds to the file rather than replacing it. Written atomically, so a kill leaves the earlier file
    whole."""
    from stick_data.atomic import write_bytes_atomic

    rows = json.loads(path.read_text()) if path.is_file() else []
    rows = [r for r in rows if r["point"] != row["point"]] + [row]
    write_bytes_atomic(path, json.dumps(rows, indent=1).encode())
    return rows


def _per_home(row: dict) -> dict[str, tuple[int, int]]:
    return {h: (r["successes"], r["episodes"]) for h, r in row["zero_shot"].get("per_home", {}).items()}


def versus_first(first: dict, row: dict) -> str:
    """``row``'s rate minus the first point's in points, with the 95 % interval that resamples the held-out homes
    both were scored in (``paired_cluster_difference``); a dash for the first row or unlike homes."""
    from .intervals import paired_cluster_difference

    a, b = _per_home(row), _per_home(first)
    if row is first or not a or sorted(a) != sorted(b):
        return "-"
    homes = sorted(a)
    lo, hi = paired_cluster_difference([a[h] for h in homes], [b[h] for h in homes])
    diff = row["zero_shot"]["success_rate"] - first["zero_shot"]["success_rate"]
    return f"{100 * diff:+.0f} [{100 * lo:+.0f}, {100 * hi:+.0f}]"


def scaling_table(rows: list[dict]) -> str:
    lines = ["| homes x demos | demos | zero-shot success | 95 % Wilson | 95 % over homes | vs the first point, paired "
             "over homes | record (s) | train (s) | eval (s) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for r in rows:
        z = r["zero_shot"]
        (wlo, whi), (blo, bhi) = z["wilson95"], z["homes_bootstrap95"]
        lines.append(f"| {r['point']} | {r['demos']} | {z['successes']}/{z['episodes']} = {100 * z['success_rate']:.0f} % "
                     f"| [{100 * wlo:.0f}, {100 * whi:.0f}] | [{100 * blo:.0f}, {100 * bhi:.0f}] | "
                     f"{versus_first(rows[0], r)} | "
                     f"{r['record_seconds']:.0f} | {r['train_seconds']:.0f} | {r['eval_seconds']:.0f} |")  # fmt: skip
    return "\n".join(lines)
