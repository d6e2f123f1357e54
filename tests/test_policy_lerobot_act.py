"""The ``lerobot_act`` kind's adapter: our checkpoint pointing at a LeRobot ``pretrained_model`` folder, loaded by
``policy.load``, its network a child process answering one frame per request over pipes.

The child here is ``serve_lerobot.py`` itself, run by this venv's Python against a stand-in ``lerobot`` package
(the few names it imports): what crosses the pipe, the reset per episode, the de-normalized action and a dead
child are tested without LeRobot. Real ACT in the LeRobot venv: ``tests/test_policy_lerobot_act_real.py``
(``make test-lerobot``)."""

from __future__ import annotations

import importlib
import json
import sys
import textwrap
from types import SimpleNamespace

import numpy as np
import pytest
import torch

import policy
from policy import checkpoint
from policy.policies import KINDS

# The stand-in: select_action = [mean of the frame, steps since reset, its height, 0, 0, 0, 0.25], a chunk's rows
# the same with -1 for the steps, doubled by the "post-processor" (as LeRobot's de-normalization would change
# them); a frame of side 13 kills the process.
FAKE_FACTORY = """
import os
import torch

KEY = "observation.images.wrist"

class Policy:
    def __init__(self, config):
        self.config, self.steps = config, 0
    @classmethod
    def from_pretrained(cls, path, config=None):
        return cls(config)
    def eval(self):
        return self
    def reset(self):
        self.steps = 0
    def select_action(self, batch):
        frame = batch[KEY]
        if frame.shape[-1] == 13:
            os._exit(3)
        self.steps += 1
        return torch.tensor([[float(frame.mean()), float(self.steps), float(frame.shape[-2]), 0, 0, 0, 0.25]])
    def predict_action_chunk(self, batch):
        frame = batch[KEY]
        return torch.tensor([[[float(frame.mean()), -1.0, float(frame.shape[-2]), 0, 0, 0, 0.25]] * 3])

def get_policy_class(name):
    return Policy

def make_pre_post_processors(config, pretrained_path=None, preprocessor_overrides=None):
    return (lambda batch: batch), (lambda action: action * 2)
"""
FAKE_CONFIG = """
import json
from pathlib import Path

class PreTrainedConfig:
    @classmethod
    def from_pretrained(cls, path):
        c = cls()
        c.__dict__.update(json.loads((Path(path) / "config.json").read_text()))
        c.image_features = {"observation.images.wrist": None}
        c.input_features = dict(c.image_features)
        return c
"""


@pytest.fixture
def act():
    """The kind's modules, the kind registered for this test only: the kinds every other test sees stay those
    ``policy/policies/__init__.py`` registers (nothing here imports the package at collection either)."""
    present = "lerobot_act" in KINDS
    package = importlib.import_module("policy.policies.lerobot_act")
    KINDS["lerobot_act"] = package.LeRobotACT
    yield SimpleNamespace(package=package, make_checkpoint=importlib.import_module(package.__name__ + ".make_checkpoint"),
                          process=importlib.import_module(package.__name__ + ".process"))  # fmt: skip
    if not present:
        del KINDS["lerobot_act"]


@pytest.fixture
def fake_lerobot(tmp_path, monkeypatch):
    pkg = tmp_path / "fake" / "lerobot"
    for sub in ("", "configs", "policies"):
        (pkg / sub).mkdir(parents=True, exist_ok=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "policies" / "factory.py").write_text(textwrap.dedent(FAKE_FACTORY))
    (pkg / "configs" / "policies.py").write_text(textwrap.dedent(FAKE_CONFIG))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path / "fake"))
    return pkg


@pytest.fixture
def pretrained(tmp_path):
    folder = tmp_path / "train" / "pretrained_model"
    folder.mkdir(parents=True)
    config = {"type": "act", "chunk_size": 10, "n_action_steps": 1, "temporal_ensemble_coeff": 0.01,
              "vision_backbone": "resnet18", "pretrained_backbone_weights": None}  # fmt: skip
    (folder / "config.json").write_text(json.dumps(config))
    (folder / "train_config.json").write_text(json.dumps({"steps": 2, "batch_size": 8}))
    return folder


@pytest.fixture
def export(tmp_path):
    """The two files of an export ``make_checkpoint`` reads."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = tmp_path / "export"
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    info = {"fps": 30, "splits": {"train": "0:2"},
            "features": {"observation.images.wrist": {"dtype": "video", "shape": [256, 256, 3]}}}  # fmt: skip
    (root / "meta" / "info.json").write_text(json.dumps(info))
    table = pa.table({"episode_index": [0, 1], "stick/axis_change": ["landscape", "landscape"]})
    pq.write_table(table, root / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    return root


def write_checkpoint(act, tmp_path, pretrained, export, python=sys.executable):
    losses = tmp_path / "losses.jsonl"
    losses.write_text("".join(json.dumps({"step": i + 1, "loss": 10.0 - i, "seconds": 5.0 * (i + 1)}) + "\n"
                              for i in range(4)))  # fmt: skip
    out = tmp_path / "train" / "policy.pt"
    rc = act.make_checkpoint.main(["--pretrained", str(pretrained), "--dataset", str(tmp_path), "--export", str(export),
                                   "--losses", str(losses), "--out", str(out)])  # fmt: skip
    assert rc == 0
    payload = checkpoint.read(out)
    payload["config"]["method"]["python"] = python  # this venv's Python runs the stand-in
    checkpoint.save(out, payload)
    return out


def test_the_kind_registers_on_import_and_is_not_trained_by_policy_train(act):
    assert KINDS["lerobot_act"] is act.package.LeRobotACT
    kind = act.package.LeRobotACT()
    assert not kind.uses_depth({"use_depth": True})
    with pytest.raises(ValueError, match="LeRobot"):
        kind.fit(None)
    with pytest.raises(ValueError, match="LeRobot"):
        kind.build({})


def test_the_checkpoint_points_at_the_folder_and_feeds_the_256_frame_in_0_1(act, tmp_path, pretrained, export):
    out = write_checkpoint(act, tmp_path, pretrained, export)
    payload = checkpoint.read(out)
    assert payload["method"] == "lerobot_act"
    assert payload["model"] == {"pretrained_model": "pretrained_model"}  # relative: the folder travels with it
    assert payload["preprocess"] == {"image_size": 256, "use_depth": False, "mean": (0.0, 0.0, 0.0),
                                     "std": (1.0, 1.0, 1.0), "mode": "squash"}  # fmt: skip
    assert payload["stats"] == {"mean": [0.0] * 7, "std": [1.0] * 7}
    assert payload["axis_change"] == "landscape" and payload["gripper_threshold"] == 0.5
    assert payload["config"]["method"]["action_stride"] == 8
    assert payload["lerobot"]["loss"]["first"] == 10.0 and payload["lerobot"]["loss"]["steps"] == 4


def test_policy_load_runs_it_in_the_child_with_a_reset_per_episode(act, tmp_path, fake_lerobot, pretrained, export):
    out = write_checkpoint(act, tmp_path, pretrained, export)
    loaded = policy.load(out)
    assert loaded.method == "lerobot_act" and not loaded.preprocess.use_depth
    model = loaded.model
    assert isinstance(model, act.process.LeRobotProcess) and model.info["ready"] and model.info["chunk_size"] == 10
    rgb = np.full((2, 480, 640, 3), 51, np.uint8)  # camera frames: squashed to 256x256, / 255 -> 0.2
    actor = loaded.kind.actor(model)
    image = torch.full((1, 3, 256, 256), 0.2)
    steps = [actor.step(image, None) for _ in range(2)]
    # without a memory: each frame's first chunk row, the episode's memory untouched
    np.testing.assert_allclose(loaded.act_batch(rgb), [[0.4, -2.0, 512.0, 0, 0, 0, 0.5]] * 2, rtol=1e-6)
    steps.append(actor.step(image, None))
    assert [float(a[1]) for a, _ in steps] == [2.0, 4.0, 6.0] and all(done is None for _, done in steps)
    np.testing.assert_allclose(steps[0][0], [0.4, 2.0, 512.0, 0, 0, 0, 0.5], rtol=1e-6)
    actor.reset()
    assert float(actor.step(image, None)[0][1]) == 2.0
    assert len(model.steps_ms) == 6
    model.close()


def test_a_dead_child_is_an_error_naming_the_folder(act, tmp_path, fake_lerobot, pretrained, export):
    loaded = policy.load(write_checkpoint(act, tmp_path, pretrained, export))
    with pytest.raises(act.process.LeRobotUnavailable, match="exited with code 3"):
        loaded.kind.actor(loaded.model).step(torch.zeros(1, 3, 13, 13), None)
    with pytest.raises(act.process.LeRobotUnavailable, match="has exited"):
        loaded.model.reset()


def test_no_lerobot_python_is_refused_at_load(act, tmp_path, pretrained, export):
    out = write_checkpoint(act, tmp_path, pretrained, export, python=str(tmp_path / "nowhere" / "python"))
    with pytest.raises(act.process.LeRobotUnavailable, match="no LeRobot Python"):
        policy.load(out)


def test_a_folder_that_is_not_act_is_refused(act, tmp_path, pretrained, export):
    (pretrained / "config.json").write_text(json.dumps({"type": "diffusion"}))
    rc = act.make_checkpoint.main(["--pretrained", str(pretrained), "--dataset", str(tmp_path), "--export",
                                   str(export), "--out", str(tmp_path / "p.pt")])  # fmt: skip
    assert rc == 2 and not (tmp_path / "p.pt").exists()
