"""The original Dobb-E gripper labeler (``gripper_model.pth``): told apart from ours by its keys, preprocessed
with Pillow's bilinear resize, and giving the openings of an independent re-statement of
its forward pass (tests/original_dobbe.py) through ``stick-data convert --gripper-model``."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch
from conftest import make, options
from original_dobbe import gripper_opening, write_gripper_model
from PIL import Image

from nets.bf16 import bf16_supported
from stick_data import cli, convert
from stick_data.gripper import GripperLabeler, load_labeler
from stick_data.gripper.original import OriginalLabeler, pil_resize
from stick_data.precision import BF16_OPENING_BOUND
from stick_data.r3d import R3DReader

TOLERANCE = 1e-5


def textured(h: int, w: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    coarse = cv2.resize(rng.integers(0, 256, (max(h // 30, 2), max(w // 30, 2), 3), dtype=np.uint8), (w, h),
                        interpolation=cv2.INTER_LINEAR)  # fmt: skip
    return np.clip(coarse.astype(np.int16) + rng.integers(-50, 51, coarse.shape), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("shape", [(720, 1280), (1280, 720), (480, 640), (1440, 1920), (200, 150), (224, 224),
                                   (100, 400), (721, 1279)])  # fmt: skip
def test_pil_resize_equals_pillow_bytes(shape):
    rgb = textured(*shape, seed=shape[0])
    expected = np.asarray(Image.fromarray(rgb).resize((224, 224), Image.BILINEAR))
    np.testing.assert_array_equal(pil_resize(rgb), expected)


@pytest.fixture(scope="module")
def original_model(tmp_path_factory):
    path = tmp_path_factory.mktemp("gripper") / "gripper_model.pth"
    return path, write_gripper_model(path)


@pytest.mark.parametrize("backend", ["torch", "onnx"])
def test_original_labeler_matches_the_original_forward(original_model, backend):
    path, sd = original_model
    if backend == "onnx":
        pytest.importorskip("onnxruntime")
    labeler = OriginalLabeler.load(torch.load(path, weights_only=True), path, backend=backend, threads=2)
    frames = np.stack([textured(360, 640, seed=s) for s in range(3)])
    expected = np.array([gripper_opening(sd, f) for f in frames])
    assert np.ptp(expected) > 1e-3  # different frames, different openings
    np.testing.assert_allclose(labeler.predict(frames), expected, rtol=0, atol=TOLERANCE)


def test_labeler_files_are_told_apart_by_their_keys(original_model, tmp_path):
    path, _ = original_model
    assert isinstance(load_labeler(path), OriginalLabeler)
    sd = torch.load(path, weights_only=True)
    del sd["regressor.6.weight"]
    torch.save(sd, tmp_path / "damaged.pth")
    with pytest.raises(
        ValueError, match=r"damaged\.pth: not the original Dobb-E gripper model layout.*regressor\.6"
    ) as e:
        load_labeler(tmp_path / "damaged.pth")
    assert str(e.value).count("damaged.pth") == 1
    torch.save({"fc.weight": torch.zeros(2)}, tmp_path / "other.pth")
    with pytest.raises(ValueError, match=r"other\.pth: not a gripper labeler checkpoint"):
        load_labeler(tmp_path / "other.pth")
    from stick_data.gripper.model import GripperNet, TrainingInfo, save_checkpoint

    ours = save_checkpoint(tmp_path / "ours.pt", GripperNet(), TrainingInfo(0.0, 0.0, 0, 0, 0, 0))
    assert isinstance(load_labeler(ours), GripperLabeler)


@pytest.mark.parametrize("orientation", ["landscape", "portrait"])
def test_convert_with_the_original_model_gives_its_openings(original_model, tmp_path, orientation):
    path, sd = original_model
    rec = make(tmp_path / "demo.r3d", rgb_size=(320, 240), n_frames=10, orientation=orientation)
    out = tmp_path / "ds"
    assert cli.main(["convert", str(rec.path), "--out", str(out), "--task", "T", "--home", "H", "--env", "E",
                     "--gripper-model", str(path), "--workers", "1"]) == 0  # fmt: skip
    folder = convert.output_folder(rec.path, options(out, task="T", home="H", env="E"))
    info = json.loads((folder / "completed.txt").read_text())
    assert info["gripper_model_format"] == "dobbe_original"
    labels = json.loads((folder / "labels.json").read_text())
    with R3DReader(rec.path) as reader:  # the full-resolution frames, turned to landscape as the original's were
        frames = [reader.read_rgb(i) for i in range(len(reader))]
    assert frames[0].shape == (240, 320, 3)
    expected = [gripper_opening(sd, f) for f in frames]  # one opening per frame, no filtering
    np.testing.assert_allclose([labels[str(i)]["gripper"] for i in range(10)], expected, rtol=0, atol=TOLERANCE)


# ---------------------------------------------------------------- bf16: faster, within a stated bound of fp32

needs_bf16 = pytest.mark.skipif(not bf16_supported(), reason="no native bf16 on this CPU (AMX or AVX512-BF16)")


@needs_bf16
def test_bf16_openings_stay_within_the_bound_of_the_original(original_model):
    path, sd = original_model
    labeler = OriginalLabeler.load(torch.load(path, weights_only=True), path, precision="bf16")
    assert (labeler.precision, labeler.backend) == ("bf16", "torch-bf16")
    frames = np.stack([textured(360, 640, seed=s) for s in range(4)])
    expected = np.array([gripper_opening(sd, f) for f in frames])
    got = labeler.predict(frames)
    assert np.abs(got - expected).max() <= BF16_OPENING_BOUND
    assert np.abs(got - expected).max() > TOLERANCE  # reduced precision indeed: not the fp32 path under another name


@needs_bf16
def test_bf16_pads_a_short_batch_without_changing_the_openings(original_model):
    path, _ = original_model
    labeler = OriginalLabeler.load(torch.load(path, weights_only=True), path, precision="bf16")
    inputs = np.stack([labeler.prepare(textured(240, 320, seed=s)) for s in range(labeler.batch_size + 3)])
    whole = labeler.predict_prepared(inputs)  # one full batch, then a batch of 3 padded to full
    np.testing.assert_array_equal(labeler.predict_prepared(inputs[-3:]), whole[-3:])
    assert len(whole) == labeler.batch_size + 3


def test_bf16_is_refused_where_the_cpu_would_emulate_it(original_model, monkeypatch):
    import nets.bf16

    path, _ = original_model
    monkeypatch.setattr(nets.bf16, "bf16_supported", lambda: False)
    with pytest.raises(ValueError, match=r"gripper_model\.pth: .*bf16 needs a CPU with native bf16.*use fp32") as e:
        load_labeler(path, precision="bf16")
    assert str(e.value).count("gripper_model.pth") == 1


@needs_bf16
def test_convert_records_the_labelers_precision(original_model, tmp_path):
    path, sd = original_model
    rec = make(tmp_path / "demo.r3d", rgb_size=(320, 240), n_frames=6)
    out = tmp_path / "ds"
    assert cli.main(["convert", str(rec.path), "--out", str(out), "--task", "T", "--home", "H", "--env", "E",
                     "--gripper-model", str(path), "--gripper-precision", "bf16", "--workers", "1"]) == 0  # fmt: skip
    folder = convert.output_folder(rec.path, options(out, task="T", home="H", env="E"))
    info = json.loads((folder / "completed.txt").read_text())
    assert (info["gripper_model_format"], info["gripper_precision"]) == ("dobbe_original", "bf16")
    labels = json.loads((folder / "labels.json").read_text())
    with R3DReader(rec.path) as reader:
        expected = [gripper_opening(sd, reader.read_rgb(i)) for i in range(len(reader))]
    np.testing.assert_allclose([labels[str(i)]["gripper"] for i in range(6)], expected, rtol=0, atol=BF16_OPENING_BOUND)


def test_bf16_applies_to_the_original_file_only(tmp_path, capsys):
    from stick_data.gripper.model import GripperNet, TrainingInfo, save_checkpoint

    ours = save_checkpoint(tmp_path / "ours.pt", GripperNet(), TrainingInfo(0.0, 0.0, 0, 0, 0, 0))
    rec = make(tmp_path / "demo.r3d", rgb_size=(320, 240), n_frames=4)
    code = cli.main(["convert", str(rec.path), "--out", str(tmp_path / "ds"), "--task", "T", "--home", "H",
                     "--env", "E", "--gripper-model", str(ours), "--gripper-precision", "bf16"])  # fmt: skip
    assert code == 2
    assert "ours.pt: precision bf16 applies to the original Dobb-E gripper_model.pth only" in capsys.readouterr().err
    assert not (tmp_path / "ds").exists()  # refused before the batch: nothing written
