"""``stick-data import`` of the original Dobb-E folders and of stretch_ai recordings, on simulated demos:
exact round trips, and bad input failing one trajectory with a one-line reason naming the file."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import lzfse
import numpy as np
import pytest
from stick_data_sim import ENV, HOME, TASK

from stick_data import cli, pose
from stick_data import trajectory as layout
from stick_data.importers import stretch_ai
from stick_data.trajectory import Trajectory, find_trajectories
from stick_data.video import H264Writer, probe_video, read_video

ORIGINAL_FILES = (layout.VIDEO, layout.DEPTH, layout.CONFIDENCE, layout.LABELS)


def run(*argv: str) -> int:
    return cli.main(list(argv))


def first(root: Path) -> Trajectory:
    return find_trajectories(root)[0]


@pytest.fixture
def original(sim_dataset, tmp_path) -> Path:
    """The sim dataset as the original Dobb-E scripts left it: no metadata copy, plain-text markers,
    the export marker in one folder only, an r3d_files.txt beside the trajectories."""
    src = tmp_path / "original"
    for t in find_trajectories(sim_dataset):
        dst = src / t.folder.relative_to(sim_dataset)
        dst.mkdir(parents=True)
        for name in ORIGINAL_FILES:
            shutil.copyfile(t.folder / name, dst / name)
        (dst.parent / "r3d_files.txt").write_text(json.dumps([f"{t.folder.name}.r3d"]))
    (src / TASK / HOME / ENV / "drawer_open_000" / "rgb_rel_videos_exported.txt").write_text("")
    return src


def folder_bytes(folder: Path) -> dict[str, bytes]:
    return {name: (folder / name).read_bytes() for name in ORIGINAL_FILES}


def test_original_layout_imports_byte_for_byte_and_round_trips(original, tmp_path, capsys):
    assert run("import", str(original), "--out", str(tmp_path / "ours"), "--quiet") == 0
    assert "3 imported, 0 skipped, 0 failed" in capsys.readouterr().out
    ours = find_trajectories(tmp_path / "ours")
    assert [t.folder.relative_to(tmp_path / "ours") for t in ours] == sorted(
        p.relative_to(original) for p in original.glob("*/*/*/*") if p.is_dir())  # fmt: skip
    for t in ours:
        assert folder_bytes(t.folder) == folder_bytes(original / t.folder.relative_to(tmp_path / "ours"))
        info = t.conversion_info()
        assert info["importer"] == "dobbe" and info["axis_change"] == "portrait"  # the original's default
        assert info["frames"] == len(t.labels()[1]) and "assumed portrait" in info["warnings"][0]
    assert run("check", str(tmp_path / "ours")) == 0
    # our folders are the original layout too: importing them again changes nothing
    assert run("import", str(tmp_path / "ours"), "--out", str(tmp_path / "again"), "--from", "dobbe", "--quiet") == 0
    for t in find_trajectories(tmp_path / "again"):
        assert folder_bytes(t.folder) == folder_bytes(tmp_path / "ours" / t.folder.relative_to(tmp_path / "again"))
        assert t.conversion_info()["axis_change"] == "portrait"  # read from our completed.txt this time


def test_axis_change_from_the_metadata_copy_or_the_option(sim_dataset, original, tmp_path):
    one = original / TASK / HOME / ENV / "drawer_open_001"
    shutil.copyfile(sim_dataset / TASK / HOME / ENV / "drawer_open_001" / layout.METADATA, one / layout.METADATA)
    assert run("import", str(original), "--out", str(tmp_path / "a"), "--axis-change", "portrait", "--quiet") == 0
    infos = {t.folder.name + t.folder.parent.name: t.conversion_info() for t in find_trajectories(tmp_path / "a")}
    assert infos["drawer_open_001Env1"]["axis_change"] == "landscape"  # the sim Stick records landscape
    assert infos["drawer_open_000Env1"]["axis_change"] == "portrait" and not infos["drawer_open_000Env1"]["warnings"]


def test_a_flat_folder_needs_task_home_env(sim_dataset, tmp_path, capsys):
    flat = tmp_path / "flat" / "demo"
    shutil.copytree(sim_dataset / TASK / HOME / ENV / "drawer_open_000", flat)
    assert run("import", str(tmp_path / "flat"), "--out", str(tmp_path / "o"), "--quiet") == 1
    assert "give --task, --home, --env" in capsys.readouterr().out
    assert run("import", str(tmp_path / "flat"), "--out", str(tmp_path / "o"), "--task", "T", "--home", "H",
               "--env", "E", "--val", "--quiet") == 0  # fmt: skip
    assert (tmp_path / "o" / "T" / "H" / "E_val" / "demo" / layout.COMPLETED).is_file()


def corrupt_labels(folder: Path) -> None:
    labels = json.loads((folder / layout.LABELS).read_text())
    labels["5"]["quats"] = [0.0, 0.0, 0.0, 0.0]
    (folder / layout.LABELS).write_text(json.dumps(labels))


def drop_depth_frame(folder: Path) -> None:
    depth = layout.read_planes(folder / layout.DEPTH, np.float32)
    layout.write_planes(folder / layout.DEPTH, depth[:-1])


def garble_video(folder: Path) -> None:
    (folder / layout.VIDEO).write_bytes(b"\x00" * 4096)


def gripper_out_of_range(folder: Path) -> None:
    labels = json.loads((folder / layout.LABELS).read_text())
    labels["3"]["gripper"] = 1.7
    (folder / layout.LABELS).write_text(json.dumps(labels))


@pytest.mark.parametrize("damage, file, words", [
    (corrupt_labels, layout.LABELS, "zero"),
    (drop_depth_frame, layout.LABELS, "frame counts disagree"),
    (garble_video, layout.VIDEO, "not a readable video"),
    (gripper_out_of_range, layout.LABELS, "gripper outside [0, 1]"),
])  # fmt: skip
def test_bad_original_folder_fails_alone_with_one_line(original, tmp_path, capsys, damage, file, words):
    bad = original / TASK / HOME / ENV / "drawer_open_001"
    damage(bad)
    out = tmp_path / "ours"
    assert run("import", str(original), "--out", str(out), "--quiet") == 1
    text = capsys.readouterr().out
    failed = [line for line in text.splitlines() if line.strip().startswith("failed")]
    assert len(failed) == 1 and str(bad) in failed[0] and words in failed[0], text
    assert "2 imported" in text
    assert not (out / TASK / HOME / ENV / "drawer_open_001").exists()  # nothing half-written
    assert not [p for p in (out / TASK / HOME / ENV).iterdir() if p.name.startswith(".")]


# ---------------------------------------------------------------- stretch_ai


GRIPPER_SIZE = (320, 240)  # stretch_ai's gripper camera frames (read_dobbe_format.IMAGE_SIZE, w x h)


def write_stretch_ai_episode(t: Trajectory, folder: Path, success: str | None = "Success") -> np.ndarray:
    """A recording as stretch_ai's FileDataRecorder writes it, from a sim trajectory; returns the labels'
    relative poses it was built from."""
    folder.mkdir(parents=True)
    rel, gripper = t.labels()
    world = pose.make_transform(pose.rotvec_to_matrix(np.array([0.3, -0.2, 1.1])), np.array([0.5, -1.0, 0.9]))
    ee_cam = world @ pose.change_axes(rel, pose.P_OPTICAL.T)  # the optical frame the importer reads
    frames = read_video(t.video_path())
    with H264Writer(folder / stretch_ai.VIDEO, *GRIPPER_SIZE, fps=15) as video:
        for f in frames:
            video.write(cv2.resize(f, GRIPPER_SIZE))
    depth = np.stack([cv2.resize(d, GRIPPER_SIZE, interpolation=cv2.INTER_NEAREST) for d in t.depth()])
    (folder / stretch_ai.DEPTH).write_bytes(lzfse.compress(depth.astype(np.float32).tobytes()))
    (folder / stretch_ai.HEAD_VIDEO).write_bytes((folder / stretch_ai.VIDEO).read_bytes())
    steps = {str(i): {"ee_cam_pose": ee_cam[i].tolist(), "head_cam_pose": np.eye(4).tolist(), "xyz": [0, 0, 0],
                      "quats": [0, 0, 0, 1], "gripper": float(gripper[i]), "step": i, "ee_pose": np.eye(4).tolist(),
                      "observations": {}, "actions": {}, "waypoints": {}} for i in range(len(rel))}  # fmt: skip
    (folder / stretch_ai.LABELS).write_text(json.dumps(steps))
    configs = {"recording_type": "Dex Teleop", "task_name": "open_drawer", "user_name": "me", "env_name": "kitchen",
               "date": folder.name, "num_frames": len(rel), "git_branch": "main"}  # fmt: skip
    (folder / stretch_ai.CONFIGS).write_text(json.dumps(configs))
    (folder / "rgb_rel_videos_exported.txt").write_text("")
    (folder / stretch_ai.COMPLETED).write_text("Completed")
    if success is not None:
        (folder / stretch_ai.SUCCESS).write_text(success)
    return rel


@pytest.fixture
def stretch_ai_root(sim_dataset, tmp_path) -> tuple[Path, list[Trajectory]]:
    src = tmp_path / "stretch_ai"
    sources = find_trajectories(sim_dataset)[:2]
    for i, t in enumerate(sources):
        write_stretch_ai_episode(t, src / "open_drawer" / "me" / "kitchen" / f"2026-01-0{i + 1}--10-00-00")
    return src, sources


def test_stretch_ai_recordings_import_with_the_gripper_camera_as_the_wrist(stretch_ai_root, tmp_path, capsys):
    src, sources = stretch_ai_root
    assert run("import", str(src), "--out", str(tmp_path / "ours"), "--quiet") == 0  # layout detected
    imported = find_trajectories(tmp_path / "ours")
    assert [t.key(tmp_path / "ours") for t in imported] == [
        layout.TrajectoryKey("open_drawer", "me", "kitchen", f"2026-01-0{i + 1}--10-00-00", False) for i in range(2)
    ]
    for t, s in zip(imported, sources, strict=True):
        (rel, gripper), (rel0, gripper0) = t.labels(), s.labels()
        np.testing.assert_allclose(rel, rel0, atol=1e-9)  # the optical axis change undone exactly
        np.testing.assert_array_equal(gripper, gripper0)
        depth, depth0 = t.depth(), s.depth()
        assert depth.shape == depth0.shape  # 320x240 back to 256x192
        same = np.isfinite(depth0) & np.isfinite(depth)
        err = np.abs(depth[same] - depth0[same])  # nearest resampling there and back moves a pixel at most
        assert np.median(err) < 0.005 and np.mean(err < 0.02) > 0.95 and np.mean(same) > 0.9
        info = probe_video(t.video_path())
        assert (info.width, info.height, info.frames, info.fps) == (256, 256, len(rel), 15.0)
        record = t.conversion_info()
        assert record["axis_change"] == "optical" and record["success"] == "Success"
        assert "head camera streams not imported" in record["warnings"]
        assert json.loads((t.folder / "configs.json").read_text())["task_name"] == "open_drawer"
    assert run("check", str(tmp_path / "ours")) == 0
    # our folders read back as the original layout keep the axis change they record
    assert run("import", str(tmp_path / "ours"), "--out", str(tmp_path / "again"), "--from", "dobbe", "--quiet") == 0
    assert {t.conversion_info()["axis_change"] for t in find_trajectories(tmp_path / "again")} == {"optical"}


def test_stretch_ai_failed_demos_are_skipped_unless_asked(stretch_ai_root, tmp_path, capsys):
    src, _ = stretch_ai_root
    failed = next(src.glob("*/*/*/2026-01-02*"))
    (failed / stretch_ai.SUCCESS).write_text("Failure")
    assert run("import", str(src), "--out", str(tmp_path / "a"), "--quiet") == 0
    out = capsys.readouterr().out
    assert "1 imported, 1 skipped" in out and "says 'Failure'" in out
    assert run("import", str(src), "--out", str(tmp_path / "b"), "--include-failures", "--quiet") == 0
    assert len(find_trajectories(tmp_path / "b")) == 2


@pytest.mark.parametrize("damage, file, words", [
    (lambda f: (f / stretch_ai.COMPLETED).unlink(), stretch_ai.COMPLETED, "not finished"),
    (lambda f: (f / stretch_ai.CONFIGS).write_text("{"), stretch_ai.CONFIGS, "not JSON"),
    (lambda f: (f / stretch_ai.DEPTH).write_bytes(lzfse.compress(b"\x00" * 1000)), stretch_ai.DEPTH, "bytes, expected"),
    (lambda f: (f / stretch_ai.LABELS).write_text(json.dumps({"0": {"gripper": 1}})), stretch_ai.LABELS, "malformed step"),
])  # fmt: skip
def test_bad_stretch_ai_recording_fails_alone(stretch_ai_root, tmp_path, capsys, damage, file, words):
    src, _ = stretch_ai_root
    bad = next(src.glob("*/*/*/2026-01-02*"))
    damage(bad)
    assert run("import", str(src), "--out", str(tmp_path / "o"), "--quiet") == 1
    failed = [line for line in capsys.readouterr().out.splitlines() if line.strip().startswith("failed")]
    assert len(failed) == 1 and str(bad / file) in failed[0] and words in failed[0], failed
    assert len(find_trajectories(tmp_path / "o")) == 1
    assert not (tmp_path / "o" / "open_drawer" / "me" / "kitchen" / bad.name).exists()
