"""``dobbe suite`` (every sim task family, the paper's results table) and ``dobbe ablate NAME`` (one factor
varied on one task, the rest as in ``dobbe demo``). Recordings and datasets are shared between the variants
of one run; every policy is trained with the ``cpu`` config and evaluated by ``robot-server`` on the
simulated Stretch from the 10 evaluation starts."""

from __future__ import annotations

import datetime
import os
import platform
from dataclasses import replace
from pathlib import Path

from .demo import DemoOptions, Stages, build_dataset, encoder_overrides, record_demos, train_policy
from .evaluation import evaluate

ABLATIONS = {
    "depth": "RGB-D vs RGB only",
    "demos": "6 / 12 / 24 demonstrations",
    "vinn": "behaviour cloning vs VINN (k-NN over encoder features)",
    "pretrained": "HPR-pretrained vs randomly initialised encoder (same architecture)",
    "depth_noise": "clean vs LiDAR-faulty vs reflective-surface depth at test time (policy trained on clean)",
}


def _variant(out: Path, dataset: Path, opts: DemoOptions, name: str, overrides: list[str], stages: Stages,
             depth_faults: str | None = None) -> dict:  # fmt: skip
    trained = train_policy(dataset, out / name / "policy", overrides, stages)
    demos = len({p.parent for p in dataset.rglob("labels.json") if not p.parent.parent.name.endswith("_val")})
    episodes = evaluate(out / name / "policy" / "best.pt", opts.task, opts.eval_seeds, opts.starts,
                        out / name / "robot", rgb_size=opts.rgb_size, depth_faults=depth_faults)  # fmt: skip
    return {"variant": name, "demos": demos, "successes": sum(e.result.success for e in episodes), "starts": len(episodes),
            "train_seconds": round(trained.get("seconds", 0.0), 1),
            "end_reasons": [e.result.end_reason for e in episodes]}  # fmt: skip


def ablate(name: str, base: Path, opts: DemoOptions) -> list[dict]:
    """Recordings and datasets live in ``base`` and are shared by every ablation; variants in ``base/name``."""
    if name not in ABLATIONS:
        raise ValueError(f"unknown ablation {name!r}; one of {sorted(ABLATIONS)}")
    stages = Stages()
    files = record_demos(base, opts, stages)
    dataset = build_dataset(base, files, opts, stages)
    out = base / name
    epochs = [f"train.epochs={opts.epochs}"] if opts.epochs else []
    rows = []
    if name == "depth":
        for label, use in (("rgb-d", "true"), ("rgb only", "false")):
            rows.append(_variant(out, dataset, opts, label, [*epochs, f"model.use_depth={use}"], stages))
    elif name == "demos":
        for n in (6, 12, opts.demos):
            data = build_dataset(base, files, opts, stages, demos=n)
            row = _variant(out, data, opts, f"{n} demos", epochs, stages)
            rows.append(row)
    elif name == "vinn":
        for method in ("bc", "vinn"):
            rows.append(_variant(out, dataset, opts, method, [*epochs, f"method={method}"], stages))
    elif name == "pretrained":
        extra, encoder = encoder_overrides(opts)
        if not extra:
            raise ValueError("the pretrained ablation needs an HPR encoder: run hpr-pretrain (README) to make "
                             "runs/hpr/hpr_encoder.pt, or pass --encoder-weights")  # fmt: skip
        arch = extra[0]
        rows.append(_variant(out, dataset, opts, "pretrained", [*epochs, *extra], stages))
        rows.append(_variant(out, dataset, opts, "random init", [*epochs, arch], stages))
    elif name == "depth_noise":
        trained = train_policy(dataset, out / "clean" / "policy", epochs, stages)
        for faults in (None, "lidar", "reflective"):
            episodes = evaluate(out / "clean" / "policy" / "best.pt", opts.task, opts.eval_seeds, opts.starts,
                                out / f"test_{faults or 'clean'}", rgb_size=opts.rgb_size, depth_faults=faults)  # fmt: skip
            rows.append({"variant": f"test depth: {faults or 'clean'}", "starts": len(episodes), "demos": opts.demos,
                         "successes": sum(e.result.success for e in episodes),
                         "train_seconds": round(trained.get("seconds", 0.0), 1),
                         "end_reasons": [e.result.end_reason for e in episodes]})  # fmt: skip
    return rows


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
    lines = [f"| {first} | demos | success | train (s) |", "| --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r.get(first, r.get('variant'))} | {r.get('demos', '')} | {r['successes']}/{r['starts']} | "
                     f"{r['train_seconds']:.0f} |")  # fmt: skip
    return "\n".join(lines)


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
