"""robot_server on the MuJoCo Stretch: actions become the camera motions they name, demos replay open loop
(the paper's odometry check), and every safety rule holds: bad actions, unreachable goals, lost and stale
cameras, slow policies. The remote protocol, the stretch_body backend and the Record3D camera are in
test_robot_remote.py and test_robot_hardware.py."""

from __future__ import annotations

import json
import time
import zipfile

import numpy as np
import pytest

from hardware.stretch import StretchJointState
from robot_server.cameras.sim import SimCamera
from robot_server.episode_log import EpisodeRecorder
from robot_server.interfaces import CameraFrame, CameraLost
from robot_server.loop import ControlLoop, PolicyUnavailable
from robot_server.planner import MotionPlanner
from robot_server.robots.sim import SimRobot
from robot_server.safety import SafetyConfig, UnsafeAction, validate_action
from sim import tasks
from sim.robot_env import StretchEnv
from sim.stick import StickSim
from stick_data import pose
from stick_data.r3d import R3DReader

P = pose.axis_change_matrix(pose.ACTION_AXIS_CHANGE)  # the camera link is the portrait-file frame


class ScriptedPolicy:
    """Stands in for ``policy.load(...)``: replays given actions (optionally slowly, or failing)."""

    axis_change, gripper_threshold = "landscape", 0.5

    def __init__(self, *actions, delay: float = 0.0, unavailable: bool = False):
        self.actions, self.delay, self.unavailable, self.calls = list(actions), delay, unavailable, 0

    def act(self, rgb, depth=None):
        assert rgb.dtype == np.uint8 and rgb.ndim == 3 and depth.ndim == 2
        self.calls += 1
        time.sleep(self.delay)
        if self.unavailable:
            raise PolicyUnavailable("scripted outage")
        return self.actions[min(self.calls - 1, len(self.actions) - 1)]


def dataset_action(camera_motion: np.ndarray, gripper: float = 1.0) -> np.ndarray:
    """The action a policy would output for a camera motion: ``P @ A_cam @ P.T`` as [t, rotvec, g]."""
    a = pose.change_axes(camera_motion, P)
    return np.concatenate([a[:3, 3], pose.matrix_to_rotvec(a[:3, :3]), [gripper]])


def make_loop(env, kin, policy, safety: SafetyConfig | None = None, camera=None):
    planner = MotionPlanner(kin, policy.gripper_threshold, safety or SafetyConfig())
    return ControlLoop(SimRobot(env), camera or SimCamera(env), policy, planner, kin)


def within_limits(kin, joints) -> bool:
    x = np.array([joints.base_x, joints.lift, joints.arm, joints.wrist_yaw, joints.wrist_pitch, joints.wrist_roll])
    return bool(np.all(x >= kin.lower - 1e-3) and np.all(x <= kin.upper + 1e-3))


def test_an_action_moves_the_simulated_camera_by_the_motion_it_names(kin):
    """On the door task, whose starts keep every wrist joint off its limits (the drawer's horizontal handle
    puts the roll at the original's -90 degree limit, where half of the roll rotations are clipped)."""
    rng = np.random.default_rng(0)
    planner = MotionPlanner(kin, 0.5)
    env = StretchEnv("door_open", seed=0, render=False)
    robot = SimRobot(env)
    for trial in range(6):
        env.reset(trial)
        motion = pose.make_transform(pose.rotvec_to_matrix(rng.uniform(-1, 1, 3) * np.radians(4)),
                                     rng.uniform(-0.025, 0.025, 3))  # fmt: skip
        before = env.camera_pose()
        plan = planner.plan(dataset_action(motion), robot.joints())
        assert plan.executable and plan.clipped == (), plan.reason
        assert robot.command(plan.targets, timeout=5.0).reached
        moved = pose.invert_transform(before) @ env.camera_pose()
        assert np.linalg.norm(moved[:3, 3] - motion[:3, 3]) < 0.002
        angle = np.linalg.norm(pose.matrix_to_rotvec(motion[:3, :3].T @ moved[:3, :3]))
        assert np.degrees(angle) < 0.5


@pytest.mark.parametrize("task_name", ["drawer_open", "door_open"])
def test_demos_replay_open_loop_on_the_simulated_stretch(task_name, kin, tmp_path):
    """The paper's odometry check: the relative poses of recorded demos, executed k = 8 frames at a time
    through the planner (P.T conversion, IK), solve the task. The 5 cm clip is for learned policies; the
    scripted expert moves up to ~10 cm per 8 frames, so the replay allows 15 cm."""
    task = tasks.make(task_name, seed=0)
    planner = MotionPlanner(kin, 0.5, SafetyConfig(max_translation_m=0.15))
    rng = np.random.default_rng(1)
    starts = task.stick_starts()[::6]  # 5 of the 25 grid cells, spread over the grid
    solved = 0
    with StretchEnv(task, render=False) as robot_env:
        robot = SimRobot(robot_env)
        for n, start in enumerate(starts):
            stick = StickSim(task, start, rgb_size=(96, 72))
            demo = stick.play(task.expert(start, rng), start, out=tmp_path / f"{n}.r3d")
            stick.close()
            assert demo.success
            with R3DReader(tmp_path / f"{n}.r3d") as r:
                c2w = r.metadata.camera_to_world()
            gripper = np.asarray(json.loads(zipfile.ZipFile(tmp_path / f"{n}.r3d").read("metadata"))["gripper"])
            rel = pose.relative_poses(c2w, "landscape")  # what the converter stores
            link = pose.file_pose_to_camera_link(c2w[0], "landscape")  # the file frame N -> the camera link
            first = kin.ik(pose.invert_transform(robot_env.base_pose) @ link, robot_env.wrist)
            assert first.converged
            robot_env.reset(joints=first.state)
            for i in range(0, len(rel) - 8, 8):
                a = pose.invert_transform(rel[i]) @ rel[i + 8]
                action = np.concatenate([a[:3, 3], pose.matrix_to_rotvec(a[:3, :3]), [gripper[i + 8]]])
                plan = planner.plan(action, robot.joints())
                assert plan.executable, plan.reason
                robot.command(plan.targets, timeout=5.0)
            solved += robot_env.success()
    assert solved / len(starts) >= 0.8


# ---------------------------------------------------------------- safety


@pytest.mark.parametrize("bad", [[np.nan] * 7, [0.0] * 6, [1e9, 0, 0, 0, 0, 0, 1], "seven", [0, 0, 0, np.inf, 0, 0, 1]])
def test_malformed_actions_are_refused_and_the_robot_holds(env, kin, bad):
    with pytest.raises(UnsafeAction):
        validate_action(bad)
    env.reset(2)
    before = env.joints()
    loop = make_loop(env, kin, ScriptedPolicy(bad))
    result = loop.run_episode(2)
    assert result.end_reason == "rejected" and result.steps == 3
    assert all(not r.executed and r.reason.startswith("rejected") for r in result.records)
    after = env.joints().as_dict()
    for name, value in before.as_dict().items():
        assert after[name] == pytest.approx(value, abs=2e-3), name


def test_large_motions_are_clipped_in_translation_and_rotation(env, kin):
    env.reset(4)
    big = pose.make_transform(pose.rotvec_to_matrix([0.0, 0.6, 0.0]), [0.0, 0.0, -0.4])  # 40 cm, 34 deg
    safety = SafetyConfig(max_translation_m=0.05, max_rotation_deg=10.0)
    before = env.camera_pose()
    record = make_loop(env, kin, ScriptedPolicy(dataset_action(big)), safety).step(0)
    assert record.executed and {"translation", "rotation"} <= set(record.clipped)
    moved = pose.invert_transform(before) @ env.camera_pose()
    assert np.linalg.norm(moved[:3, 3]) == pytest.approx(0.05, abs=0.003)
    assert np.degrees(np.linalg.norm(pose.matrix_to_rotvec(moved[:3, :3]))) == pytest.approx(10.0, abs=0.5)
    np.testing.assert_allclose(moved[:3, 3] / 0.05, [0.0, 0.0, -1.0], atol=0.06)  # direction kept


def test_goals_stay_inside_the_workspace_box(env, kin):
    env.reset(0)
    z = kin.camera_pose(env.joints())[2, 3]
    safety = SafetyConfig(workspace_max=(1.4, 0.3, z + 0.01))  # a ceiling 1 cm above the camera
    up = pose.make_transform(np.eye(3), pose.invert_transform(kin.camera_pose(env.joints()))[:3, :3] @ [0, 0, 0.04])
    record = make_loop(env, kin, ScriptedPolicy(dataset_action(up)), safety).step(0)
    assert record.executed and "workspace" in record.clipped
    assert kin.camera_pose(env.joints())[2, 3] <= z + 0.01 + 0.002


def test_unreachable_goals_are_refused_without_moving(env, kin):
    env.reset(0)
    planner = MotionPlanner(kin, 0.5, SafetyConfig(max_translation_m=0.5))
    at_reach = StretchJointState(**{**env.joints().as_dict(), "arm": 0.52})  # fully extended
    reach = pose.make_transform(np.eye(3), [0.0, 0.0, -0.3])  # 30 cm further along the view axis
    plan = planner.plan(dataset_action(reach), at_reach)
    assert not plan.executable and plan.reason.startswith("unreachable") and plan.ik.position_error_m > 0.1
    before = env.joints()
    loop = make_loop(env, kin, ScriptedPolicy(dataset_action(reach)), SafetyConfig(max_translation_m=0.5))
    loop.planner = MotionPlanner(kin, 0.5, SafetyConfig(max_translation_m=0.5, max_ik_position_error_m=1e-4))
    record = loop.step(0)  # IK can follow only part of a 30 cm reach (its trust region): refused at this tolerance
    assert not record.executed and record.reason.startswith("unreachable")
    assert env.joints().arm == pytest.approx(before.arm, abs=1e-3) and within_limits(kin, env.joints())


def test_gripper_is_binarized_at_the_threshold(env, kin):
    env.reset(0)
    still = np.eye(4)
    for value, threshold, closed in ((0.3, 0.5, True), (0.7, 0.5, False), (0.7, 0.8, True)):
        plan = MotionPlanner(kin, threshold).plan(dataset_action(still, value), env.joints())
        assert plan.gripper_closed is closed
        assert plan.targets["gripper"] == (-0.1 if closed else 0.3)


def test_a_camera_that_stops_ends_the_episode_and_holds(env, kin):
    env.reset(1)
    forward = dataset_action(pose.make_transform(np.eye(3), [0.0, 0.0, -0.02]))
    loop = make_loop(env, kin, ScriptedPolicy(forward), camera=SimCamera(env, fail_after=2))
    result = loop.run_episode(1)
    assert result.end_reason == "camera_lost" and result.steps == 2
    before = env.joints()
    env.command({}, timeout=0.5)  # let physics run on: the held robot must not drift
    assert within_limits(kin, env.joints())
    assert env.joints().arm == pytest.approx(before.arm, abs=2e-3)


class StaleCamera:
    """Delivers frames stamped long ago, like a USB stream that froze on its last frame."""

    def __init__(self, env, age: float):
        self.inner, self.age = SimCamera(env), age

    def read(self, timeout: float) -> CameraFrame:
        f = self.inner.read(timeout)
        return CameraFrame(f.rgb, f.depth, time.monotonic() - self.age, f.intrinsics)

    def close(self) -> None:
        pass


def test_stale_frames_stop_the_robot(env, kin):
    env.reset(1)
    loop = make_loop(env, kin, ScriptedPolicy(dataset_action(np.eye(4))), camera=StaleCamera(env, age=2.0))
    result = loop.run_episode(1)
    assert result.end_reason == "stale_frame" and result.steps == 0
    with pytest.raises(CameraLost, match="stale"):
        loop.observe()


def test_a_slow_or_absent_policy_never_moves_the_robot(env, kin):
    env.reset(3)
    before = env.joints()
    forward = dataset_action(pose.make_transform(np.eye(3), [0.0, 0.0, -0.04]))
    slow = make_loop(env, kin, ScriptedPolicy(forward, delay=0.3), SafetyConfig(max_command_age_s=0.2))
    record = slow.step(0)
    assert not record.executed and record.reason.startswith("stale command")
    absent = make_loop(env, kin, ScriptedPolicy(forward, unavailable=True)).run_episode(3)
    assert absent.end_reason == "rejected" and all(r.reason.startswith("no action") for r in absent.records)
    assert env.joints().arm == pytest.approx(before.arm, abs=2e-3)


def test_max_steps_ends_the_episode(env, kin):
    env.reset(0)
    still = dataset_action(np.eye(4))
    result = make_loop(env, kin, ScriptedPolicy(still), SafetyConfig(max_steps=4)).run_episode(0, max_steps=10)
    assert result.end_reason == "max_steps" and result.steps == 4 and all(r.executed for r in result.records)


# ---------------------------------------------------------------- episode log


def test_episodes_are_logged_as_readable_recordings(env, kin, tmp_path):
    env.reset(5)
    forward = dataset_action(pose.make_transform(np.eye(3), [0.0, 0.0, -0.02]))
    recorder = EpisodeRecorder(tmp_path, "episode_000")
    result = make_loop(env, kin, ScriptedPolicy(forward), SafetyConfig(max_steps=3)).run_episode(5, recorder=recorder)
    log = json.loads(recorder.json_path.read_text())
    assert log["steps"][0]["reason"] == "ok" and len(log["steps"]) == result.steps == 3
    assert set(log["steps"][0]["seconds"]) == {"observe", "act", "plan", "command", "total_compute"}
    with R3DReader(recorder.r3d_path) as r:
        assert len(r) == 3 and r.read_rgb(0).shape == (120, 160, 3) and r.read_depth(0).shape == (192, 256)
        c2w = r.metadata.camera_to_world()
    steps = [np.linalg.norm(c2w[i + 1, :3, 3] - c2w[i, :3, 3]) for i in range(2)]
    np.testing.assert_allclose(steps, 0.02, atol=0.002)  # the logged poses are the executed motion


def test_an_error_mid_episode_holds_the_robot_and_leaves_no_partial_log(env, kin, tmp_path):
    class Broken(ScriptedPolicy):
        def act(self, rgb, depth=None):
            if self.calls == 1:
                raise RuntimeError("policy crashed")
            return super().act(rgb, depth)

    env.reset(0)
    recorder = EpisodeRecorder(tmp_path, "episode_000")
    loop = make_loop(env, kin, Broken(dataset_action(pose.make_transform(np.eye(3), [0.0, 0.0, -0.02]))))
    with pytest.raises(RuntimeError, match="policy crashed"):
        loop.run_episode(0, recorder=recorder)
    assert list(tmp_path.iterdir()) == []  # neither the .r3d nor a temporary file stays behind
