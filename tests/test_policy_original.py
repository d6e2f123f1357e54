"""Original Dobb-E policy checkpoints, in the original's own on-disk layout, act as the original does: the
expected actions come from an independent re-statement of its forward pass (tests/original_dobbe.py), for
RGB-D and RGB-only policies, through ``policy.load`` and the original robot's preprocessing."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from original_dobbe import policy_action, write_policy_checkpoint

import policy
from policy import checkpoint
from policy.loading import load_dobbe_policy
from policy.preprocess import DOBBE_ORIGINAL, PreprocessConfig, model_frames

TOLERANCE = 1e-5


def camera_frames(n: int = 2, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Landscape 640x480 camera frames with texture at several scales, depth 192x256 with invalid pixels."""
    rng = np.random.default_rng(seed)
    coarse = np.stack([cv2.resize(rng.integers(0, 256, (12, 16, 3), dtype=np.uint8), (640, 480),
                                  interpolation=cv2.INTER_LINEAR) for _ in range(n)])  # fmt: skip
    rgb = np.clip(coarse.astype(np.int16) + rng.integers(-20, 21, coarse.shape), 0, 255).astype(np.uint8)
    depth = rng.uniform(0.3, 2.5, (n, 192, 256)).astype(np.float32)
    depth[:, :20, :30] = np.nan
    depth[:, 100:110, 50:60] = 0.0
    return rgb, depth


@pytest.fixture(scope="module", params=[True, False], ids=["rgbd", "rgb_only"])
def original(request, tmp_path_factory):
    path = tmp_path_factory.mktemp("dobbe") / "original.pt"
    sd = write_policy_checkpoint(path, use_depth=request.param, seed=int(request.param))
    return path, sd, request.param


def test_original_file_loads_with_weights_only(original):
    path, _, use_depth = original
    raw = torch.load(path, weights_only=True)
    assert set(raw) == {"cfg", "epoch", "model", "optimizer", "scheduler", "loss_fn"}
    assert raw["cfg"]["use_depth"] is use_depth and raw["model"]["fc1.weight"].shape == (512, 1024)


def test_policy_load_acts_as_the_original(original):
    path, sd, use_depth = original
    acting = policy.load(path)
    assert acting.preprocess.mode == DOBBE_ORIGINAL and acting.preprocess.image_size == 224
    assert acting.preprocess.use_depth is use_depth
    assert acting.axis_change == "portrait" and acting.method == "bc"
    rgb, depth = camera_frames()
    ours = acting.act_batch(rgb, depth if use_depth else None)
    expected = np.stack([policy_action(sd, r, d, use_depth) for r, d in zip(rgb, depth, strict=True)])
    assert np.abs(expected[:, :6]).max() > 1e-3  # the actions are not trivially zero
    np.testing.assert_allclose(ours, expected, rtol=0, atol=TOLERANCE)


def test_rgb_only_policy_ignores_depth_and_differs_from_a_depth_reading(original):
    path, sd, use_depth = original
    if use_depth:
        pytest.skip("RGB-only case")
    rgb, depth = camera_frames(1)
    acting = policy.load(path)
    np.testing.assert_array_equal(acting.act(rgb[0]), acting.act(rgb[0], depth[0]))
    as_depth = policy_action(sd, rgb[0], depth[0], use_depth=True)
    assert np.abs(acting.act(rgb[0]) - as_depth).max() > 100 * TOLERANCE  # the old misreading is visible


def test_load_dobbe_policy_reads_use_depth_from_cfg_and_refuses_to_guess(original, tmp_path):
    path, _, use_depth = original
    model = load_dobbe_policy(path)
    assert model.use_depth is use_depth and model.duplicate_features is not use_depth
    raw = torch.load(path, weights_only=True)
    del raw["cfg"]["use_depth"]
    torch.save(raw, tmp_path / "no_flag.pt")
    with pytest.raises(ValueError, match=r"no_flag\.pt: .*no boolean use_depth"):
        load_dobbe_policy(tmp_path / "no_flag.pt")
    with pytest.raises(ValueError, match=r"no_flag\.pt: .*no boolean use_depth"):
        policy.load(tmp_path / "no_flag.pt")
    assert load_dobbe_policy(tmp_path / "no_flag.pt", use_depth=use_depth).use_depth is use_depth


def test_original_layout_errors_name_the_file(original, tmp_path):
    path, _, _ = original
    raw = torch.load(path, weights_only=True)
    del raw["model"]["act_std"]
    torch.save(raw, tmp_path / "partial.pt")
    with pytest.raises(ValueError, match=r"partial\.pt: .*act_std"):
        load_dobbe_policy(tmp_path / "partial.pt")
    raw["model"] = {"head.weight": torch.zeros(3)}
    torch.save(raw, tmp_path / "other.pt")
    with pytest.raises(ValueError, match=r"other\.pt: not a Dobb-E policy"):
        checkpoint.read(tmp_path / "other.pt")


def test_dobbe_original_preprocessing_is_cubic_squash_and_centre_crop():
    rgb, _ = camera_frames(1)
    frames = model_frames(rgb, 224, DOBBE_ORIGINAL).numpy()
    expected = cv2.resize(rgb[0], (256, 256), interpolation=cv2.INTER_CUBIC)[16:240, 16:240]
    np.testing.assert_array_equal(frames[0], expected)
    square = cv2.resize(rgb[0], (256, 256), interpolation=cv2.INTER_CUBIC)  # a 256x256 frame is not resized again
    np.testing.assert_array_equal(model_frames(square, 224, DOBBE_ORIGINAL)[0].numpy(), square[16:240, 16:240])
    with pytest.raises(ValueError, match="unknown preprocessing mode 'crop'"):
        PreprocessConfig(mode="crop")
