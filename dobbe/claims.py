"""``dobbe claims``: the paper's central claims, each measured as two variants on the same evaluation cells
(the harder default unless told otherwise), with 95 % Wilson intervals, and a verdict that calls a claim
reproduced only when the intervals separate in the paper's direction.

Every variant is trained once (reused on a rerun, ``policy/trained.json``) on recordings and datasets shared
with ``dobbe ablate`` in the same folder, and each evaluation is resumable (``dobbe eval --conditions``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .demo import DemoOptions, Stages, build_dataset, record_demos
from .experiments import Evaluation, _variant
from .intervals import Rate, compare, difference


@dataclass(frozen=True)
class Variant:
    overrides: tuple[str, ...] = ()
    demos: int | None = None  # None: all of them (DemoOptions.demos)
    needs_encoder: bool = False  # fine-tuned from the HoNY-sim encoder (``--encoder-weights``)


PRETRAIN_EPOCHS = 5  # ResNet18 fine-tuning in both pretraining arms (the cpu config's 10 would double the cost)
VARIANTS = {
    "bc rgb-d": Variant(),  # today's recipe: small CNN from scratch, RGB-D, 24 demos
    "rgb only": Variant(("model.use_depth=false",)),
    "12 demos": Variant(demos=12),
    "6 demos": Variant(demos=6),
    "vinn": Variant(("method=vinn",)),
    "resnet18 honysim": Variant(("model.encoder=resnet18", f"train.epochs={PRETRAIN_EPOCHS}"), needs_encoder=True),
    "resnet18 random init": Variant(("model.encoder=resnet18", f"train.epochs={PRETRAIN_EPOCHS}")),
}


@dataclass(frozen=True)
class Claim:
    name: str
    paper: str  # what the paper reports
    better: str  # the variant the paper says wins
    worse: str
    lacks: str  # what the simulator lacks, should the claim not reproduce


CLAIMS = (
    Claim("pretraining", "HPR (home pretraining) beats random init (and ImageNet encoders)", "resnet18 honysim",
          "resnet18 random init", "HoNY-sim is ~100 short demos of simulated rooms, pretrained for minutes; "
          "HPR is 1.5 M frames of real homes pretrained on GPUs"),
    Claim("depth", "RGB-D beats RGB only", "bc rgb-d", "rgb only",
          "rendered RGB has no motion blur, glare or texture-less walls, so depth adds little to find a handle"),
    Claim("demos_24_12", "more demonstrations help (24 > 12)", "bc rgb-d", "12 demos",
          "one simulated home varies less than a real one"),
    Claim("demos_12_6", "more demonstrations help (12 > 6)", "12 demos", "6 demos",
          "one simulated home varies less than a real one"),
    Claim("demos_24_6", "more demonstrations help (24 > 6)", "bc rgb-d", "6 demos",
          "one simulated home varies less than a real one"),
    Claim("bc_vinn", "behaviour cloning beats VINN", "bc rgb-d", "vinn",
          "VINN here embeds with a randomly initialised small CNN, not the pretrained encoder"),
)  # fmt: skip


def run(base: Path, opts: DemoOptions, evaluation: Evaluation, names: list[str] | None = None,
        encoder: Path | None = None) -> tuple[dict[str, dict], list[dict]]:  # fmt: skip
    """Train and evaluate the variants the chosen claims need; returns (rows by variant, claim verdicts)."""
    claims = [c for c in CLAIMS if names is None or c.name in names]
    wanted = [v for v in VARIANTS if any(v in (c.better, c.worse) for c in claims)]
    if encoder is None:
        skipped = [c.name for c in claims if VARIANTS[c.better].needs_encoder or VARIANTS[c.worse].needs_encoder]
        if skipped:
            raise ValueError(f"claims {skipped} need the HoNY-sim encoder: run `dobbe honysim` and pass "
                             "--encoder-weights runs/honysim/hpr/hpr_encoder.pt (or leave those claims out with --only)")  # fmt: skip
    stages = Stages()
    files = record_demos(base, opts, stages)
    epochs = [f"train.epochs={opts.epochs}"] if opts.epochs else []
    rows = {}
    for name in wanted:
        v = VARIANTS[name]
        dataset = build_dataset(base, files, opts, stages, demos=v.demos)
        extra = [f"model.encoder_weights={Path(encoder).resolve()}"] if v.needs_encoder else []
        rows[name] = _variant(base / "claims", dataset, opts, name, [*epochs, *v.overrides, *extra], stages,
                              evaluation=evaluation)  # fmt: skip
    return rows, [verdict(c, rows) for c in claims]


def verdict(claim: Claim, rows: dict[str, dict]) -> dict:
    out = {"claim": claim.name, "paper": claim.paper, "better": claim.better, "worse": claim.worse, "cells": {}}
    for cell in rows[claim.better]["cells"]:
        a, b = (Rate(int(rows[v]["cells"][cell]["successes"]), int(rows[v]["cells"][cell]["episodes"]))
                for v in (claim.better, claim.worse))  # fmt: skip
        sign = compare(a, b)
        agrees = {">": "yes", "<": "no: the other way round", "~": "not told apart"}[sign]
        lo, hi = difference(a, b)
        out["cells"][cell] = {"better": a.text(), "worse": b.text(), "compare": sign, "agrees": agrees,
                              "difference": f"{100 * (a.rate - b.rate):+.0f} points [{100 * lo:+.0f}, {100 * hi:+.0f}]"}  # fmt: skip
    return out


def claims_table(verdicts: list[dict]) -> str:
    lines = ["| claim (paper) | cell | paper's winner | paper's loser | winner - loser [95 %] | intervals | agrees? |",
             "| --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for v in verdicts:
        for cell, c in v["cells"].items():
            lines.append(f"| {v['paper']} | {cell} | {v['better']}: {c['better']} | {v['worse']}: {c['worse']} | "
                         f"{c['difference']} | {c['compare']} | {c['agrees']} |")  # fmt: skip
    return "\n".join(lines)


def lacks(verdicts: list[dict]) -> list[str]:
    """For every claim not reproduced, what the simulator lacks (the claim's own note)."""
    notes = {c.name: c.lacks for c in CLAIMS}
    return [f"- {v['paper']}: {notes[v['claim']]}." for v in verdicts
            if any(c["compare"] != ">" for c in v["cells"].values())]  # fmt: skip
