"""policy.data and policy.preprocess: exact actions, splits, the decode-once cache, per-sample
augmentation, depth features, and one preprocessing path for training, evaluation and the robot."""

from __future__ import annotations

import json
import os
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import make, options
from scipy.spatial.transform import Rotation

import policy.data as data
from policy.augment import AugmentConfig, TrainAugment
from policy.data import DOBBE_FALLBACK, ActionStats, DataConfig, StickDataset, load_splits
from policy.preprocess import (
    PreprocessConfig,
    mask_low_confidence,
    preprocess_depth,
    preprocess_rgb,
)
from stick_data import convert
from stick_data.image import camera_frame_to_model
from stick_data.trajectory import COMPLETED, Trajectory, find_trajectories
from stick_data.video import read_video

K = 4
# (task, env, val, seed): three training demos and one _val demo of one task, one demo of another task
DEMOS = [("Drawer_Opening", "Env1", False, 1), ("Drawer_Opening", "Env1", False, 2),
         ("Drawer_Opening", "Env2", False, 3), ("Drawer_Opening", "Env1", True, 4),
         ("Door_Opening", "Env1", False, 5)]  # fmt: skip


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    """A small converted dataset (synthetic .r3d -> stick_data.convert), built once."""
    base = tmp_path_factory.mktemp("policy_data")
    out = base / "root"
    for task, env, val, seed in DEMOS:
        rec = make(base / "rec" / f"demo{seed}.r3d", rgb_size=(320, 180), n_frames=20, seed=seed)
        res = convert.convert_recording(rec.path, options(out, task=task, env=env, val=val))
        assert res.status == "converted", res.message
    return out


def copy_layout(root: Path, dest: Path, task: str = "Drawer_Opening") -> Path:
    """The task's trajectories with every _val folder renamed to a training one (no caches)."""
    for t in find_trajectories(root):
        key = t.key(root)
        if key.task == task:
            target = dest / key.task / key.home / key.env / f"{key.name}{'v' if key.val else ''}"
            shutil.copytree(t.folder, target, ignore=shutil.ignore_patterns(".cache"))
    return dest


# ---------------------------------------------------------------- actions and statistics


def scipy_actions(folder: Path, k: int) -> np.ndarray:
    """formats.md section 3 from labels.json alone: A = inv(rel_i) @ rel_{i+k} -> [t, rotvec, g_{i+k}]."""
    labels = json.loads((folder / "labels.json").read_text())
    n = len(labels)
    rel = np.zeros((n, 4, 4))
    for i in range(n):
        rel[i, :3, :3] = Rotation.from_quat(labels[str(i)]["quats"]).as_matrix()
        rel[i, :3, 3] = labels[str(i)]["xyz"]
        rel[i, 3, 3] = 1
    out = []
    for i in range(n - k):
        a = np.linalg.inv(rel[i]) @ rel[i + k]
        out.append([*a[:3, 3], *Rotation.from_matrix(a[:3, :3]).as_rotvec(), labels[str(i + k)]["gripper"]])
    return np.array(out)


def test_actions_equal_independent_computation(root):
    train, val, stats = load_splits(DataConfig(root=str(root), task="Drawer_Opening", k=K))
    for ds in (train, val):
        for j, t in enumerate(ds.trajectories):
            expect = scipy_actions(t.folder, K)
            rows = list(ds.samples_of(j))
            assert len(rows) == len(expect) == 20 - K
            got = np.stack([ds[i]["action_raw"].numpy() for i in rows])
            np.testing.assert_allclose(got, expect, atol=1e-6)
            assert [ds[i]["frame"] for i in rows] == list(range(len(expect)))
            assert all(ds[i]["trajectory"] == j for i in rows)
            np.testing.assert_allclose(ds[rows[3]]["action"].numpy(), (expect[3] - stats.mean) / stats.std, atol=1e-4)
    assert val.stats is stats and train.stats is stats  # statistics of the training split only
    np.testing.assert_allclose(stats.mean, train.actions_raw.mean(0), atol=1e-6)


def test_stats_roundtrip_floor_and_fallback():
    rng = np.random.default_rng(0)
    actions = rng.normal(size=(50, 7)) * [0.01, 0.02, 0.01, 3e-4, 0.05, 0.02, 0.4]
    actions[:, 6] = 1.0  # a gripper that never moves: std 0
    stats = ActionStats.from_actions(actions, std_floor=1e-3)
    assert stats.std[3] == 1e-3 and stats.std[6] == 1e-3 and stats.std[4] > 0.04
    np.testing.assert_allclose(stats.denormalize(stats.normalize(actions)), actions, atol=1e-12)
    t = torch.from_numpy(actions).float()
    assert stats.normalize(t).dtype == torch.float32
    torch.testing.assert_close(stats.denormalize(stats.normalize(t)), t, atol=1e-6, rtol=1e-5)
    again = ActionStats.from_dict(json.loads(json.dumps(stats.to_dict())))
    np.testing.assert_array_equal(again.mean, stats.mean)
    np.testing.assert_array_equal(again.std, stats.std)
    np.testing.assert_allclose(DOBBE_FALLBACK.std[:6], [0.0144, 0.0221, 0.0110, 0.0158, 0.0465, 0.0253])
    with pytest.raises(ValueError):
        ActionStats(np.zeros(7), np.zeros(7))


# ---------------------------------------------------------------- splits and discovery


def test_val_split_by_val_folder(root):
    train, val, _ = load_splits(DataConfig(root=str(root), k=K))
    assert [t.key(root).val for t in val.trajectories] == [True]
    assert not any(t.key(root).val for t in train.trajectories)
    assert {t.key(root).task for t in train.trajectories} == {"Drawer_Opening", "Door_Opening"}


def test_val_split_by_fraction_and_task_filter(root, tmp_path):
    plain = copy_layout(root, tmp_path / "plain")
    (plain / "Drawer_Opening/Home1/Env1/demo1" / COMPLETED).unlink()  # an original-script folder: no marker
    cfg = DataConfig(root=[str(plain)], k=K, val_fraction=0.25, seed=3, cache_dir=str(tmp_path / "cache"))
    train, val, _ = load_splits(cfg)
    names = sorted(t.folder.name for t in train.trajectories + val.trajectories)
    assert names == ["demo1", "demo2", "demo3", "demo4v"] and len(val.trajectories) == 1
    _, val_again, _ = load_splits(cfg)
    assert [t.folder for t in val_again.trajectories] == [t.folder for t in val.trajectories]
    train_all, val_none, _ = load_splits(DataConfig(root=str(plain), k=K, val_fraction=0.0, cache_dir=cfg.cache_dir))
    assert val_none is None and len(train_all.trajectories) == 4

    door, _, _ = load_splits(DataConfig(root=str(root), task="Door_Opening", k=K))
    assert [t.key(root).task for t in door.trajectories] == ["Door_Opening"]
    both, _, _ = load_splits(DataConfig(root=str(root), task=["Door_Opening", "Drawer_Opening"], k=K))
    assert len(both.trajectories) == 4
    with pytest.raises(FileNotFoundError, match="Door_Opening"):
        load_splits(DataConfig(root=str(root), task="Window_Opening", k=K))


# ---------------------------------------------------------------- cache


def test_cache_built_once_reused_and_rebuilt(root, tmp_path, monkeypatch):
    plain = copy_layout(root, tmp_path / "copy")
    t = find_trajectories(plain)[0]
    decodes = []
    real_iter = data.iter_video
    monkeypatch.setattr(data, "iter_video", lambda path: decodes.append(path) or real_iter(path))
    cfg = DataConfig(root=str(plain), k=K)

    first = StickDataset([t], cfg)
    assert len(decodes) == 1
    cache_files = sorted(p.name for p in (t.folder / ".cache").iterdir())
    assert len(cache_files) == 2 and find_trajectories(plain)[0].folder == t.folder  # the cache is not a trajectory
    frames = read_video(t.video_path())
    np.testing.assert_array_equal(np.stack([first[i]["rgb"].numpy() for i in range(len(first))]), frames[:-K])
    np.testing.assert_array_equal(first[5]["depth"].numpy(), t.depth()[5])  # NaN holes kept (equal_nan)
    assert first[0]["rgb"].dtype == torch.uint8 and first[0]["depth"].dtype == torch.float32

    StickDataset([t], cfg)
    assert len(decodes) == 1  # reused

    st = t.video_path().stat()
    os.utime(t.video_path(), ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    StickDataset([t], cfg)
    assert len(decodes) == 2  # the source changed: rebuilt
    rgb_files = [p for p in (t.folder / ".cache").iterdir() if p.name.startswith("rgb")]
    assert len(rgb_files) == 1 and rgb_files[0].name not in cache_files  # the stale file is gone
    assert not list((t.folder / ".cache").glob(".*tmp"))

    elsewhere = StickDataset([t], DataConfig(root=str(plain), k=K, cache_dir=str(tmp_path / "c"), use_depth=False))
    assert len(decodes) == 3 and "depth" not in elsewhere[0] and list((tmp_path / "c").glob("*/rgb256-*.bin"))


def test_dataset_pickles_without_maps(root):
    ds = StickDataset([Trajectory(root / "Drawer_Opening/Home1/Env1/demo1")], DataConfig(root=str(root), k=K))
    ds[0]
    clone = pickle.loads(pickle.dumps(ds))  # what a DataLoader worker gets under spawn
    assert clone._maps == {}
    torch.testing.assert_close(clone[3]["rgb"], ds[3]["rgb"])


# ---------------------------------------------------------------- preprocessing


def hand_depth_features(d: np.ndarray) -> np.ndarray:
    """formats.md section 4 in numpy loops: invalid -> 0, 4x4 mean, 12x16 patch medians (lower middle)."""
    d = np.where(np.isfinite(d) & (d > 0), d, 0.0)
    pooled = d.reshape(48, 4, 64, 4).mean(axis=(1, 3))
    out = []
    for r in range(4):
        for c in range(4):
            patch = np.sort(pooled[r * 12 : (r + 1) * 12, c * 16 : (c + 1) * 16].ravel())
            out.append(patch[(len(patch) - 1) // 2])
    return np.array(out)


def test_depth_features_match_hand_computation():
    rng = np.random.default_rng(1)
    d = rng.uniform(0.3, 4.0, (2, 192, 256)).astype(np.float32)
    d[0, :60, :70] = np.nan  # a hole covering a whole patch and parts of others
    d[0, 100:110, 200:256] = np.inf
    d[1, 50:52, 10:200] = -1.0
    got = preprocess_depth(d)
    assert got.shape == (2, 16) and got.dtype == torch.float32
    for b in range(2):
        np.testing.assert_allclose(got[b].numpy(), hand_depth_features(d[b]), rtol=1e-6)
    assert got[0, 0] == 0.0
    big = np.repeat(np.repeat(d, 2, axis=1), 2, axis=2)  # another phone's resolution: nearest back to 192x256
    torch.testing.assert_close(preprocess_depth(big), got)
    torch.testing.assert_close(preprocess_depth(torch.from_numpy(d[1])), got[1:])

    conf = np.full((192, 256), 2, np.uint8)
    conf[:24, :32] = 0  # the first pooled patch cell
    masked = mask_low_confidence(d[1], conf, 1)
    assert np.isnan(masked[:24, :32]).all() and np.array_equal(masked[24:], d[1][24:])
    assert torch.equal(torch.isnan(mask_low_confidence(torch.from_numpy(d[1]), torch.from_numpy(conf), 1)),
                       torch.from_numpy(np.isnan(masked)))  # fmt: skip
    assert mask_low_confidence(d, conf, 0) is d


def test_augmentation_is_per_sample_and_seedable():
    cfg = PreprocessConfig(image_size=64)
    frame = np.random.default_rng(2).integers(0, 256, (256, 256, 3), dtype=np.uint8)
    batch = torch.from_numpy(np.stack([frame] * 8))
    before = torch.get_rng_state()
    out = TrainAugment(cfg, seed=7)(batch)
    assert torch.equal(torch.get_rng_state(), before)  # own generator: the global RNG is untouched
    assert out.shape == (8, 3, 64, 64) and out.dtype == torch.float32
    flat = out.flatten(1)
    assert torch.cdist(flat, flat).add(torch.eye(8) * 1e9).min() > 1.0  # identical inputs, all outputs differ
    torch.testing.assert_close(TrainAugment(cfg, seed=7)(batch), out)
    assert not torch.equal(TrainAugment(cfg, seed=8)(batch), out)
    unit = out * torch.tensor(cfg.std).view(1, 3, 1, 1) + torch.tensor(cfg.mean).view(1, 3, 1, 1)
    assert out.min() < 0 and unit.min() >= -1e-5 and unit.max() <= 1 + 1e-5  # ImageNet-normalized [0, 1] images
    with pytest.raises(ValueError, match="image_size"):
        TrainAugment(cfg)(torch.zeros(2, 128, 128, 3, dtype=torch.uint8))


def test_train_eval_and_robot_preprocessing_agree(root):
    """Train-time eval view (dataset sample), train view with the randomness off, and the robot view
    (the raw 256x256 frame, or a camera frame through camera_frame_to_model) are the same tensor."""
    t = Trajectory(root / "Drawer_Opening/Home1/Env1/demo1")
    robot_frames = read_video(t.video_path())  # what the robot's camera_frame_to_model makes of the scene
    no_randomness = AugmentConfig(crop_scale=(1.0, 1.0), crop_ratio=(1.0, 1.0), jitter=0.0, hue=0.0,
                                  jitter_p=0.0, grayscale_p=0.0, blur_p=0.0)  # fmt: skip
    for cache_size, image_size in [(256, 96), (96, 96), (256, 256)]:
        cfg = PreprocessConfig(image_size=image_size)
        ds = StickDataset([t], DataConfig(root=str(root), k=K, image_size=cache_size))
        batch = torch.stack([ds[i]["rgb"] for i in (0, 7, 11)])
        train_eval = preprocess_rgb(batch, cfg)
        robot = preprocess_rgb(robot_frames[[0, 7, 11]], cfg)
        assert train_eval.shape == (3, 3, image_size, image_size) and train_eval.dtype == torch.float32
        assert torch.equal(train_eval, robot)
        assert torch.equal(TrainAugment(cfg, no_randomness)(batch), robot)

    rng = np.random.default_rng(3)
    cfg = PreprocessConfig(image_size=112)
    landscape = rng.integers(0, 256, (360, 640, 3), dtype=np.uint8)
    assert torch.equal(preprocess_rgb(landscape, cfg), preprocess_rgb(camera_frame_to_model(landscape, False), cfg))
    portrait = np.ascontiguousarray(np.rot90(landscape, 1))  # the phone held upright sees the same scene
    assert torch.equal(preprocess_rgb(camera_frame_to_model(portrait, True), cfg), preprocess_rgb(landscape, cfg))
    with pytest.raises(TypeError):
        preprocess_rgb(landscape.astype(np.float32), cfg)
