"""``stick-data inspect`` and ``check`` on synthetic recordings with known ground truth."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import rewrite_zip

from stick_data import cli, inspection
from stick_data import trajectory as layout
from stick_data.convert import ConvertOptions, convert_batch
from stick_data.synthetic import make_recording

FPS = 30.0
RECORDINGS = {"land": dict(n_frames=40, orientation="landscape", seed=1),
              "port": dict(n_frames=30, orientation="portrait", seed=2)}  # fmt: skip


def run_cli(*argv: str) -> int:
    return cli.main(list(argv))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Two recordings (landscape, portrait) and their converted dataset, built once."""
    base = tmp_path_factory.mktemp("inspect")
    recs = {name: make_recording(base / f"{name}.r3d", rgb_size=(640, 360), **kw) for name, kw in RECORDINGS.items()}
    options = ConvertOptions(out=base / "ds", task="Task", home="Home", env="Env", gripper_from_metadata=True)
    results = convert_batch([r.path for r in recs.values()], options, workers=1, progress=False)
    assert all(r.status == "converted" for r in results), results
    return base / "ds", recs


@pytest.fixture
def damaged(dataset, tmp_path):
    """A private copy of the dataset to break; returns (root, folder of trajectory 'land')."""
    root = tmp_path / "ds"
    shutil.copytree(dataset[0], root)
    return root, root / "Task" / "Home" / "Env" / "land"


def independent_path_length(camera_to_world: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(camera_to_world[:, :3, 3], axis=0), axis=1)))


def inspect_json(capsys, path: Path) -> dict:
    assert run_cli("inspect", str(path), "--json") == 0
    return json.loads(capsys.readouterr().out)


# ---------------------------------------------------------------- inspect


@pytest.mark.parametrize("name", sorted(RECORDINGS))
def test_inspect_r3d_matches_ground_truth(dataset, capsys, name):
    rec = dataset[1][name]
    n = RECORDINGS[name]["n_frames"]
    got = inspect_json(capsys, rec.path)
    assert got["kind"] == "r3d"
    assert got["frames"] == n
    assert got["orientation"] == rec.orientation
    assert got["fps"] == FPS
    assert got["duration_s"] == pytest.approx(n / FPS)  # N frames at FPS
    assert got["path_length_m"] == pytest.approx(independent_path_length(rec.camera_to_world), abs=1e-9)
    stored = [640, 360] if rec.orientation == "landscape" else [360, 640]
    assert got["rgb_stored"] == stored and got["rgb_landscape"] == [640, 360]
    assert got["depth"] == [256, 192]
    valid = np.mean(np.isfinite(rec.depth) & (rec.depth > 0), axis=(1, 2))
    assert got["depth_validity"]["overall"] == pytest.approx(valid.mean())
    assert got["depth_validity"]["worst"] == pytest.approx(valid.min())
    assert got["confidence"] is True
    assert got["gripper_range"] == pytest.approx([rec.gripper.min(), rec.gripper.max()])
    assert not any(got["missing"].values()) and got["bad_depth_frames"] == []


@pytest.mark.parametrize("name", sorted(RECORDINGS))
def test_inspect_folder_matches_ground_truth(dataset, capsys, name):
    root, recs = dataset
    rec, n = recs[name], RECORDINGS[name]["n_frames"]
    got = inspect_json(capsys, root / "Task" / "Home" / "Env" / name)
    assert got["kind"] == "trajectory"
    assert got["frames"] == n
    assert got["orientation"] == rec.orientation
    assert got["duration_s"] == pytest.approx(n / FPS)
    assert got["path_length_m"] == pytest.approx(independent_path_length(rec.camera_to_world), abs=1e-9)
    assert got["video"] == {"frames": n, "width": 256, "height": 256, "fps": FPS, "codec": "h264"}
    assert got["conversion"]["frames"] == n
    assert got["depth"] == [256, 192] and got["confidence"] is True


def test_inspect_r3d_reports_missing_members(dataset, tmp_path, capsys):
    holed = rewrite_zip(dataset[1]["land"].path, tmp_path / "holed.r3d", drop=("rgbd/3.depth", "rgbd/5.jpg"))
    got = inspect_json(capsys, holed)
    assert got["missing"] == {"jpg": [5], "depth": [3], "conf": []}
    assert got["bad_depth_frames"] == [3]
    assert got["depth_validity"]["worst"] == 0.0 and got["depth_validity"]["worst_frame"] == 3


def test_folder_without_metadata_copy(damaged, capsys):
    """Folders of other writers carry no metadata.json: inspect falls back, check accepts it."""
    root, folder = damaged
    (folder / layout.METADATA).unlink()
    got = inspect_json(capsys, folder)
    assert got["orientation"] == "landscape"  # from completed.txt
    assert got["fps"] == FPS and got["duration_s"] == pytest.approx(40 / FPS)
    assert got["rgb_stored"] is None and got["frames"] == 40
    assert run_cli("check", str(root)) == 0


def test_inspect_text_is_aligned(dataset, capsys):
    root, _ = dataset
    assert run_cli("inspect", str(root / "Task" / "Home" / "Env" / "land")) == 0
    lines = capsys.readouterr().out.splitlines()
    fields = {line.split("  ")[0]: line for line in lines if not line.startswith(" ")}
    assert fields["frames"].split()[-1] == "40"
    assert fields["orientation"].split()[-1] == "landscape"
    assert "h264 256x256, 40 frames" in fields["video"]
    columns = {len(line) - len(line[len(label) :].lstrip()) for label, line in fields.items() if line != label}
    assert len(columns) == 1  # every value starts in the same column


def test_inspect_bad_input_exits_2_with_one_line(tmp_path, capsys):
    garbage = tmp_path / "broken.r3d"
    garbage.write_bytes(b"not a zip at all")
    assert run_cli("inspect", str(garbage)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "broken.r3d" in err and "ZIP" in err
    assert run_cli("inspect", str(tmp_path)) == 2
    assert "not a trajectory folder" in capsys.readouterr().err


def test_inspect_damaged_folder_exits_2(damaged, capsys):
    _, folder = damaged
    (folder / layout.DEPTH).write_bytes(b"\x00" * 100)
    assert run_cli("inspect", str(folder)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(folder) in err


# ---------------------------------------------------------------- check


@pytest.mark.parametrize("quick", [False, True])
def test_check_passes_good_dataset(dataset, capsys, quick):
    assert run_cli("check", str(dataset[0]), *(["--quick"] if quick else [])) == 0
    out = capsys.readouterr().out
    assert "BAD" not in out
    assert out.strip().splitlines()[-1] == "2 trajectories: 2 good, 0 bad, 0 suspicious"


def _truncate_depth(folder: Path) -> None:
    data = (folder / layout.DEPTH).read_bytes()
    (folder / layout.DEPTH).write_bytes(data[: len(data) // 2])


def _drop_label_key(folder: Path) -> None:
    labels = json.loads((folder / layout.LABELS).read_text())
    del labels["5"]
    (folder / layout.LABELS).write_text(json.dumps(labels))


def _garbage_video(folder: Path) -> None:
    (folder / layout.VIDEO).write_bytes(np.random.default_rng(0).bytes(5000))


def _remove_depth(folder: Path) -> None:
    (folder / layout.DEPTH).unlink()


def _fewer_labels(folder: Path) -> None:
    rel, gripper = layout.Trajectory(folder).labels()
    (folder / layout.LABELS).write_text(layout.labels_to_json(rel[:-3], gripper[:-3]))


def _no_completed(folder: Path) -> None:
    (folder / layout.COMPLETED).unlink()


DAMAGE = {
    "truncated depth": (_truncate_depth, "compressed_np_depth_float32.bin: does not decompress"),
    "labels missing key": (_drop_label_key, "labels.json: keys are not the frame indices"),
    "garbage video": (_garbage_video, "compressed_video_h264.mp4: not a readable video"),
    "removed file": (_remove_depth, "missing compressed_np_depth_float32.bin"),
    "frame counts": (
        _fewer_labels,
        "frame counts disagree: video 40, depth 40, confidence 40, labels 37",
    ),
    "no completed.txt": (_no_completed, "missing completed.txt"),
}


@pytest.mark.parametrize("quick", [False, True], ids=["full", "quick"])
@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_check_catches_damage(damaged, capsys, kind, quick):
    root, folder = damaged
    damage, expected = DAMAGE[kind]
    damage(folder)
    assert run_cli("check", str(root), *(["--quick"] if quick else [])) == 1
    lines = capsys.readouterr().out.strip().splitlines()
    assert any(line.startswith("BAD Task/Home/Env/land: ") and expected in line for line in lines), lines
    assert not any("Env/port" in line for line in lines)
    assert lines[-1] == "2 trajectories: 1 good, 1 bad, 0 suspicious"


def test_check_lists_every_problem_as_json(damaged, capsys):
    root, folder = damaged
    _garbage_video(folder)
    _fewer_labels(folder)
    assert run_cli("check", str(root), "--json") == 1
    report = json.loads(capsys.readouterr().out)
    assert report["total"] == 2 and len(report["good"]) == 1
    (bad,) = report["bad"]
    assert bad["folder"] == str(folder)
    assert any("not a readable video" in p for p in bad["problems"])
    assert any("frame counts disagree" in p and "labels 37" in p for p in bad["problems"])


def test_check_empty_root_exits_1(tmp_path, capsys):
    assert run_cli("check", str(tmp_path)) == 1
    assert "no trajectories" in capsys.readouterr().err


def test_label_value_checks():
    n = 5
    rel = np.tile(np.eye(4), (n, 1, 1))
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    gripper = np.full(n, 0.5)
    assert inspection.check_label_values(rel, quats, gripper) == []
    quats[3] *= 1.1
    rel[0, 0, 3] = 0.2
    rel[2, 1, 3] = np.nan
    gripper[4] = 1.5
    problems = inspection.check_label_values(rel, quats, gripper)
    assert problems == [
        "labels.json: non-unit quaternion in 1 frame(s), first 3",
        "labels.json: frame 0 is not the identity pose",
        "labels.json: non-finite xyz in 1 frame(s), first 2",
        "labels.json: gripper outside [0, 1] in 1 frame(s), first 4",
    ]


def test_frame_count_and_confidence_checks():
    assert inspection.check_frame_counts({"video": 10, "depth": 10, "labels": None}) == []
    assert inspection.check_frame_counts({"video": 10, "depth": 9}) == ["frame counts disagree: video 10, depth 9"]
    conf = np.zeros((3, 192, 256), np.uint8)
    assert inspection.check_confidence_values(conf) == []
    conf[1, 5, 5] = 7
    assert inspection.check_confidence_values(conf) == [
        "compressed_np_confs.bin: values above 2 in 1 frame(s), first 1"
    ]
