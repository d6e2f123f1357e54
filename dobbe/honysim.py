"""``dobbe honysim``: a "HoNY-sim" corpus and an HPR encoder pretrained on it, at the scale 2 cores allow.

HoNY is many homes and many tasks; its simulated stand-in is many scene seeds (other fixture poses, colours,
rooms and lights) x every task family, recorded by the simulated Stick and converted like phone recordings
(``stick-data convert``, openings from the recordings' metadata: pretraining uses no labels). The evaluation
home (the demonstrations' scene seed) is never part of it, so a pretrained encoder has not seen the home it is
fine-tuned and evaluated in, as HPR had not seen the paper's test homes. ``hpr-pretrain --config-name cpu``
then trains MoCo v3 on the frames; the encoder lands at ``out/hpr/hpr_encoder.pt``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .demo import DemoOptions, Stages, _check, record_demos

EVALUATION_SEED = 0  # the demonstrations' home (dobbe demo --seed 0): never in the corpus


def record_corpus(out: Path, task_names: list[str], seeds: list[int], demos: int, size: str, shadows: bool,
                  stages: Stages, exclude_seed: int = EVALUATION_SEED) -> Path:  # fmt: skip
    """Record ``demos`` demonstrations per (task, seed) and convert them into one HoNY-layout dataset."""
    from stick_data.cli import main as stick_data

    if exclude_seed in seeds:
        raise ValueError(f"scene seed {exclude_seed} is the evaluation home; the corpus must not contain it")
    dataset = out / "dataset"
    for task in task_names:
        for seed in seeds:
            opts = DemoOptions(task=task, demos=demos, val_demos=0, seed=seed, size=size, shadows=shadows)
            files = record_demos(out / "recordings" / f"seed{seed}", opts, stages)
            common = ["--out", str(dataset), "--task", task, "--home", f"SimHome{seed}", "--env", f"Seed{seed}",
                      "--gripper-from-metadata"]  # fmt: skip
            stages.run(f"convert {task} seed {seed}",
                       lambda files=files, common=common: _check(stick_data(["convert", *map(str, files), *common]),
                                                                  "stick-data convert"))  # fmt: skip
    return dataset


def pretrain(dataset: Path, out: Path, epochs: int, stages: Stages, overrides: tuple[str, ...] = ()) -> Path:
    """``hpr-pretrain --config-name cpu`` on ``dataset``; returns the exported encoder."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from configs import config_dir
    from hpr_pretrain import checkpoint
    from hpr_pretrain.config import PretrainConfig
    from hpr_pretrain.train import run

    with initialize_config_dir(config_dir=str(config_dir("pretrain")), version_base=None):
        cfg = compose(config_name="cpu", overrides=[f"data.roots=[{dataset.resolve()}]", f"epochs={epochs}",
                                                    f"out_dir={out.resolve()}", "resume=auto", *overrides])  # fmt: skip
    cfg = OmegaConf.to_container(cfg, resolve=True)
    cfg.pop("hydra", None)
    summary = stages.run("hpr-pretrain", lambda: run(PretrainConfig.from_dict(cfg)))
    print(f"hpr-pretrain: {summary}", file=sys.stderr)
    return out / checkpoint.ENCODER


def run(out: Path, task_names: list[str], seeds: list[int], demos: int, epochs: int, size: str,
        shadows: bool) -> Path:  # fmt: skip
    stages = Stages()
    dataset = record_corpus(out, task_names, seeds, demos, size, shadows, stages)
    encoder = pretrain(dataset, out / "hpr", epochs, stages)
    print(f"HoNY-sim: {len(task_names)} tasks x {len(seeds)} scenes x {demos} demos -> {dataset}; encoder {encoder}; "
          + ", ".join(f"{k} {v:.0f} s" for k, v in stages.times.items()))  # fmt: skip
    return encoder
