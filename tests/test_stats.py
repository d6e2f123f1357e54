"""``stick-data stats`` against an independent computation from the synthetic ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from stick_data import cli, stats
from stick_data.convert import ConvertOptions, convert_batch
from stick_data.synthetic import SyntheticRecording, make_recording

# formats.md section 2: ARKit -> robot camera axes
P = {
    "landscape": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
    "portrait": np.array([[0.0, 1, 0], [0, 0, -1], [-1, 0, 0]]),
}
# name: (recording arguments, (task, home, env, val))
LAYOUT = {
    "a": (dict(n_frames=40, orientation="landscape", seed=1), ("Drawer", "Home1", "Env1", False)),
    "b": (dict(n_frames=30, orientation="portrait", seed=2), ("Drawer", "Home1", "Env1", False)),
    "c": (dict(n_frames=24, orientation="landscape", seed=3), ("Drawer", "Home1", "Env1", True)),
    "d": (
        dict(n_frames=20, orientation="landscape", seed=4, fps=15.0),
        ("Door", "Home2", "Env3", False),
    ),
}


def run_cli(*argv: str) -> int:
    return cli.main(list(argv))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    base = tmp_path_factory.mktemp("stats")
    root = base / "ds"
    recs: dict[str, SyntheticRecording] = {}
    for name, (kw, (task, home, env, val)) in LAYOUT.items():
        recs[name] = make_recording(base / f"{name}.r3d", rgb_size=(640, 360), **kw)
        options = ConvertOptions(out=root, task=task, home=home, env=env, val=val, gripper_from_metadata=True)
        (result,) = convert_batch([recs[name].path], options, workers=1, progress=False)
        assert result.status == "converted", result
    return root, recs


def expected_actions(rec: SyntheticRecording, k: int) -> np.ndarray:
    """formats.md sections 2-3 written out with numpy and scipy."""
    p4 = np.eye(4)
    p4[:3, :3] = P[rec.orientation]
    t0_inv = np.linalg.inv(rec.camera_to_world[0])
    rel = np.array([p4 @ t0_inv @ t @ p4.T for t in rec.camera_to_world])
    out = []
    for i in range(len(rel) - k):
        a = np.linalg.inv(rel[i]) @ rel[i + k]
        rotvec = Rotation.from_matrix(a[:3, :3]).as_rotvec()
        out.append(np.concatenate([a[:3, 3], rotvec, [rec.gripper[i + k]]]))
    return np.array(out).reshape(-1, 7)


def test_counts_and_hours(dataset):
    root, _ = dataset
    s = stats.compute_stats(root, k=8)
    groups = {(g.task, g.home, g.env, g.val): g for g in s.groups}
    expected: dict[tuple, list[tuple[int, float]]] = {}
    for kw, key in LAYOUT.values():
        expected.setdefault(key, []).append((kw["n_frames"], kw.get("fps", 30.0)))
    assert set(groups) == set(expected)
    for key, recs in expected.items():
        g = groups[key]
        assert g.trajectories == len(recs)
        assert g.frames == sum(n for n, _ in recs)
        assert g.hours == pytest.approx(sum(n / fps / 3600 for n, fps in recs))
    assert s.trajectories == 4 and s.frames == 40 + 30 + 24 + 20
    assert s.skipped == []


@pytest.mark.parametrize("k", [8, 3])
def test_action_statistics_match_ground_truth(dataset, k):
    root, recs = dataset
    s = stats.compute_stats(root, k=k)
    truth = np.concatenate([expected_actions(r, k) for r in recs.values()])
    assert s.actions.count == len(truth) == sum(kw["n_frames"] - k for kw, _ in LAYOUT.values())
    np.testing.assert_allclose(s.actions.mean, truth.mean(0), atol=1e-9)
    np.testing.assert_allclose(s.actions.std, truth.std(0), atol=1e-9)
    np.testing.assert_allclose(s.actions.min, truth.min(0), atol=1e-9)
    np.testing.assert_allclose(s.actions.max, truth.max(0), atol=1e-9)


def test_cli_text_and_default_plot(dataset, capsys):
    root, _ = dataset
    plot = root / "stats.png"
    plot.unlink(missing_ok=True)
    assert run_cli("stats", str(root)) == 0
    out = capsys.readouterr().out
    total = next(line for line in out.splitlines() if line.startswith("total"))
    assert total.split() == ["total", "4", "114", f"{(90 / 30 + 24 / 30 + 20 / 15) / 3600:.3f}"]
    assert any(line.split()[:3] == ["Drawer", "Home1", "Env1"] and "val" in line for line in out.splitlines())
    assert "Dobb-E mean" in out and "7.295e-05" in out  # the original statistics beside ours
    data = plot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert 20_000 < len(data) < 5_000_000


def test_cli_json_custom_plot_and_no_plot(dataset, tmp_path, capsys):
    root, _ = dataset
    plot = tmp_path / "custom.png"
    assert run_cli("stats", str(root), "--k", "4", "--json", "--plot", str(plot)) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["k"] == 4 and report["frames"] == 114 and report["plot"] == str(plot)
    assert report["actions"]["count"] == 114 - 4 * 4
    assert report["actions"]["axes"] == list(stats.AXES)
    assert plot.read_bytes()[:4] == b"\x89PNG"
    (root / "stats.png").unlink(missing_ok=True)
    assert run_cli("stats", str(root), "--no-plot", "--json") == 0
    assert json.loads(capsys.readouterr().out)["plot"] is None
    assert not (root / "stats.png").exists()


def test_trajectories_shorter_than_k(dataset, tmp_path):
    s = stats.compute_stats(dataset[0], k=100)
    assert s.actions is None and len(s.action_samples) == 0
    assert "no 100-step actions" in stats.format_actions(s)
    assert stats.plot_stats(s, tmp_path / "empty.png").stat().st_size > 0


def test_empty_root_exits_1(tmp_path, capsys):
    assert run_cli("stats", str(tmp_path)) == 1
    assert "no completed trajectories" in capsys.readouterr().err
