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
RENDERED_GROUPS = np.array([1, 1, 1, 0, 0, 0], np.uint8)  # MuJoCo draws groups 0-2; the SG3 collision boxes are in 3
RZ90 = pose.make_transform(pose.rotation_about_z(90.0), np.zeros(3))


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
        # today's app writes landscape files with poses in N = S @ Rz(90), the camera link S turned
        np.testing.assert_allclose(md.camera_to_world(), res.camera_poses @ RZ90, atol=1e-5)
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
            dist = mujoco.mj_ray(m, d, c2w[:3, 3], ray / np.linalg.norm(ray), RENDERED_GROUPS, 1, -1, geom)
            if dist < 0:
                continue
            z = dist / np.linalg.norm(ray)  # z-depth: distance along the optical axis
            assert depth[v, u] == pytest.approx(z, abs=2e-3 + 2e-3 * z), (u, v)
            checked += 1
    assert checked > 50


def test_motion_appears_in_labels_as_p_m_pt_for_both_orientations(recorded, tmp_path):
    task, results = recorded
    poses = results["landscape"].camera_poses
    motion = pose.invert_transform(poses[0]) @ poses  # known motion M_i of the camera link S in the sim
    p = pose.P_PORTRAIT  # S is the old app's file frame: both app versions' labels are P_portrait M P_portrait.T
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


def _finger_mask(model: mujoco.MjModel, data: mujoco.MjData, camera: str, bodies: list[str],
                 size: tuple[int, int]) -> np.ndarray:  # fmt: skip
    """Pixels of ``camera``'s view where one of ``bodies``' geoms is the nearest surface."""
    geoms = np.flatnonzero(np.isin(model.geom_bodyid, [model.body(b).id for b in bodies]))
    with mujoco.Renderer(model, height=size[1], width=size[0]) as r:
        r.enable_segmentation_rendering()
        r.update_scene(data, camera=camera)
        seg = r.render()
    return (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(seg[..., 0], geoms)


def _in_camera(model: mujoco.MjModel, data: mujoco.MjData, camera: str, bodies: list[str]) -> np.ndarray:
    """(n, 4, 4) poses of ``bodies`` in ``camera``'s frame."""
    c2w = pose.invert_transform(camera_to_world(model, data, camera))
    return np.stack([c2w @ pose.make_transform(data.xmat[model.body(b).id].reshape(3, 3), data.xpos[model.body(b).id])
                     for b in bodies])  # fmt: skip


def test_stick_fingers_look_like_the_robots_from_the_camera():
    """The Stick's fingers are the SG3's: at the robot's wrist pose and the same gripper command they reach
    the robot's finger angle, sit where the robot's are relative to the iPhone camera, and cover the same
    pixels (IoU >= 0.9; the robot's gripper body hides a little more of the finger roots than the palm)."""
    from sim.robot_env import PREFIX, StretchEnv
    from sim.stick import gripper_command

    size = (320, 240)
    env = StretchEnv("drawer_open", seed=0, rgb_size=size, shadows=False, render=False)
    w = env.wrist_pose()
    stick = StickSim(env.task, w, rgb_size=size, render=False)
    robot_fingers = [PREFIX + "link_gripper_finger_left", PREFIX + "link_gripper_finger_right"]
    stick_fingers = ["finger_left", "finger_right"]
    ious = []
    for opening in (1.0, 0.5, 0.0):
        env.command({"gripper": gripper_command(opening)})
        stick.set_gripper(opening)
        for _ in range(20):
            stick.set_target(w)
            stick.step_frame()
        robot_q = env.joints().gripper
        assert [stick.data.joint(f).qpos[0] for f in stick_fingers] == pytest.approx([robot_q] * 2, abs=0.01)
        assert stick.gripper_opening() == pytest.approx(max(robot_q, 0.0) / 0.3, abs=0.03)
        np.testing.assert_allclose(
            _in_camera(stick.model, stick.data, "iphone", stick_fingers),
            _in_camera(env.model, env.data, PREFIX + "iphone", robot_fingers),
            atol=2e-3,
        )  # fmt: skip  (the Stick's weld and finger servos give a little)
        robot = _finger_mask(env.model, env.data, PREFIX + "iphone", robot_fingers, size)
        sim_stick = _finger_mask(stick.model, stick.data, "iphone", stick_fingers, size)
        assert robot.mean() > 0.01  # the fingers are in view
        ious.append((robot & sim_stick).sum() / (robot | sim_stick).sum())
    print("finger mask IoU (open, half, closed):", np.round(ious, 3))
    assert min(ious) >= 0.9, ious


def test_a_grasp_closes_the_sticks_fingers_as_far_as_the_robots():
    """The same block, the same camera pose, the fingers commanded closed: the Stick and the robot stop at
    the same finger angle (within 0.01 rad, ~4 mm at the pads), so a grasp in the demos looks like a grasp
    on the robot. Each squeezes hard enough to pull a drawer, and the pads barely sink into the block."""
    from robot_server.kinematics import StretchKinematics
    from sim.robot_env import StretchEnv
    from sim.stick import gripper_command

    task = tasks.make("pick_place", seed=0)
    start = task.stick_starts()[12]
    plan = task.expert(start, np.random.default_rng(0))
    stick = StickSim(task, start, render=False)
    frames = stick.frames(plan[:3], start)  # approach, reach the block, close the fingers
    for _ in frames:
        pass
    stick_q = [stick.data.joint(f"finger_{s}").qpos[0] for s in ("left", "right")]
    camera = stick.camera_pose()

    with StretchEnv(task, render=False) as env:
        kin, goal, joints = StretchKinematics(), pose.invert_transform(env.base_pose) @ camera, env.wrist
        for _ in range(10):  # the IK's trust region is a few cm per call
            solution = kin.ik(goal, joints)
            joints = solution.state
            if solution.converged:
                break
        assert solution.converged
        env.reset(joints=joints)
        env.command({"gripper": gripper_command(0.0)})
        robot_q = env.joints().gripper
    print("finger angle on the block: stick", np.round(stick_q, 4), "robot", round(robot_q, 4))
    assert 0.06 < robot_q < 0.11  # touching the 4 cm block (~0.11 rad) and squeezing it by a few mm at most
    assert stick_q == pytest.approx([robot_q] * 2, abs=0.01)
