"""The robot server with a policy that remembers and knows when it is done: its memory is reset per episode, its
done head ends an episode (the robot holds instead of taking that step), the simulator's check is then judged at
the end, and an attempt that ends without done is tried again from its start with the scene left as it was."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robot_server.cameras.sim import SimCamera
from robot_server.loop import ControlLoop
from robot_server.planner import MotionPlanner
from robot_server.robots.sim import SimRobot
from robot_server.runner import assemble_session, run_one, stop_on_done, summarize
from robot_server.safety import SafetyConfig
from stick_data import pose

P = pose.axis_change_matrix(pose.ACTION_AXIS_CHANGE)


def forward(metres: float = 0.02) -> np.ndarray:
    """The action that moves the camera ``metres`` along its optical axis (toward the fixture)."""
    a = pose.change_axes(pose.make_transform(np.eye(3), [0.0, 0.0, -metres]), P)
    return np.concatenate([a[:3, 3], pose.matrix_to_rotvec(a[:3, :3]), [1.0]])


class RememberingPolicy:
    """Counts its steps since ``reset`` and reports a done probability from a script (by step since reset)."""

    axis_change, gripper_threshold = "landscape", 0.5

    def __init__(self, progress=(), done_threshold: float | None = 0.8, action=None):
        self.script, self.done_threshold = list(progress), done_threshold
        self.action = forward() if action is None else action
        self.steps, self.resets, self.progress = 0, 0, None

    def reset(self):
        self.steps, self.resets = 0, self.resets + 1

    def act(self, rgb, depth=None):
        self.progress = self.script[min(self.steps, len(self.script) - 1)] if self.script else None
        self.steps += 1
        return self.action


def session_for(env, kin, policy, judge=True, **cfg):
    robot = SimRobot(env)
    return assemble_session({"task": "drawer_open", "record": "log_dir" in cfg, **cfg}, policy, robot, SimCamera(env),
                            robot.success if judge else None, kin)  # fmt: skip


def test_a_policy_with_memory_is_reset_at_every_episode(env, kin):
    policy = RememberingPolicy()
    planner = MotionPlanner(kin, 0.5, SafetyConfig(max_steps=3))
    loop = ControlLoop(SimRobot(env), SimCamera(env), policy, planner, kin)
    for start in (0, 1):
        env.reset(start)
        loop.run_episode(start)
        assert policy.steps == 3  # counted from this episode's reset, not the last one's
    assert policy.resets == 2


def test_done_ends_the_episode_and_the_robot_holds_instead_of_stepping(env, kin):
    policy = RememberingPolicy(progress=[0.1, 0.3, 0.9])
    planner = MotionPlanner(kin, 0.5, SafetyConfig(max_steps=10))
    loop = ControlLoop(SimRobot(env), SimCamera(env), policy, planner, kin, stop_on_done=True)
    env.reset(2)
    result = loop.run_episode(2)
    assert result.end_reason == "done" and result.steps == 3
    moved, held = result.records[1], result.records[2]
    assert moved.executed and moved.progress == pytest.approx(0.3)
    assert not held.executed and held.reason == "done" and held.progress == pytest.approx(0.9)
    assert held.joints_after["arm"] == pytest.approx(held.joints_before["arm"], abs=2e-3)


def test_a_policy_without_a_done_head_cannot_be_asked_to_stop_on_done(env, kin):
    planner = MotionPlanner(kin, 0.5)
    with pytest.raises(ValueError, match="no done head"):
        ControlLoop(SimRobot(env), SimCamera(env), RememberingPolicy(done_threshold=None), planner, kin,
                    stop_on_done=True)  # fmt: skip
    with pytest.raises(ValueError, match="no done head"):
        stop_on_done({"done": True}, RememberingPolicy(done_threshold=None), judge=None)


def test_done_is_on_by_default_only_where_nothing_else_ends_an_episode():
    head, no_head = RememberingPolicy(), RememberingPolicy(done_threshold=None)
    assert stop_on_done({}, head, judge=None)  # the real robot: no success check
    assert not stop_on_done({}, head, judge=lambda: False)  # the simulator's check ends episodes
    assert stop_on_done({"done": True}, head, judge=lambda: False)  # measuring the head in simulation
    assert not stop_on_done({}, no_head, judge=None)
    assert not stop_on_done({"done": False}, head, judge=None)


def test_in_done_mode_the_check_is_watched_and_judged_at_the_end(env, kin, monkeypatch):
    """The simulator's check does not end a done-mode episode: its first success is noted, and the episode's
    success is the check when done ended it."""
    policy = RememberingPolicy(progress=[0.0, 0.0, 0.0, 0.95])
    session = session_for(env, kin, policy, done=True, safety={"max_steps": 8})
    checks = iter([False, True, True, True, True])
    monkeypatch.setattr(session, "judge", lambda: next(checks))
    result = run_one(session, 0, 0)
    assert result.end_reason == "done" and result.steps == 4
    assert result.success_seen_at == 1  # the check held from the second step on
    assert result.success  # judged when done ended it


def test_retries_go_back_to_the_start_without_resetting_the_scene(env, kin, tmp_path):
    """Three attempts that run out of steps: each after the first begins where the first began (gripper open,
    every joint back), each is logged on its own, and the fixture is not put back."""
    policy = RememberingPolicy(progress=[0.0])
    session = session_for(env, kin, policy, done=True, retries=2, safety={"max_steps": 3}, log_dir=str(tmp_path))
    starts = []
    original = session.loop.run_episode

    def run_episode(*args, **kwargs):
        starts.append(env.joints().as_dict())
        return original(*args, **kwargs)

    session.loop.run_episode = run_episode
    resets = []
    original_reset = env.reset
    env.reset = lambda i: (resets.append(i), original_reset(i))[1]
    result = run_one(session, 4, 0)
    env.reset = original_reset
    assert resets == [4]  # one start: the retries only move the robot
    assert len(result.tries) == 3 and [t["end_reason"] for t in result.tries] == ["max_steps"] * 3
    assert result.summary()["tries"] == 3 and policy.resets == 3
    for later in starts[1:]:
        for joint in ("lift", "arm", "base_x"):
            assert later[joint] == pytest.approx(starts[0][joint], abs=5e-3), joint
    logs = sorted(p.name for p in tmp_path.glob("episode_000*.json"))
    assert logs == ["episode_000.json", "episode_000_try2.json", "episode_000_try3.json"]
    assert json.loads((tmp_path / "episode_000_try3.json").read_text())["end_reason"] == "max_steps"
    assert summarize("drawer_open", "sim", [result], tmp_path)["tries"] == [3]


def test_an_attempt_that_ends_on_done_is_not_tried_again(env, kin):
    policy = RememberingPolicy(progress=[0.0, 0.99])
    session = session_for(env, kin, policy, done=True, retries=3, safety={"max_steps": 5})
    result = run_one(session, 1, 0)
    assert result.end_reason == "done" and result.tries == [] and result.summary()["tries"] == 1
