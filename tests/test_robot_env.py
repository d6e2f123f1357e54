"""StretchEnv: placement that matches the demonstrations, deterministic resets to the evaluation
starts, synchronous joint commands, and observations from the wrist iPhone camera."""

from __future__ import annotations

import numpy as np
import pytest

from hardware import DOBBE_MOUNT
from sim import tasks
from sim.robot_env import EVAL_STARTS, PREFIX, StretchEnv
from stick_data import pose


@pytest.fixture(scope="module")
def env():
    with StretchEnv("drawer_open", seed=0, rgb_size=(160, 120)) as e:
        yield e


@pytest.mark.parametrize("name", tasks.names())
def test_evaluation_starts_face_the_fixture_like_the_demos(name):
    with StretchEnv(name, seed=1, render=False) as e:
        centre = pose.make_transform(np.eye(3), -e.task.start_distance * e.task.approach_direction)
        centre = centre @ e.task.grasp_pose()
        lateral_axis = e.base_pose[:3, 0]
        for i, (lateral, height) in enumerate(EVAL_STARTS):
            e.reset(i)
            w = e.wrist_pose()
            expected = centre[:3, 3] + lateral * lateral_axis + [0.0, 0.0, height]
            np.testing.assert_allclose(w[:3, 3], expected, atol=0.005)
            angle = np.linalg.norm(pose.matrix_to_rotvec(centre[:3, :3].T @ w[:3, :3]))
            assert np.degrees(angle) < 0.5
            assert not e.success()


def test_evaluation_starts_are_not_demo_starts():
    grid = {(round(u, 3), round(v, 3)) for u in np.linspace(-0.12, 0.12, 5) for v in np.linspace(-0.08, 0.08, 5)}
    assert len(set(EVAL_STARTS)) == 10 and not set(EVAL_STARTS) & grid


def test_camera_is_the_mount_on_the_wrist(env):
    env.reset(3)
    rel = pose.invert_transform(env.wrist_pose()) @ env.camera_pose()
    np.testing.assert_allclose(rel, DOBBE_MOUNT.transform(), atol=1e-6)


def test_commands_reach_their_targets_and_report_it(env):
    env.reset(0)
    start = env.joints()
    goal = {"lift": start.lift + 0.05, "arm": start.arm + 0.08, "wrist_yaw": 0.15, "base_x": start.base_x + 0.03}
    result = env.command(goal)
    assert result.reached and 0 < result.seconds < 3
    got = result.joints.as_dict()
    for k, v in goal.items():
        assert got[k] == pytest.approx(v, abs=0.005 if k in ("lift", "arm", "base_x") else 0.02), k
    closed = env.command({"gripper": 0.0})
    assert closed.reached and closed.joints.gripper < 0.02
    unreachable = env.command({"lift": 5.0}, timeout=0.5)  # beyond the mast: clamped, never reached
    assert not unreachable.reached and unreachable.seconds == pytest.approx(0.5, abs=0.05)
    assert unreachable.pending == ("lift",)  # named, as the real backend names them
    assert result.pending == () and closed.pending == ()


def test_observation_and_determinism(env):
    a = env.reset(5)
    b = env.reset(5)
    assert a.rgb.shape == (120, 160, 3) and a.depth.shape == (192, 256) and a.time == 0.0
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert np.isfinite(a.depth).all() and 0.05 < float(np.median(a.depth)) < 3.0
    np.testing.assert_allclose(a.camera_pose, env.camera_pose())
    assert a.joints == env.joints()
    assert PREFIX + "iphone" == env.camera.camera


def test_the_simulated_stretch_can_open_the_drawer_from_every_start():
    """Joint-space script: undo the start offset, reach in, grasp, pull back 20 cm, let go.
    Shows the robot model can do what the Stick demonstrated (grip holds, base and lift align)."""
    with StretchEnv("drawer_open", seed=0, render=False) as e:
        for i, (lateral, height) in enumerate(EVAL_STARTS):
            e.reset(i)
            j = e.joints()
            assert e.command({"base_x": j.base_x - lateral, "lift": j.lift - height}).reached
            assert e.command({"arm": j.arm + e.task.start_distance}).reached
            e.command({"gripper": -0.1})
            assert e.command({"arm": j.arm + e.task.start_distance - 0.2}).reached
            e.command({"gripper": 0.3})
            assert e.success(), f"start {i}: drawer opened {e.task.opening(e.model, e.data):.3f} m"
