"""The registry of policy kinds: names map to classes that own their config, network, act and fitting; the
training config's ``method`` group is the registry; nothing outside ``policy/policies`` and ``policy/registry.py``
compares kind names."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from policy import registry
from policy.policies import KINDS, PolicyKind, kind_for, register
from policy.runtime import build_model

ROOT = Path(__file__).resolve().parent.parent


def test_bc_and_vinn_are_registered_with_their_configs():
    assert {"bc", "vinn"} <= set(KINDS)
    vinn = kind_for({"name": "vinn", "k": 3})
    assert vinn.config.k == 3 and build_model({"name": "vinn", "k": 3}, {"encoder": "small_cnn"}).k == 3
    bc = kind_for("bc")
    model = bc.build({"encoder": "small_cnn", "use_depth": True})
    out = bc.act(model.eval(), torch.zeros(2, 3, 96, 96), torch.ones(2, 16))
    assert out.shape == (2, 7)
    assert bc.uses_depth({"use_depth": True}) and not vinn.uses_depth({"use_depth": True})


def test_unknown_kinds_and_settings_are_refused_by_name():
    with pytest.raises(ValueError, match=r"unknown policy kind 'act'; registered: \['bc', 'chunk', .*'vinn'"):
        kind_for("act")
    with pytest.raises(ValueError, match=r"policy kind 'vinn' has no setting\(s\) \['kk'\]"):
        kind_for({"name": "vinn", "kk": 3})


def test_a_new_kind_is_one_class_and_its_registration(monkeypatch):
    monkeypatch.setattr(registry, "KINDS", dict(KINDS))

    @dataclass
    class MeanConfig:
        name: str = "mean"

    @register
    class PredictTheMean(PolicyKind):
        name = "mean"
        Config = MeanConfig

        def build(self, model_cfg):
            from policy.normalize import ActionNormalized

            return ActionNormalized()

        def act(self, model, image, depth16):
            return torch.zeros(len(image), 7)

    kind = kind_for({"name": "mean"})
    assert isinstance(kind, PredictTheMean) and kind.export_module(kind.build({})) is None
    with pytest.raises(ValueError, match="registered twice"):

        @register
        class Again(PredictTheMean):
            pass


def test_no_policy_kind_string_comparisons_outside_the_registry():
    compare = re.compile(r"""(==|!=)\s*["'](bc|vinn)["']|["'](bc|vinn)["']\s*(==|!=)|\bmethod["']?\]?\s*(==|!=)""")
    found = []
    for folder in ("policy", "robot_server", "dobbe", "sim", "hpr_pretrain", "stick_data", "bench"):
        for path in (ROOT / folder).rglob("*.py"):
            if path.is_relative_to(ROOT / "policy" / "policies") or path == ROOT / "policy" / "registry.py":
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if compare.search(line):
                    found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not found, found
