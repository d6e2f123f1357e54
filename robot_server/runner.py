"""``robot-server run``: build robot, camera, policy and loop from the config, run the episodes (scripted,
or from the keyboard), and end with one JSON line on stdout.

Scripted: ``episodes`` episodes, episode j from start ``first_start + j`` (modulo the robot's number of
starts: the simulator's 10 evaluation starts, the real robot's configured ones); success from
the sim's predicate, or asked of the operator on the real robot. Interactive (``interactive=true``):
commands ``home``, ``start [I]``, ``step``, ``run [N]``, ``move X Y Z`` (one camera translation in the label
frame, metres, through the planner and its limits, no policy: the operator's direction check), ``stop``
(ends a ``run`` between steps), ``status``, ``quit``, read on a thread so ``stop`` works while the robot runs.
"""

from __future__ import annotations

import json
import queue
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from stick_data.atomic import write_bytes_atomic

from .episode_log import EpisodeRecorder
from .interfaces import Camera, CameraLost, Robot, RobotStopped
from .kinematics import VARIABLES, StretchKinematics
from .loop import ActingPolicy, ControlLoop, EpisodeResult, done_threshold
from .planner import MotionPlanner
from .registry import make_camera, make_robot, refuse_unknown_keys
from .safety import SafetyConfig


@dataclass
class Session:
    robot: Robot
    camera: Camera
    policy: ActingPolicy
    loop: ControlLoop
    judge: Callable[[], bool] | None  # live success check (sim); None: ask the operator after the episode
    log_dir: Path | None
    task: str
    view: str | None = None  # "rerun": every episode to a Rerun viewer, or an .rrd beside its log
    done: bool = False  # episodes end when the policy calls its task done (its done head); success is judged after
    retries: int = 0  # an attempt that ends without done or success (RETRY_ON) is tried again from its start

    def close(self) -> None:
        for part in (self.camera, self.robot, self.policy):
            close = getattr(part, "close", None)
            if close is not None:
                close()


REMOTE_KEYS = ("host", "port", "timeout_s", "connect_timeout_s")


def build_policy(cfg: dict) -> ActingPolicy:
    remote = dict(cfg.get("remote") or {})
    refuse_unknown_keys(remote, REMOTE_KEYS, "remote")
    if remote.get("host"):
        from .remote import RemotePolicy

        return RemotePolicy(remote["host"], int(remote.get("port", 5555)), timeout_s=float(remote.get("timeout_s", 1)),
                            connect_timeout_s=float(remote.get("connect_timeout_s", 5.0)))  # fmt: skip
    if not cfg.get("policy"):
        raise ValueError("policy=CKPT (a policy-train checkpoint) or remote.host=HOST is required")
    import torch

    import policy

    torch.set_num_threads(int(cfg.get("threads", 2)))
    # auto: ONNX Runtime, the fastest CPU path for BC networks (actions within 1e-4 of torch's), when it applies
    return policy.load(cfg["policy"], device=cfg.get("device", "cpu"), backend=cfg.get("policy_backend", "auto"))


def build_robot_and_camera(cfg: dict) -> tuple[Robot, Camera, Callable[[], bool] | None]:
    """The ``robot=`` and ``camera=`` types of the config, from ``registry``; the robot is closed again
    when its camera cannot be opened."""
    setup = make_robot(cfg)
    try:
        camera = make_camera(cfg, setup)
    except BaseException:
        setup.robot.close()
        raise
    return setup.robot, camera, setup.judge


SIM_ROBOT_MODEL = "stretch3"  # sim.stretch is built from Hello Robot's SE3 URDF


def robot_model(cfg: dict) -> str:
    """``robot_model`` (``stretch3`` | ``stretch2``): which URDF and printed mount variant the IK uses."""
    from hardware.design import DEFAULT_ROBOT, mount_design

    model = str(cfg.get("robot_model") or DEFAULT_ROBOT)
    mount_design(model)  # raises on an unknown model
    if str(cfg.get("robot", "sim")) == "sim" and model != SIM_ROBOT_MODEL:
        raise ValueError(f"robot_model={model}: the simulated Stretch is a Stretch 3 (robot_model={SIM_ROBOT_MODEL})")
    return model


def build_kinematics(cfg: dict) -> StretchKinematics:
    """IK on the URDF of ``robot_model`` with the phone where ``mount`` (a ``robot-server calibrate-mount``
    mount.json) measured it, else at that model's printed mount (``hardware.MOUNTS``)."""
    from hardware import IPhoneMount
    from hardware.stretch.urdf import build_urdf

    model = robot_model(cfg)
    mount = IPhoneMount.load(cfg["mount"]) if cfg.get("mount") else None
    return StretchKinematics(urdf=build_urdf(mount, model))


def assemble_session(cfg: dict, acting: ActingPolicy, robot: Robot, camera: Camera, judge: Callable[[], bool] | None,
                     kinematics: StretchKinematics | None = None) -> Session:  # fmt: skip
    """The loop, planner and safety around a policy, a robot and its camera, as the config sets them."""
    kinematics = kinematics if kinematics is not None else build_kinematics(cfg)
    threshold = cfg.get("gripper_threshold")
    threshold = acting.gripper_threshold if threshold is None else float(threshold)
    planner = MotionPlanner(kinematics, threshold, SafetyConfig.from_dict(cfg.get("safety")))
    done = stop_on_done(cfg, acting, judge)
    loop = ControlLoop(robot, camera, acting, planner, kinematics, stop_on_done=done)
    log_dir = Path(cfg["log_dir"]) if cfg.get("record", True) and cfg.get("log_dir") else None
    view = cfg.get("view")
    if view not in VIEWS:
        raise ValueError(f"view must be one of {[v for v in VIEWS if v]} or null, got {view!r}")
    if view == "rerun" and log_dir is None:
        from .viewer import viewer_listening

        if not viewer_listening():
            raise ValueError("view=rerun: no Rerun viewer is running here and nothing is recorded (record=false or "
                             "no log_dir), so there is nowhere to put the episodes: start `rerun` or set log_dir")  # fmt: skip
    retries = int(cfg.get("retries") or 0)
    if retries < 0:
        raise ValueError(f"retries must be >= 0, got {retries}")
    return Session(robot, camera, acting, loop, judge, log_dir, str(cfg.get("task", "task")), view, done, retries)


VIEWS = (None, "rerun")


def stop_on_done(cfg: dict, acting: ActingPolicy, judge: Callable[[], bool] | None) -> bool:
    """``done``: true, false, or null (the default): on where nothing else can tell that the task is done (a robot
    without a success check, i.e. the real one) and the policy has a done head; off in simulation, whose check
    ends the episodes unless ``done=true`` asks to measure the head instead."""
    setting = cfg.get("done")
    has_head = done_threshold(acting) is not None
    if setting is None:
        return has_head and judge is None
    if bool(setting) and not has_head:
        raise ValueError("done=true: this policy has no done head (policy-train method=chunk trains one)")
    return bool(setting)


def episode_recorder(session: Session, number: int, try_number: int = 1):
    """The episode log (``log_dir``) and, with ``view=rerun``, the Rerun view, fed as one; None: neither."""
    from .viewer import Recorders, RerunEpisode

    name = f"episode_{number:03d}" + (f"_try{try_number}" if try_number > 1 else "")
    log = EpisodeRecorder(session.log_dir, name) if session.log_dir else None
    view = RerunEpisode(session.log_dir, name) if session.view == "rerun" else None
    return None if log is None and view is None else Recorders(log, view)


def build_session(cfg: dict) -> Session:
    kinematics = build_kinematics(cfg)  # first: a bad mount file fails before the robot is opened
    acting = build_policy(cfg)
    robot, camera, judge = build_robot_and_camera(cfg)
    return assemble_session(cfg, acting, robot, camera, judge, kinematics)


def run_one(session: Session, start: int, number: int, ask: Callable[[str], str] = input,
            should_stop: Callable[[], bool] = lambda: False, go_to_start: bool = True,
            max_steps: int | None = None) -> EpisodeResult:  # fmt: skip
    """One episode from ``start``: up to ``1 + session.retries`` attempts, each logged on its own; the last one's
    result, judged, with every attempt's summary in ``tries``."""
    if go_to_start:
        refused = go_to_start_pose(session, start)
        if refused is not None:
            return refused
    origin = session.robot.joints().as_dict() if session.retries else None  # where every attempt begins
    result = attempt(session, start, number, 1, should_stop, max_steps)
    tries = [result.summary()]
    while result.end_reason in RETRY_ON and len(tries) <= session.retries and not should_stop():
        if not back_to_start(session, origin):
            print(f"robot-server: episode {number}: the robot did not get back to start {start}; no more tries",
                  file=sys.stderr, flush=True)  # fmt: skip
            break
        result = attempt(session, start, number, len(tries) + 1, should_stop, max_steps)
        tries.append(result.summary())
    result = judged(session, result, number, ask)
    if len(tries) > 1:
        tries[-1] = {**result.summary(), "tries": 1, "attempts": [result.end_reason]}
        result.tries = tries
    return result


# Attempts that ended without the task done or succeeded, with the robot able to go on: worth another try.
RETRY_ON = ("max_steps", "blocked", "rejected")


def back_to_start(session: Session, origin: dict[str, float]) -> bool:
    """Open the gripper (let go of a handle), then move every joint back to ``origin``; the scene stays as the
    last attempt left it, as it would in a home. Whether the robot arrived."""
    from hardware.stretch import GRIPPER_OPEN

    timeout = session.loop.safety.move_timeout_s
    session.robot.command({"gripper": GRIPPER_OPEN}, timeout=timeout)
    moved = session.robot.command(dict(origin), timeout=max(timeout, RETURN_TIMEOUT_S))
    if not moved.reached:
        session.robot.hold()
    return moved.reached


RETURN_TIMEOUT_S = 15.0  # a move back across the whole travel, slower than one step's


def go_to_start_pose(session: Session, start: int) -> EpisodeResult | None:
    """Move to start ``start``; None when it arrived, else the episode that did not begin (not judged)."""
    try:
        moved = session.robot.start(start)
    except RobotStopped as e:  # e.g. the run-stop is on: no episode, nothing logged, nobody asked
        session.robot.hold()
        return EpisodeResult(start, False, 0, "robot_stopped", 0.0, message=str(e))
    if not moved.reached:  # an episode from the wrong pose says nothing about the policy: not begun
        session.robot.hold()
        return EpisodeResult(start, False, 0, "start_failed", moved.seconds,
                             message=f"start {start} not reached ({', '.join(moved.pending) or 'a joint'} did "
                             "not arrive): the robot holds and the episode did not begin")  # fmt: skip
    return None


def attempt(session: Session, start: int, number: int, try_number: int, should_stop: Callable[[], bool],
            max_steps: int | None) -> EpisodeResult:  # fmt: skip
    """One attempt from where the robot is, logged as ``episode_NNN`` (``_tryT`` after the first)."""
    recorder = episode_recorder(session, number, try_number)
    return session.loop.run_episode(start, success=session.judge, max_steps=max_steps, recorder=recorder,
                                    should_stop=should_stop, end_on_success=not session.done)  # fmt: skip


def judged(session: Session, result: EpisodeResult, number: int, ask: Callable[[str], str]) -> EpisodeResult:
    """Success of the episode's last attempt: the sim's check (at its end when the policy's done ended it), or the
    operator's answer; episodes that never gave the policy its chance are not judged."""
    if result.end_reason == "robot_stopped" or result.end_reason in NOT_THE_POLICYS:
        return result  # not judged: the operator has the robot or the phone to see to
    if session.judge is None:  # the real robot: the operator judges
        question = f"episode {number} (start {result.start}): success? [y/N] "
        result.success = ask(question).strip().lower().startswith("y")
        result.end_reason = "success" if result.success and result.end_reason != "done" else result.end_reason
    elif session.done:
        result.success = bool(session.judge())
    return result


# Episodes that never gave the policy its chance: they are reported, not counted in the success rate.
NOT_THE_POLICYS = ("start_failed", "camera_lost")


RUN_FILE = "run.json"  # in log_dir, written before the first episode: what ran, even when the run dies


def policy_record(acting: ActingPolicy) -> dict:
    """What computed the actions: a loaded policy's ``provenance()`` (backend, precision, its ``policy-quantize``
    report, the checkpoint's SHA-256); for a remote policy the server, whose backend this robot cannot see."""
    provenance = getattr(acting, "provenance", None)
    if provenance is not None:
        return provenance()
    where = f"{getattr(acting, 'host', '?')}:{getattr(acting, 'port', '?')}"
    return {"backend": None, "precision": None, "precision_report": None, "checkpoint_sha256": None, "remote": where}


def write_run_file(log_dir: Path, cfg: dict, acting: ActingPolicy) -> dict:
    """``log_dir/run.json``: the task, the robot, the checkpoint and ``policy_record``; returns what it wrote."""
    run = {"task": str(cfg.get("task", "task")), "robot": str(cfg.get("robot", "sim")), "checkpoint": cfg.get("policy"),
           "policy": policy_record(acting)}  # fmt: skip
    log_dir.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(log_dir / RUN_FILE, (json.dumps(run, indent=1) + "\n").encode())
    return run


def summarize(task: str, robot: str, results: list[EpisodeResult], log_dir: Path | None,
              policy: dict | None = None) -> dict:  # fmt: skip
    successes = sum(r.success for r in results)
    judged = [r for r in results if r.end_reason not in NOT_THE_POLICYS]
    compute = [m for m in (r.summary()["median_compute_ms"] for r in results) if m is not None]
    return {
        "task": task, "robot": robot, "episodes": len(results), "successes": successes,
        "judged_episodes": len(judged), "success_rate": successes / len(judged) if judged else 0.0,
        "steps": [r.steps for r in results], "end_reasons": [r.end_reason for r in results],
        "tries": [len(r.tries) or 1 for r in results],
        "median_compute_ms": round(sorted(compute)[len(compute) // 2], 2) if compute else None,
        "log_dir": str(log_dir) if log_dir else None, "policy": policy,
    }  # fmt: skip


def table(results: list[EpisodeResult]) -> str:
    lines = ["| start | success | steps | end | seconds |", "| --- | --- | --- | --- | --- |"]
    for r in results:
        lines.append(f"| {r.start} | {'yes' if r.success else 'no'} | {r.steps} | {r.end_reason} | {r.seconds:.1f} |")
    return "\n".join(lines)


def run(cfg: dict, stdin: IO[str] | None = None, stdout: IO[str] | None = None) -> dict:
    stdin, stdout = stdin or sys.stdin, stdout or sys.stdout
    session = build_session(cfg)
    if session.log_dir is not None:
        write_run_file(session.log_dir, cfg, session.policy)
    results: list[EpisodeResult] = []
    try:
        if cfg.get("interactive"):
            results = Console(session, stdin, stdout).serve()
        else:
            results = run_scripted(session, cfg, ask=lambda q: _ask(q, stdin, stdout))
    finally:
        session.close()
    summary = summarize(session.task, cfg.get("robot", "sim"), results, session.log_dir, policy_record(session.policy))
    if session.log_dir is not None:
        (session.log_dir / "summary.json").write_text(json.dumps(summary, indent=1))
    print(table(results), file=stdout)
    print(json.dumps(summary), file=stdout, flush=True)
    return summary


def run_scripted(session: Session, cfg: dict, ask: Callable[[str], str]) -> list[EpisodeResult]:
    """``episodes`` episodes from ``first_start`` on. A robot that stops or misses a start ends the run; a lost
    phone is waited for up to ``camera_reconnect_s`` (it may have been unplugged or locked), then the run goes
    on or ends, saying which. Neither counts against the policy."""
    results: list[EpisodeResult] = []
    first, starts = int(cfg.get("first_start", 0)), session.robot.num_starts
    for j in range(int(cfg.get("episodes", starts))):
        start = (first + j) % starts
        r = run_one(session, start, j, ask=ask)
        results.append(r)
        print(f"episode {j + 1}: start {start}: {'success' if r.success else 'failure'} ({r.end_reason}) "
              f"after {r.steps} steps, {r.seconds:.1f} s{': ' + r.message if r.message else ''}",
              file=sys.stderr, flush=True)  # fmt: skip
        if r.end_reason in ("robot_stopped", "start_failed"):
            print(f"robot-server: {r.message or 'the robot stopped'}; no further episodes", file=sys.stderr, flush=True)
            break
        if r.end_reason == "camera_lost" and not _camera_back(session.camera, float(cfg.get("camera_reconnect_s", 30))):
            break
    return results


def _camera_back(camera: Camera, timeout_s: float) -> bool:
    reconnect = getattr(camera, "reconnect", None)
    if reconnect is not None:
        print(f"robot-server: the phone stopped streaming; waiting up to {timeout_s:g} s for it to come back",
              file=sys.stderr, flush=True)  # fmt: skip
        if reconnect(timeout_s):
            print("robot-server: the phone is streaming again; going on", file=sys.stderr, flush=True)
            return True
    print(f"robot-server: the phone did not come back within {timeout_s:g} s (unplugged, locked, or Record3D "
          "stopped streaming); no further episodes, none of them counted against the policy",
          file=sys.stderr, flush=True)  # fmt: skip
    return False


def _ask(question: str, stdin: IO[str], stdout: IO[str]) -> str:
    print(question, end="", file=stdout, flush=True)
    return stdin.readline()


class Console:
    """Keyboard commands for one session; lines are read on a thread so ``stop`` interrupts a ``run``."""

    HELP = "commands: home | start [I] | step | run [N] | move X Y Z | stop | status | quit"

    def __init__(self, session: Session, stdin: IO[str], stdout: IO[str]):
        self.session, self.stdin, self.stdout = session, stdin, stdout
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.start_index, self.episodes = 0, 0
        self.results: list[EpisodeResult] = []
        self._pending: list[str] = []  # lines read while checking for "stop" that were something else

    def _reader(self) -> None:
        for line in self.stdin:
            self.lines.put(line.strip())
        self.lines.put(None)  # end of input = quit

    def _next(self) -> str | None:
        return self._pending.pop(0) if self._pending else self.lines.get()

    def _stop_requested(self) -> bool:
        while True:
            try:
                line = self.lines.get_nowait()
            except queue.Empty:
                return False
            if line in ("stop", None):
                if line is None:
                    self._pending.append("quit")
                return True
            self._pending.append(line)

    def say(self, text: str) -> None:
        print(text, file=self.stdout, flush=True)

    def serve(self) -> list[EpisodeResult]:
        threading.Thread(target=self._reader, daemon=True).start()
        self.say(self.HELP)
        while True:
            line = self._next()
            if line is None or line == "quit":
                self.session.robot.hold()
                return self.results
            words = line.split()
            if not words:
                continue
            try:
                self._do(words[0], words[1:])
            except (ValueError, IndexError) as e:
                self.say(f"bad command {line!r}: {e}. {self.HELP}")
            except RobotStopped as e:
                self.session.robot.hold()
                self.say(f"{words[0]}: the robot stopped: {e}")
            except CameraLost as e:  # one stale or missing frame ends the step, not the session
                self.session.robot.hold()
                self.say(f"{words[0]}: no fresh frame ({e}); the robot holds. Check the phone, then try again")

    def _do(self, command: str, args: list[str]) -> None:
        s = self.session
        if command == "home":
            self.say(f"home: {'reached' if s.robot.home(timeout=15.0).reached else 'NOT reached'}")
        elif command == "start":
            self.start_index = int(args[0]) % s.robot.num_starts if args else self.start_index
            moved = s.robot.start(self.start_index)
            if moved.reached:
                self.say(f"at start {self.start_index}")
            else:
                s.robot.hold()
                self.say(f"start {self.start_index} NOT reached ({', '.join(moved.pending)} did not arrive); holding")
        elif command == "step":
            record = s.loop.step(0)
            self.say(f"step: {record.reason}; clipped {list(record.clipped)}; gripper "
                     f"{'closed' if record.gripper_closed else 'open'}")  # fmt: skip
        elif command == "run":
            steps = int(args[0]) if args else s.loop.safety.max_steps
            r = run_one(s, self.start_index, self.episodes, ask=lambda q: self._ask(q), go_to_start=False,
                        should_stop=self._stop_requested, max_steps=steps)  # fmt: skip
            self.results.append(r)
            self.episodes += 1
            self.say(f"run: {r.end_reason} after {r.steps} steps ({'success' if r.success else 'no success'})"
                     f"{': ' + r.message if r.message else ''}")  # fmt: skip
        elif command == "move":
            self._move([float(v) for v in args])
        elif command == "stop":
            s.robot.hold()
            self.say("holding")
        elif command == "status":
            self.say(f"joints {s.robot.joints().as_dict()}; start {self.start_index}; episodes {self.episodes}")
        else:
            raise ValueError(f"unknown command {command!r}")

    def _move(self, translation: list[float]) -> None:
        """Plan ``[x, y, z]`` (x right, y toward the tips, z up; gripper open) from the current joints and run it."""
        if len(translation) != 3:
            raise ValueError("move takes X Y Z in metres (x right, y toward the tips, z up)")
        s = self.session
        before = s.robot.joints()
        plan = s.loop.planner.plan([*translation, 0.0, 0.0, 0.0, 1.0], before)
        if not plan.executable:
            s.robot.hold()
            self.say(f"move: refused: {plan.reason}")
            return
        moved = s.robot.command(plan.targets, timeout=s.loop.safety.move_timeout_s)
        if not moved.reached:
            s.robot.hold()
        start = before.as_dict()
        after = moved.joints.as_dict()
        deltas = ", ".join(f"{name} {after[name] - start[name]:+.3f}" for name in VARIABLES)
        self.say(f"move: {'reached' if moved.reached else 'NOT reached'}; {deltas}; clipped {list(plan.clipped)}")

    def _ask(self, question: str) -> str:
        self.say(question)
        line = self._next()
        return line or ""
