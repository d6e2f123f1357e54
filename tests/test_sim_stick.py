"""The simulated Stick: expert success rates, recordings that read back exactly, depth that
matches the scene geometry, and frame conventions that close the loop through the converter."""

from __future__ import annotations

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from hardware import IPHONE_HFOV_DEG
from sim import tasks
from sim.render import camera_to_world
from sim.stick import StickSim
from stick_data import pose
from stick_data.convert import ConvertOptions, convert_batch
from stick_data.r3d import R3DReader
from stick_data.trajectory import Trajectory

SMALL = (160, 120)  # rendering cost grows with pixels; conventions do not depend on size


@pytest.mark.parametrize("name", tasks.names())
def test_scripted_expert_succeeds_on_the_grid(name):
    """>= 95 % of the 25 grid starts (physics only, no rendering)."""
    task = tasks.make(name, seed=0)
    starts = task.stick_starts((5, 5))
    successes = 0
    for i, start in enumerate(starts):
        stick = StickSim(task, start, render=False)
        successes += stick.play(task.expert(start, np.random.default_rng(i)), start).success
    assert successes / len(starts) >= 0.95, f"{name}: {successes}/25"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    task = tasks.make("drawer_open", seed=3)
    start = task.stick_starts()[7]
    out = tmp_path_factory.mktemp("sim")
    results = {}
    for orientation in ("landscape", "portrait"):
        stick = StickSim(task, start, rgb_size=SMALL)
        results[orientation] = stick.play(task.expert(start, np.random.default_rng(0)), start,
                                          out=out / f"{orientation}.r3d", orientation=orientation)  # fmt: skip
        stick.close()
    return task, results


def test_recording_reads_back_with_the_simulated_camera_poses(recorded):
    _, results = recorded
    res = results["landscape"]
    assert res.success and res.path is not None
    with R3DReader(res.path) as r:
        md = r.metadata
        assert len(r) == res.frames and md.orientation == "landscape"
        assert (md.width, md.height, md.depth_width, md.depth_height) == (*SMALL, 256, 192)
        np.testing.assert_allclose(md.camera_to_world(), res.camera_poses, atol=1e-5)
        assert md.fps == 30.0 and md.timestamps[1] == pytest.approx(1 / 30)
        assert md.gripper[0] == pytest.approx(1.0, abs=1e-3) and md.gripper.min() < 0.2  # it closed
        f = 0.5 * SMALL[0] / np.tan(np.deg2rad(IPHONE_HFOV_DEG) / 2)  # 67 degrees across the long side
        np.testing.assert_allclose(md.intrinsics, [[f, 0, 79.5], [0, f, 59.5], [0, 0, 1]], rtol=1e-5)
        assert r.read_depth(0).shape == (192, 256) and r.read_confidence(0).max() == 2


def test_depth_matches_ray_casting_through_the_intrinsics():
    """Depth at pixel (u, v) is the z-distance of the first surface along the ray that K
    gives for that pixel (checked by MuJoCo ray casting from the camera)."""
    task = tasks.make("drawer_open", seed=1)
    start = task.stick_starts()[12]
    stick = StickSim(task, start, rgb_size=(256, 192))
    m, d = stick.model, stick.data
    _, depth = stick.camera.render(d)
    stick.close()
    from sim.render import intrinsics

    k = intrinsics(m, "iphone", 256, 192)
    c2w = camera_to_world(m, d, "iphone")
    checked = 0
    for v in range(8, 192, 23):
        for u in range(8, 256, 31):
            ray_cam = np.array([(u - k[0, 2]) / k[0, 0], -(v - k[1, 2]) / k[1, 1], -1.0])  # camera looks along -z
            ray = c2w[:3, :3] @ ray_cam
            geom = np.zeros(1, np.int32)
            dist = mujoco.mj_ray(m, d, c2w[:3, 3], ray / np.linalg.norm(ray), None, 1, -1, geom)
            if dist < 0:
                continue
            z = dist / np.linalg.norm(ray)  # z-depth: distance along the optical axis
            assert depth[v, u] == pytest.approx(z, abs=2e-3 + 2e-3 * z), (u, v)
            checked += 1
    assert checked > 50


def test_motion_appears_in_labels_as_p_m_pt_for_both_orientations(recorded, tmp_path):
    task, results = recorded
    poses = results["landscape"].camera_poses
    motion = pose.invert_transform(poses[0]) @ poses  # known camera motion M_i in the sim
    p = pose.P_LANDSCAPE
    expected = np.stack([pose.change_axes(mi, p) for mi in motion])
    paths = [results[o].path for o in ("landscape", "portrait")]
    converted = convert_batch(paths, ConvertOptions(out=tmp_path, task="T", home="H", env="E",
                                                    gripper_from_metadata=True), workers=1, progress=False)  # fmt: skip
    for res in converted:
        assert res.status == "converted" and res.warnings == [], res
        rel, _ = Trajectory(res.output).labels()
        np.testing.assert_allclose(rel, expected, atol=1e-4)


def test_cli_lists_tasks_and_records_convertible_demos(tmp_path):
    run = lambda *a: subprocess.run([sys.executable, "-m", "sim.cli", *a], capture_output=True, text=True)  # noqa: E731
    listed = run("tasks")
    assert listed.returncode == 0 and listed.stdout.split() == tasks.names()
    rec = run("record", "--task", "drawer_open", "--n", "2", "--out", str(tmp_path / "rec"), "--size", "160x120",
              "--no-shadows", "--depth-faults", "--quiet", "--workers", "1")  # fmt: skip
    assert rec.returncode == 0 and "2/2 demos of drawer_open recorded" in rec.stdout
    files = sorted((tmp_path / "rec").glob("*.r3d"))
    assert [f.name for f in files] == ["drawer_open_000.r3d", "drawer_open_001.r3d"]
    conv = subprocess.run([sys.executable, "-m", "stick_data", "convert", str(tmp_path / "rec"), "--out",
                           str(tmp_path / "ds"), "--task", "Drawer_Opening", "--home", "Sim", "--env", "Env1",
                           "--gripper-from-metadata", "--quiet", "--json"], capture_output=True, text=True)  # fmt: skip
    assert conv.returncode == 0
    assert all(json.loads(line)["warnings"] == [] for line in conv.stdout.splitlines())
    strip = run("strip", str(files[0]), "--out", str(tmp_path / "strip.png"), "--frames", "4")
    assert strip.returncode == 0 and (tmp_path / "strip.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = run("record", "--task", "nope", "--out", str(tmp_path / "x"))
    assert bad.returncode == 2 and "drawer_open" in bad.stderr


def test_every_task_records_a_demo_that_converts_without_warnings(tmp_path):
    from sim.cli import RecordJob, record

    jobs = [RecordJob(name, 4, 0, (5, 5), tmp_path / "rec", SMALL, "landscape", False, False) for name in tasks.names()]
    results = record(jobs, workers=2, progress=False)
    assert all(r.success for r in results), [(j.task, r.success) for j, r in zip(jobs, results, strict=True)]
    converted = convert_batch(sorted((tmp_path / "rec").glob("*.r3d")),
                              ConvertOptions(out=tmp_path / "ds", task="T", home="H", env="E", gripper_from_metadata=True),
                              workers=2, progress=False)  # fmt: skip
    assert [r.status for r in converted] == ["converted"] * len(jobs)
    assert all(r.warnings == [] for r in converted)
