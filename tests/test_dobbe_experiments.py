"""``dobbe ablate``: each ablation is one registered function that names its variants and the policy-train
overrides each one differs by (the variants' training and evaluation are ``dobbe claims``' and the demo's)."""

from __future__ import annotations

from pathlib import Path

import pytest

from dobbe import experiments
from dobbe.demo import DemoOptions, Stages


@pytest.fixture
def variants(monkeypatch) -> list[tuple[str, list[str], Path]]:
    seen: list[tuple[str, list[str], Path]] = []

    def record(out, dataset, opts, name, overrides, stages, depth_faults=None, evaluation=None):
        seen.append((name, list(overrides), dataset))
        return {"variant": name}

    monkeypatch.setattr(experiments, "_variant", record)
    return seen


def run(tmp_path: Path, **opts) -> experiments.AblationRun:
    return experiments.AblationRun(base=tmp_path, out=tmp_path / "x", opts=DemoOptions(**opts),
                                   evaluation=experiments.Evaluation(), stages=Stages(), files=[],
                                   dataset=tmp_path / "dataset", epochs=["train.epochs=3"])  # fmt: skip


def test_every_ablation_is_registered_with_its_description():
    assert set(experiments.ABLATIONS) == {"depth", "demos", "vinn", "pretrained", "depth_noise"}
    assert all(a.description and callable(a.run) for a in experiments.ABLATIONS.values())
    with pytest.raises(ValueError, match="unknown ablation 'colour'"):
        experiments.ablate("colour", Path("unused"), DemoOptions())


def test_ablations_name_their_variants_and_overrides(tmp_path, variants, monkeypatch):
    experiments.ABLATIONS["depth"].run(run(tmp_path))
    experiments.ABLATIONS["vinn"].run(run(tmp_path))
    assert [(n, o) for n, o, _ in variants] == [
        ("rgb-d", ["train.epochs=3", "model.use_depth=true"]),
        ("rgb only", ["train.epochs=3", "model.use_depth=false"]),
        ("bc", ["train.epochs=3", "method=bc"]),
        ("vinn", ["train.epochs=3", "method=vinn"]),
    ]
    variants.clear()
    monkeypatch.setattr(experiments, "build_dataset", lambda base, files, opts, stages, demos=None: base / f"d{demos}")
    experiments.ABLATIONS["demos"].run(run(tmp_path, demos=24))
    assert [(n, d.name) for n, _, d in variants] == [("6 demos", "d6"), ("12 demos", "d12"), ("24 demos", "d24")]


def test_pretrained_ablation_needs_an_encoder_and_keeps_the_architecture_for_random_init(tmp_path, variants,
                                                                                          monkeypatch):  # fmt: skip
    monkeypatch.setattr(experiments, "encoder_overrides", lambda opts: ([], "none"))
    with pytest.raises(ValueError, match="needs an HPR encoder"):
        experiments.ABLATIONS["pretrained"].run(run(tmp_path))
    extra = ["model.encoder=resnet18", "model.encoder_weights=/e.pt"]
    monkeypatch.setattr(experiments, "encoder_overrides", lambda opts: (extra, "resnet18"))
    experiments.ABLATIONS["pretrained"].run(run(tmp_path))
    assert [(n, o) for n, o, _ in variants] == [("pretrained", ["train.epochs=3", *extra]),
                                                ("random init", ["train.epochs=3", "model.encoder=resnet18"])]  # fmt: skip
