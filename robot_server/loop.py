"""The synchronous control loop of the paper: observe -> act -> plan (P.T conversion, safety, IK) ->
command -> wait until the move completes -> next.

Preprocessing happens inside ``policy.act`` (``policy.preprocess``, the training function). Any step
that cannot be executed safely holds the robot: a lost or stale camera ends the episode, a refused
action or an unavailable policy is skipped, and ``max_rejected_in_a_row`` of those end it too; a commanded
move that does not arrive holds the robot, and ``max_blocked_in_a_row`` of those in a row end the episode as
``blocked``, naming the joints that did not arrive.

A policy with a memory (``reset()``: a history of frames, the chunks it predicted) is reset at the start of
every episode. A policy that says how sure it is that the task is done (``progress`` after each ``act``, against
its ``done_threshold``) ends the episode as ``done`` when ``stop_on_done`` is set: the robot holds instead of
taking that step's action. The real robot has no success check, so that is how its episodes end by themselves.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .episode_log import EpisodeRecorder
from .interfaces import Camera, CameraFrame, CameraLost, Robot, RobotStopped, StretchJointState
from .kinematics import StretchKinematics
from .planner import MotionPlanner, StepPlan


class PolicyUnavailable(RuntimeError):
    """A (remote) policy gave no valid action in time; the robot holds."""


class ActingPolicy(Protocol):
    """What the loop needs of a policy: ``policy.load(...)`` and ``remote.RemotePolicy`` both fit."""

    axis_change: str
    gripper_threshold: float

    def act(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray: ...


@dataclass
class StepRecord:
    index: int
    reason: str  # "ok" or why nothing moved
    action: list[float] | None
    clipped: tuple[str, ...]
    gripper_closed: bool
    targets: dict[str, float] | None
    joints_before: dict[str, float]
    joints_after: dict[str, float]
    reached: bool | None  # None when nothing was commanded
    seconds: dict[str, float]  # observe, act, plan, command (the move itself), total_compute
    pending: tuple[str, ...] = ()  # the joints that had not arrived when the move's wait ended
    camera_goal: list[list[float]] | None = None  # 4x4 planned camera link pose, root frame (None: no plan)
    progress: float | None = None  # the policy's done probability for this step's frame (None: it has no such head)

    @property
    def executed(self) -> bool:
        return self.targets is not None


@dataclass
class EpisodeResult:
    start: int
    success: bool
    steps: int
    # success | done | max_steps | camera_lost | stale_frame | robot_stopped | rejected | blocked | stopped
    end_reason: str
    seconds: float  # wall clock
    records: list[StepRecord] = field(default_factory=list)
    camera_path: list[list[float]] = field(default_factory=list)  # camera positions, root frame
    message: str = ""  # what ended the episode, in words (a lost camera, the run-stop)
    success_seen_at: int | None = None  # watching without ending on it: the first step the success check held
    tries: list[dict] = field(default_factory=list)  # with retries: every attempt's summary, this one last

    def summary(self) -> dict:
        compute = [r.seconds["total_compute"] for r in self.records]
        return {
            "start": self.start, "success": self.success, "steps": self.steps, "end_reason": self.end_reason,
            "message": self.message, "seconds": round(self.seconds, 3), "executed": sum(r.executed for r in self.records),
            "median_compute_ms": round(1000 * float(np.median(compute)), 2) if compute else None,
            "success_seen_at": self.success_seen_at, "tries": len(self.tries) or 1,
            "attempts": [t["end_reason"] for t in self.tries] or [self.end_reason],
        }  # fmt: skip


def blocked_message(record: StepRecord, moves: int) -> str:
    joints = ", ".join(record.pending) or "a joint"
    return (
        f"{joints} did not arrive on {moves} commanded moves in a row (pressing against something, or "
        "held back): the robot holds"
    )


def done_threshold(policy: ActingPolicy) -> float | None:
    """The probability at which the policy calls its task done; None when it has no done head."""
    threshold = getattr(policy, "done_threshold", None)
    return None if threshold is None else float(threshold)


class ControlLoop:
    def __init__(self, robot: Robot, camera: Camera, policy: ActingPolicy, planner: MotionPlanner,
                 kinematics: StretchKinematics, clock: Callable[[], float] = time.monotonic,
                 stop_on_done: bool = False):  # fmt: skip
        self.robot, self.camera, self.policy, self.planner = robot, camera, policy, planner
        self.kinematics = kinematics
        self.safety = planner.safety
        self.clock = clock
        if stop_on_done and done_threshold(policy) is None:
            raise ValueError("stop_on_done: this policy has no done head (train one with method=chunk)")
        self.stop_on_done = stop_on_done

    def _is_done(self, progress: float | None) -> bool:
        return self.stop_on_done and progress is not None and progress >= done_threshold(self.policy)

    def observe(self) -> CameraFrame:
        """The next frame, or ``CameraLost`` when none comes in time or it is older than the deadline."""
        frame = self.camera.read(timeout=self.safety.max_frame_age_s)
        age = self.clock() - frame.timestamp
        if age > self.safety.max_frame_age_s:
            raise CameraLost(f"stale frame: {age:.2f} s old (limit {self.safety.max_frame_age_s} s)")
        return frame

    def step(self, index: int, recorder: EpisodeRecorder | None = None) -> StepRecord:
        """One cycle. Raises ``CameraLost`` (after holding the robot) when there is no fresh frame."""
        t0 = self.clock()
        try:
            frame = self.observe()
        except CameraLost:
            self.robot.hold()
            raise
        joints = self.robot.joints()
        if recorder is not None:
            recorder.add_frame(frame.rgb, frame.depth, frame.timestamp, self.kinematics.camera_pose(joints), joints,
                               frame.intrinsics)  # fmt: skip
        t1 = self.clock()
        try:
            action = self.policy.act(frame.rgb, frame.depth)
            plan_error = None
        except PolicyUnavailable as e:
            action, plan_error = None, f"no action: {e}"
        progress = getattr(self.policy, "progress", None) if plan_error is None else None
        if self._is_done(progress):
            plan_error = "done"
        t2 = self.clock()
        plan = self.planner.plan(action, joints) if plan_error is None else StepPlan(None, None, plan_error)
        if plan.executable and self.clock() - frame.timestamp > self.safety.max_command_age_s:
            plan = StepPlan(plan.action, None, f"stale command: {self.clock() - frame.timestamp:.2f} s after its "
                            f"frame (limit {self.safety.max_command_age_s} s)")  # fmt: skip
        t3 = self.clock()
        reached, pending = None, ()
        if plan.executable:
            move = self.robot.command(plan.targets, timeout=self.safety.move_timeout_s)
            reached, pending = move.reached, move.pending
            if not move.reached:
                self.robot.hold()
            after = move.joints
        else:
            self.robot.hold()
            after = self.robot.joints()
        t4 = self.clock()
        seconds = {"observe": t1 - t0, "act": t2 - t1, "plan": t3 - t2, "command": t4 - t3, "total_compute": t3 - t0}
        record = StepRecord(index, plan.reason, None if plan.action is None else plan.action.tolist(), plan.clipped,
                            plan.gripper_closed, plan.targets, joints.as_dict(), after.as_dict(), reached,
                            seconds, tuple(pending), None if plan.camera_goal is None else plan.camera_goal.tolist(),
                            None if progress is None else float(progress))  # fmt: skip
        if recorder is not None:
            recorder.add_step(record.__dict__)
        return record

    def run_episode(self, start: int, success: Callable[[], bool] | None = None, max_steps: int | None = None,
                    recorder: EpisodeRecorder | None = None, should_stop: Callable[[], bool] = lambda: False,
                    end_on_success: bool = True) -> EpisodeResult:  # fmt: skip
        """Steps from wherever the robot is (the caller moved it to ``start``) until success, the policy's
        ``done``, the step limit, a lost camera, a robot that stops (``RobotStopped``: its run-stop), too many
        refused steps, or ``should_stop()``. ``end_on_success=False`` watches ``success`` without ending on it
        (``success_seen_at``): how the done head is measured against the simulator's check."""
        limit = min(max_steps or self.safety.max_steps, self.safety.max_steps)
        t0 = time.perf_counter()
        result = EpisodeResult(start, False, 0, "max_steps", 0.0)
        rejected, blocked = 0, 0
        reset = getattr(self.policy, "reset", None)
        if reset is not None:
            reset()  # a history or a chunk from the last episode says nothing about this one
        try:
            try:
                result.camera_path.append(self.kinematics.camera_pose(self.robot.joints())[:3, 3].tolist())
            except RobotStopped as e:
                self.robot.hold()
                result.end_reason, result.message, limit = "robot_stopped", str(e), 0
            for i in range(limit):
                if should_stop():
                    result.end_reason = "stopped"
                    break
                try:
                    record = self.step(i, recorder)
                except CameraLost as e:
                    result.end_reason = "stale_frame" if "stale" in str(e) else "camera_lost"
                    result.message = str(e)
                    break
                except RobotStopped as e:  # the robot refuses to go on: hold, and say why
                    self.robot.hold()
                    result.end_reason, result.message = "robot_stopped", str(e)
                    break
                result.records.append(record)
                result.steps = i + 1
                after = StretchJointState(**record.joints_after)  # as read at the end of the step
                result.camera_path.append(self.kinematics.camera_pose(after)[:3, 3].tolist())
                if record.reason == "done":
                    result.end_reason = "done"
                    break
                rejected = 0 if record.executed else rejected + 1
                blocked = blocked + 1 if record.reached is False else 0
                if success is not None and success():
                    if end_on_success:
                        result.success, result.end_reason = True, "success"
                        break
                    if result.success_seen_at is None:
                        result.success_seen_at = i
                if rejected >= self.safety.max_rejected_in_a_row:
                    result.end_reason = "rejected"
                    self.robot.hold()
                    break
                if blocked >= self.safety.max_blocked_in_a_row:
                    self.robot.hold()
                    result.end_reason, result.message = "blocked", blocked_message(record, blocked)
                    break
        except BaseException:  # an error (or Ctrl-C) mid-episode: stop the robot, drop the half-written log
            self.robot.hold()
            if recorder is not None:
                recorder.abort()
            raise
        finally:
            result.seconds = time.perf_counter() - t0
        if recorder is not None:
            recorder.close(result.summary())
        return result
