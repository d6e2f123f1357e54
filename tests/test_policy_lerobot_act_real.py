"""Real LeRobot ACT beside ours, end to end on a small export: LeRobot's trainer (``train_lerobot.py``, a small
ACT, two steps) on ``stick-data export-lerobot``'s dataset, ``make_checkpoint``, then ``policy.load`` running it
in the LeRobot venv as a child process. Marked ``lerobot`` (``make test-lerobot``); the venv is the one
``test_stick_data_lerobot_real`` installs. Nothing is downloaded at run time: no ImageNet backbone weights, the
hub offline."""

from __future__ import annotations

import json
import os
import subprocess

import numpy as np
import pytest
import torch
from test_policy_lerobot_act import act  # noqa: F401  (the fixture)
from test_stick_data_lerobot_real import REPO_ID, lerobot_python

import policy
from policy.preprocess import preprocess_rgb
from stick_data import cli

pytestmark = [pytest.mark.lerobot, pytest.mark.timeout(3600)]

STRIDE = 8


def test_lerobot_act_trains_on_an_export_and_acts_through_policy_load(act, sim_dataset, tmp_path, monkeypatch):  # noqa: F811
    python = lerobot_python()
    train_script = act.package.__path__[0] + "/train_lerobot.py"
    monkeypatch.setenv("LEROBOT_VENV", str(python.parent.parent))
    out = tmp_path / "lerobot"
    assert cli.main(["export-lerobot", str(sim_dataset), "--out", str(out), "--repo-id", REPO_ID,
                     "--action-steps", str(STRIDE), "--quiet"]) == 0  # fmt: skip
    root = out / REPO_ID
    info = json.loads((root / "meta/info.json").read_text())
    assert info["stick/action_steps"] == STRIDE  # what an action row spans, written where the export's reader finds it
    train_episodes = info["splits"]["train"].split(":")
    episodes = list(range(int(train_episodes[0]), int(train_episodes[1])))
    env = os.environ | {"HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "HF_HOME": str(tmp_path / "hf"),
                        "OMP_NUM_THREADS": "1"}  # fmt: skip
    losses, train = tmp_path / "losses.jsonl", tmp_path / "train"
    args = [str(python), train_script, "--stride", str(STRIDE), "--inputs", "observation.images.wrist", "--losses",
            str(losses), "--", f"--dataset.repo_id={REPO_ID}", f"--dataset.root={root}", "--dataset.video_backend=pyav",
            f"--dataset.episodes={episodes}", "--policy.type=act", "--policy.device=cpu", "--policy.use_amp=false",
            "--policy.push_to_hub=false", "--policy.pretrained_backbone_weights=null", "--policy.chunk_size=4",
            "--policy.n_action_steps=1", "--policy.temporal_ensemble_coeff=0.01", "--policy.dim_model=64",
            "--policy.dim_feedforward=128", "--policy.n_encoder_layers=1", "--policy.n_vae_encoder_layers=1",
            "--batch_size=2", "--steps=2", "--save_freq=2", "--num_workers=0", "--eval_freq=0",
            f"--output_dir={train}", "--wandb.enable=false"]  # fmt: skip
    done = subprocess.run(args, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-4000:]
    rows = [json.loads(line) for line in losses.read_text().splitlines()]
    assert [r["step"] for r in rows] == [1, 2] and all(np.isfinite(r["loss"]) for r in rows)
    pretrained = train / "checkpoints" / "last" / "pretrained_model"
    config = json.loads((pretrained / "config.json").read_text())
    assert list(config["input_features"]) == ["observation.images.wrist"]  # the camera only, as the robot has

    ckpt = tmp_path / "act.pt"
    assert act.make_checkpoint.main(["--pretrained", str(pretrained), "--dataset", str(sim_dataset), "--export", str(root),
                                 "--losses", str(losses), "--out", str(ckpt)]) == 0  # fmt: skip
    loaded = policy.load(ckpt)
    assert isinstance(loaded.model, act.process.LeRobotProcess)
    assert loaded.model.info["torch"].startswith("2.10") and loaded.model.info["temporal_ensemble_coeff"] == 0.01
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (480, 640, 3), dtype=np.uint8) for _ in range(3)]
    alone = list(loaded.act_batch(np.stack(frames)))
    assert all(a.shape == (7,) and np.all(np.isfinite(a)) for a in alone)
    actor = loaded.kind.actor(loaded.model)
    images = [preprocess_rgb(f, loaded.preprocess) for f in frames]
    first, done = actor.step(images[0], None)
    assert done is None
    # An episode's first step is the first row of its first chunk: what the memoryless act gives.
    np.testing.assert_allclose(first.numpy(), alone[0], rtol=1e-4, atol=1e-6)
    ensembled = [actor.step(i, None)[0] for i in images[1:]]
    assert all(torch.isfinite(a).all() for a in ensembled)
    actor.reset()
    np.testing.assert_allclose(actor.step(images[0], None)[0].numpy(), alone[0], rtol=1e-4, atol=1e-6)
    loaded.model.close()
