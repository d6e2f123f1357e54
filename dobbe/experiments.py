"""``dobbe suite`` (every sim task family, the paper's results table) and ``dobbe ablate NAME`` (one factor
varied on one task, the rest as in ``dobbe demo``). Recordings and datasets are shared between the variants
of one run; every policy is trained with the ``cpu`` config and evaluated by ``robot-server`` on the
simulated Stretch from the 10 evaluation starts."""

from __future__ import annotations

import datetime
import json
import os
import platform
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from stick_data.atomic import write_bytes_atomic
from stick_data.trajectory import LABELS, files_named

from .demo import DemoOptions, Stages, build_dataset, encoder_overrides, record_demos, train_policy
from .evaluation import evaluate
from .intervals import Rate, compare
from .trials import EPISODES, evaluate_conditions, rates


@dataclass(frozen=True)
class Evaluation:
    """How variants are evaluated: the 10 nominal starts (``cells`` empty, the old protocol), or ``episodes``
    episodes per "another day" cell (``sim.conditions``) with intervals."""

    cells: tuple[str, ...] = ()
    episodes: int = EPISODES
    workers: int = 0


def _variant(out: Path, dataset: Path, opts: DemoOptions, name: str, overrides: list[str], stages: Stages,
             depth_faults: str | None = None, evaluation: Evaluation = Evaluation()) -> dict:  # fmt: skip
    policy_dir = out / name / "policy"
    trained = _train_once(dataset, policy_dir, overrides, stages)
    demos = len({p.parent for p in dataset.rglob("labels.json") if not p.parent.parent.name.endswith("_val")})
    row = {"variant": name, "demos": demos, "train_seconds": round(trained.get("seconds", 0.0), 1)}
    if evaluation.cells:
        return {**row, "cells": _cells(policy_dir / "best.pt", opts, evaluation, out / name / "conditions")}
    episodes = evaluate(policy_dir / "best.pt", opts.task, opts.eval_seeds, opts.starts,
                        out / name / "robot", rgb_size=opts.rgb_size, depth_faults=depth_faults)  # fmt: skip
    return {**row, "successes": sum(e.result.success for e in episodes), "starts": len(episodes),
            "end_reasons": [e.result.end_reason for e in episodes]}  # fmt: skip


TRAINED = "trained.json"  # beside best.pt: what it was trained from, so a rerun reuses it


def _train_once(dataset: Path, policy_dir: Path, overrides: list[str], stages: Stages) -> dict:
    """Train, or reuse the policy in ``policy_dir`` when it was trained from the same dataset and overrides."""
    recipe = {"dataset": str(dataset.resolve()), "overrides": list(overrides), "dataset_mtime": _labels_mtime(dataset)}
    marker = policy_dir / TRAINED
    if marker.is_file() and (policy_dir / "best.pt").is_file():
        done = json.loads(marker.read_text())
        if done.get("recipe") == recipe:
            print(f"== {policy_dir}: trained already with these settings; reused", file=sys.stderr)
            return done["summary"]
    trained = train_policy(dataset, policy_dir, overrides, stages)
    summary = {"seconds": trained.get("seconds", 0.0), "best_val_loss": trained.get("best_val_loss")}
    write_bytes_atomic(marker, json.dumps({"recipe": recipe, "summary": summary}).encode())
    return summary


def _labels_mtime(dataset: Path) -> float:
    """The newest ``labels.json`` under ``dataset``, through links too (a point of ``dobbe zero-shot`` is a folder
    of links into its corpus, and a re-recorded corpus must not leave a policy trained on the old one reused)."""
    return max((f.stat().st_mtime for f in files_named(dataset, LABELS)), default=0.0)


def _cells(checkpoint: Path, opts: DemoOptions, evaluation: Evaluation, out: Path) -> dict[str, dict]:
    results = evaluate_conditions(checkpoint, opts.task, list(evaluation.cells), seed=opts.seed,
                                  episodes=evaluation.episodes, out=out, rgb_size=opts.rgb_size,
                                  workers=evaluation.workers)  # fmt: skip
    return {cell: r.as_dict() for cell, r in rates(results).items()}


@dataclass
class AblationRun:
    """What every ablation shares: the recordings and the full dataset in ``base``, its variants in ``out``."""

    base: Path
    out: Path
    opts: DemoOptions
    evaluation: Evaluation
    stages: Stages
    files: list[Path]
    dataset: Path
    epochs: list[str]  # the train.epochs override, when the options set one

    def variant(self, label: str, overrides: list[str], dataset: Path | None = None) -> dict:
        return _variant(self.out, dataset or self.dataset, self.opts, label, [*self.epochs, *overrides], self.stages,
                        evaluation=self.evaluation)  # fmt: skip


@dataclass(frozen=True)
class Ablation:
    description: str
    run: Callable[[AblationRun], list[dict]]


ABLATIONS: dict[str, Ablation] = {}


def ablation(name: str, description: str) -> Callable[[Callable[[AblationRun], list[dict]]], Callable]:
    """Register ``fn(run) -> rows`` as ``dobbe ablate NAME``."""

    def add(fn: Callable[[AblationRun], list[dict]]) -> Callable[[AblationRun], list[dict]]:
        ABLATIONS[name] = Ablation(description, fn)
        return fn

    return add


@ablation("depth", "RGB-D vs RGB only")
def _depth(run: AblationRun) -> list[dict]:
    return [run.variant(label, [f"model.use_depth={use}"]) for label, use in (("rgb-d", "true"), ("rgb only", "false"))]


@ablation("demos", "6 / 12 / 24 demonstrations")
def _demos(run: AblationRun) -> list[dict]:
    return [run.variant(f"{n} demos", [], build_dataset(run.base, run.files, run.opts, run.stages, demos=n))
            for n in (6, 12, run.opts.demos)]  # fmt: skip


@ablation("vinn", "behaviour cloning vs VINN (k-NN over encoder features)")
def _vinn(run: AblationRun) -> list[dict]:
    return [run.variant(method, [f"method={method}"]) for method in ("bc", "vinn")]


@ablation("pretrained", "HPR-pretrained vs randomly initialised encoder (same architecture)")
def _pretrained(run: AblationRun) -> list[dict]:
    extra, _ = encoder_overrides(run.opts)
    if not extra:
        raise ValueError("the pretrained ablation needs an HPR encoder: run hpr-pretrain (README) to make "
                         "runs/hpr/hpr_encoder.pt, or pass --encoder-weights")  # fmt: skip
    return [run.variant("pretrained", extra), run.variant("random init", extra[:1])]  # extra[0]: the architecture


@ablation("depth_noise", "clean vs LiDAR-faulty vs reflective-surface depth at test time (policy trained on clean)")
def _depth_noise(run: AblationRun) -> list[dict]:
    if run.evaluation.cells:
        raise ValueError("the depth_noise ablation is the depth_lidar and depth_reflective conditions: run "
                         "`dobbe eval CKPT --conditions nominal,depth_lidar,depth_reflective`")  # fmt: skip
    opts, policy_dir = run.opts, run.out / "clean" / "policy"
    trained = train_policy(run.dataset, policy_dir, run.epochs, run.stages)
    rows = []
    for faults in (None, "lidar", "reflective"):
        episodes = evaluate(policy_dir / "best.pt", opts.task, opts.eval_seeds, opts.starts,
                            run.out / f"test_{faults or 'clean'}", rgb_size=opts.rgb_size, depth_faults=faults)  # fmt: skip
        rows.append({"variant": f"test depth: {faults or 'clean'}", "starts": len(episodes), "demos": opts.demos,
                     "successes": sum(e.result.success for e in episodes),
                     "train_seconds": round(trained.get("seconds", 0.0), 1),
                     "end_reasons": [e.result.end_reason for e in episodes]})  # fmt: skip
    return rows


def ablate(name: str, base: Path, opts: DemoOptions, evaluation: Evaluation = Evaluation()) -> list[dict]:
    """Recordings and datasets live in ``base`` and are shared by every ablation; variants in ``base/name``.
    With ``evaluation.cells``, every variant is evaluated on those conditions with intervals."""
    if name not in ABLATIONS:
        raise ValueError(f"unknown ablation {name!r}; one of {sorted(ABLATIONS)}")
    stages = Stages()
    files = record_demos(base, opts, stages)
    run = AblationRun(base=base, out=base / name, opts=opts, evaluation=evaluation, stages=stages, files=files,
                      dataset=build_dataset(base, files, opts, stages),
                      epochs=[f"train.epochs={opts.epochs}"] if opts.epochs else [])  # fmt: skip
    return ABLATIONS[name].run(run)


def suite(out: Path, opts: DemoOptions, task_names: list[str] | None = None) -> list[dict]:
    from sim import tasks

    rows = []
    for task in task_names or tasks.names():
        o = replace(opts, task=task)
        stages = Stages()
        files = record_demos(out / task, o, stages)
        dataset = build_dataset(out / task, files, o, stages)
        row = _variant(out / task, dataset, o, "bc", [f"train.epochs={o.epochs}"] if o.epochs else [], stages)
        rows.append({"task": task, **row})
    return rows


def rows_table(rows: list[dict], first: str = "variant") -> str:
    if rows and "cells" in rows[0]:
        return cells_table(rows, first)
    lines = [f"| {first} | demos | success | train (s) |", "| --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r.get(first, r.get('variant'))} | {r.get('demos', '')} | {Rate(r['successes'], r['starts']).text()} | "
                     f"{r['train_seconds']:.0f} |")  # fmt: skip
    return "\n".join(lines)


def cells_table(rows: list[dict], first: str = "variant") -> str:
    """One column per condition: successes/episodes, rate and 95 % Wilson interval; beside every variant after
    the first, whether it differs from the first (">"/"<": the intervals separate, "~": not told apart)."""
    cells = list(rows[0]["cells"])
    head = f"| {first} | demos | train (s) | " + " | ".join(cells) + " |"
    lines = [head, "| --- " * (3 + len(cells)) + "|"]
    ref = {c: _rate(rows[0]["cells"][c]) for c in cells}
    for i, r in enumerate(rows):
        texts = []
        for c in cells:
            rate = _rate(r["cells"][c])
            texts.append(rate.text() + ("" if i == 0 else f" {compare(rate, ref[c])}"))
        lines.append(f"| {r.get(first, r.get('variant'))} | {r.get('demos', '')} | {r['train_seconds']:.0f} | "
                     + " | ".join(texts) + " |")  # fmt: skip
    return "\n".join(lines)


def _rate(d: dict) -> Rate:
    return Rate(int(d["successes"]), int(d["episodes"]))


def machine_line() -> str:
    cpu = "unknown CPU"
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                   if line.startswith("model name"))  # fmt: skip
    except (OSError, StopIteration):
        pass
    return f"{datetime.date.today().isoformat()}, {cpu}, {os.cpu_count()} cores, {platform.system()}"


def append_results(path: Path, title: str, body: str) -> None:
    """Replace (or add) the section ``## title`` of docs/results.md, keeping the others."""
    text = path.read_text() if path.exists() else "# Results on the simulated home\n"
    header = f"## {title}"
    section = f"{header}\n\nMeasured {machine_line()}.\n\n{body.strip()}\n"
    if header in text:
        before, rest = text.split(header, 1)
        after = rest.split("\n## ", 1)
        text = before + section + ("\n## " + after[1] if len(after) > 1 else "")
    else:
        text = text.rstrip() + "\n\n" + section
    path.write_text(text)
