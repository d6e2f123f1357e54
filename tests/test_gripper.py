"""Gripper labeler: median filter, training from every source kind, checkpoint handling, CLI."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from stick_data import cli, image, synthetic, trajectory
from stick_data.gripper import GripperLabeler, median_filter
from stick_data.gripper.model import FORMAT_VERSION
from stick_data.gripper.train import (
    DataError,
    Recording,
    TrainConfig,
    load_data,
    split_recordings,
    train,
)
from stick_data.r3d import R3DReader
from stick_data.video import H264Writer

RGB_SIZE = (640, 360)  # small frames keep recording and decoding fast
N_FRAMES = 48
N_RECORDINGS = 8


def dataset_frames(path: Path) -> np.ndarray:
    """Exactly what the converter feeds the labeler."""
    with R3DReader(path) as reader:
        return np.stack([image.resize_to_model(reader.read_rgb(i, 256)) for i in range(len(reader))])


def tip_pixels(opening: float, width: int, height: int) -> tuple[float, float, float, float]:
    """Centres of the red finger caps in the 256x256 frame (the geometry of synthetic.draw_fingers)."""
    cx, half_gap = width // 2, int(width * (0.04 + 0.16 * opening))
    fw, top = max(2, width // 16), int(height * 0.72)
    y = (top + fw / 4) * 256 / height
    x1 = (cx - half_gap - fw / 2) * 256 / width
    x2 = (cx + half_gap + fw / 2) * 256 / width
    return x1, y, x2, y


def run_cli(argv: list[str]) -> int:
    return cli.main(argv)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> list[synthetic.SyntheticRecording]:
    root = tmp_path_factory.mktemp("recordings")
    return [synthetic.make_recording(root / f"rec{s}.r3d", N_FRAMES, rgb_size=RGB_SIZE, seed=s)
            for s in range(N_RECORDINGS)]  # fmt: skip


@pytest.fixture(scope="module")
def heldout(tmp_path_factory) -> synthetic.SyntheticRecording:
    return synthetic.make_recording(tmp_path_factory.mktemp("heldout") / "other.r3d", 40, rgb_size=RGB_SIZE, seed=123)


@pytest.fixture(scope="module")
def checkpoint(recordings, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("model") / "gripper.pt"
    assert (
        run_cli(
            [
                "gripper",
                "train",
                "--data",
                str(recordings[0].path.parent),
                "--out",
                str(out),
                "--epochs",
                "8",
            ]
        )
        == 0
    )
    return out


# ---------------------------------------------------------------- median filter


def test_median_filter_numbers():
    values = np.array([0, 5, 1, 1, 9, 1, 2], dtype=float)
    np.testing.assert_array_equal(median_filter(values, 3), [0, 1, 1, 1, 1, 2, 2])
    np.testing.assert_array_equal(median_filter(values, 5), [0, 1, 1, 1, 1, 2, 2])
    np.testing.assert_array_equal(median_filter([3, 1], 5), [3, 1])  # window longer than the sequence
    step = np.array([1, 1, 1, 0, 0, 0], dtype=float)
    np.testing.assert_array_equal(median_filter(step, 3), step)  # edges do not move
    same = median_filter(values, 1)
    np.testing.assert_array_equal(same, values)
    assert same is not values and same.dtype == np.float64
    for bad in (0, 2, -1):
        with pytest.raises(ValueError, match="odd"):
            median_filter(values, bad)


# ---------------------------------------------------------------- training and prediction


def test_training_reaches_low_val_mse_and_tracks_heldout(checkpoint, heldout, capsys):
    labeler = GripperLabeler.load(checkpoint)
    info = labeler.info
    assert info.val_mse < 0.01
    assert info.frames == N_RECORDINGS * N_FRAMES and info.train_frames + info.val_frames == info.frames
    assert info.recordings == N_RECORDINGS and len(info.val_recordings) == 2  # 20 % of 8
    assert labeler.input_size == 128

    pred = labeler.predict(dataset_frames(heldout.path))
    assert pred.shape == heldout.gripper.shape and pred.dtype == np.float64
    assert np.all((pred >= 0) & (pred <= 1))
    assert np.mean((pred - heldout.gripper) ** 2) < 0.01
    assert np.corrcoef(pred, heldout.gripper)[0, 1] > 0.95


def test_predict_is_deterministic_and_keeps_thread_count(checkpoint, heldout):
    labeler = GripperLabeler.load(checkpoint)
    frames = dataset_frames(heldout.path)
    threads = torch.get_num_threads()
    first = labeler.predict(frames)
    np.testing.assert_array_equal(labeler.predict(frames), first)
    np.testing.assert_allclose(
        np.concatenate([labeler.predict(frames[:7]), labeler.predict(frames[7:])]), first, atol=1e-6
    )
    assert torch.get_num_threads() == threads
    assert labeler.predict(frames[:0]).shape == (0,)
    with pytest.raises(ValueError, match="256"):
        labeler.predict(frames[:, :128])


def test_bad_checkpoint_files_name_the_file(checkpoint, tmp_path):
    missing = tmp_path / "missing.pt"
    with pytest.raises(ValueError, match="missing.pt"):
        GripperLabeler.load(missing)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="garbage.pt.*not a gripper labeler checkpoint"):
        GripperLabeler.load(garbage)
    foreign = tmp_path / "foreign.pt"
    torch.save({"model": {"w": torch.zeros(2)}}, foreign)
    with pytest.raises(ValueError, match="foreign.pt.*not a gripper labeler checkpoint"):
        GripperLabeler.load(foreign)
    payload = torch.load(checkpoint, weights_only=True)
    payload["version"] = FORMAT_VERSION + 1
    future = tmp_path / "future.pt"
    torch.save(payload, future)
    with pytest.raises(ValueError, match="future.pt.*version"):
        GripperLabeler.load(future)


# ---------------------------------------------------------------- other sources


def test_csv_of_tip_marks_trains_a_labeler(recordings, heldout, tmp_path, capsys):
    marks = tmp_path / "marks" / "tips.csv"
    marks.parent.mkdir()
    expected = []
    with marks.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["source", "frame", "x1", "y1", "x2", "y2"])
        for rec in recordings:
            for i in range(0, N_FRAMES, 2):
                x1, y1, x2, y2 = tip_pixels(rec.gripper[i], *RGB_SIZE)
                source = os.path.relpath(rec.path, marks.parent)  # resolved against the CSV's folder
                writer.writerow([source, i, x1, y1, x2, y2])
                expected.append(x2 - x1)
    expected = np.array(expected)

    data = load_data([marks], TrainConfig())
    got = np.concatenate([r.targets for r in data.recordings])
    np.testing.assert_allclose(got, expected / expected.max(), atol=1e-6)
    data = load_data([marks], TrainConfig(max_tip_distance=200.0))
    np.testing.assert_allclose(np.concatenate([r.targets for r in data.recordings]), expected / 200, atol=1e-6)

    out = tmp_path / "csv.pt"
    assert run_cli(["gripper", "train", "--data", str(marks), "--out", str(out), "--epochs", "10"]) == 0
    summary = capsys.readouterr().out.strip().splitlines()[-1]
    assert f"{len(expected)} frames" in summary and "val MSE" in summary and str(out) in summary
    labeler = GripperLabeler.load(out)
    assert labeler.info.val_mse < 0.01
    truth = np.array([tip_pixels(g, *RGB_SIZE) for g in heldout.gripper])
    truth = (truth[:, 2] - truth[:, 0]) / expected.max()
    pred = labeler.predict(dataset_frames(heldout.path))
    assert np.mean((pred - truth) ** 2) < 0.01 and np.corrcoef(pred, truth)[0, 1] > 0.95


def write_trajectory(folder: Path, frames: np.ndarray, gripper: np.ndarray, gripper_source: str) -> None:
    folder.mkdir(parents=True)
    with H264Writer(folder / trajectory.VIDEO, 256, 256, 30.0) as video:
        for f in frames:
            video.write(f)
    rel = np.repeat(np.eye(4)[None], len(frames), axis=0)
    (folder / trajectory.LABELS).write_text(trajectory.labels_to_json(rel, gripper))
    (folder / trajectory.COMPLETED).write_text(json.dumps({"gripper_source": gripper_source}))


def test_converted_dataset_uses_only_ground_truth_trajectories(recordings, tmp_path):
    frames = dataset_frames(recordings[0].path)
    root = tmp_path / "dataset"
    write_trajectory(root / "Task" / "Home1" / "Env1" / "truth", frames, recordings[0].gripper, "metadata")
    write_trajectory(root / "Task" / "Home1" / "Env1" / "guessed", frames, recordings[0].gripper, "model")

    data = load_data([root], TrainConfig())
    assert [Path(r.name).name for r in data.recordings] == ["truth"]
    np.testing.assert_allclose(data.recordings[0].targets, recordings[0].gripper, atol=1e-6)
    assert data.recordings[0].frames.shape == (N_FRAMES, 128, 128, 3)
    assert any("guessed" in note and "skipped" in note for note in data.notes)


def test_split_holds_out_whole_recordings():
    recs = [Recording(f"r{i}", np.zeros((3, 128, 128, 3), np.uint8), np.zeros(3, np.float32)) for i in range(10)]
    train_recs, val_recs = split_recordings(recs, 0.2, seed=0)
    assert len(val_recs) == 2 and len(train_recs) == 8
    assert {r.name for r in train_recs}.isdisjoint(r.name for r in val_recs)
    assert len(split_recordings(recs[:2], 0.01, seed=0)[1]) == 1  # at least one
    assert len(split_recordings(recs[:2], 0.99, seed=0)[0]) == 1  # never all
    with pytest.raises(DataError, match="at least 2 recordings"):
        split_recordings(recs[:1], 0.2, seed=0)


# ---------------------------------------------------------------- bad input


def test_cli_bad_input_exits_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "broken.r3d"
    bad.write_bytes(b"this is not a zip")
    out = tmp_path / "model.pt"
    assert run_cli(["gripper", "train", "--data", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "broken.r3d" in err and len(err.splitlines()) == 1

    unlabelled = tmp_path / "unlabelled"
    unlabelled.mkdir()
    synthetic.make_recording(unlabelled / "a.r3d", 4, rgb_size=RGB_SIZE, gripper_in_metadata=False)
    assert run_cli(["gripper", "train", "--data", str(unlabelled), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "no usable labelled frames" in err and "a.r3d" in err and len(err.splitlines()) == 1

    assert run_cli(["gripper", "train", "--data", str(tmp_path / "nowhere"), "--out", str(out)]) == 2
    assert "nowhere" in capsys.readouterr().err
    assert not out.exists()


def test_training_is_reproducible(tmp_path):
    paths = [synthetic.make_recording(tmp_path / f"{s}.r3d", 8, rgb_size=RGB_SIZE, seed=s).path for s in range(2)]
    config = TrainConfig(epochs=1, batch_size=4)
    threads = torch.get_num_threads()
    a, b = train(paths, config, progress=False), train(paths, config, progress=False)
    assert torch.get_num_threads() == threads  # training runs on one thread, then restores the count
    assert a.info == b.info
    for (ka, va), (kb, vb) in zip(a.model.state_dict().items(), b.model.state_dict().items(), strict=True):
        assert ka == kb and torch.equal(va, vb)


# ---------------------------------------------------------------- through the converter


def test_converter_labels_frames_with_the_model(checkpoint, heldout, recordings, tmp_path):
    """`stick-data convert --gripper-model`: predictions (median-filtered) land in labels.json,
    also from pool workers (two recordings, two processes)."""
    from stick_data.convert import ConvertOptions, convert_batch

    opts = ConvertOptions(out=tmp_path / "out", task="T", home="H", env="E", gripper_model=checkpoint)
    results = convert_batch([heldout.path, recordings[0].path], opts, workers=2, progress=False)
    assert [r.status for r in results] == ["converted", "converted"], [r.message for r in results]
    t = trajectory.Trajectory(results[0].output)
    _, gripper = t.labels()
    assert np.mean((gripper - heldout.gripper) ** 2) < 0.01
    assert np.corrcoef(gripper, heldout.gripper)[0, 1] > 0.95
    assert t.conversion_info()["gripper_source"] == f"model:{checkpoint}"


def test_convert_cli_rejects_a_bad_model_before_the_batch(heldout, tmp_path, capsys):
    from stick_data.cli import main

    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a model")
    code = main(["convert", str(heldout.path), "--out", str(tmp_path / "out"), "--task", "T", "--home", "H",
                 "--env", "E", "--gripper-model", str(bad), "--quiet"])  # fmt: skip
    assert code == 2 and str(bad) in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
