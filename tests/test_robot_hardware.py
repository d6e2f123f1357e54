"""The real-robot code paths against fakes at the hardware edge (stretch_body, record3d), the replay camera,
and ``robot-server run`` end to end on the simulated Stretch with a checkpoint from policy-train."""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fakes import record3d as fake_record3d
from fakes import stretch_body as fake_stretch_body

from hardware.stretch import GRIPPER_CLOSED, GRIPPER_OPEN, StretchJointState
from robot_server.cameras.record3d import Record3DCamera
from robot_server.cameras.replay import ReplayCamera
from robot_server.interfaces import CameraLost, RobotStopped
from robot_server.kinematics import StretchKinematics
from robot_server.loop import ControlLoop
from robot_server.planner import MotionPlanner
from robot_server.robots.stretch import StretchBodyConfig, StretchBodyRobot
from robot_server.safety import SafetyConfig
from stick_data import synthetic
from stick_data.image import to_landscape_rgb

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def stretch(monkeypatch):
    package = fake_stretch_body.module()
    monkeypatch.setitem(sys.modules, "stretch_body", package)
    monkeypatch.setitem(sys.modules, "stretch_body.robot", package.robot)
    offsets = ((0.0, 0.0), (0.03, -0.02))
    config = StretchBodyConfig(home=StretchJointState(base_x=0.0, lift=0.8, arm=0.05), start_offsets=offsets)
    robot = StretchBodyRobot(config)
    yield robot
    robot.close()


def started_fake(**world) -> fake_stretch_body.Robot:
    fake = fake_stretch_body.Robot()
    for key, value in world.items():
        setattr(fake.world, key, value)
    assert fake.startup()
    return fake


def test_stretch_backend_starts_the_robot_through_stretch_body(stretch):
    fake = stretch.robot
    assert isinstance(fake, fake_stretch_body.Robot) and fake.started and fake.non_dxl_thread.is_alive()
    assert stretch.joints().base_x == 0.0


def test_status_comes_from_the_threads_so_a_move_waits_for_fresh_stopped_readings(stretch):
    fake = stretch.robot
    fake.lift.move_to(0.7)
    fake.push_command()
    time.sleep(0.1)
    first = fake.lift.status["pos"]
    second = fake.lift.status["pos"]  # Robot.pull_status() is a no-op: only the 25 Hz thread refreshes this
    assert first == second and fake.lift.motor.status["is_mg_moving"]
    t0 = time.monotonic()
    result = stretch.command({"lift": 0.6, "arm": 0.2, "wrist_yaw": 0.4}, 10.0)
    took = time.monotonic() - t0
    assert result.reached and result.pending == ()
    # 0.1 m at the lift's 0.11 m/s and 0.1 m at the arm's 0.14 m/s: the wait lasted the travel
    assert took > 0.1 / 0.14 and stretch.joints().lift == pytest.approx(0.6, abs=0.008)
    assert stretch.joints().arm == pytest.approx(0.2, abs=0.008) and stretch.joints().wrist_yaw == pytest.approx(
        0.4, abs=0.03
    )


def test_base_moves_are_signed_increments_and_translate_by_zero_stops(stretch):
    log = stretch.robot.world.log
    assert stretch.command({"base_x": -0.03}, 5.0).reached
    assert ("base", "translate_by", pytest.approx(-0.03)) in log  # backwards is negative
    assert stretch.command({"base_x": 0.02}, 5.0).reached
    assert ("base", "translate_by", pytest.approx(0.05, abs=1e-3)) in log  # from where it is
    assert not stretch.command({"base_x": 0.5}, 0.2).reached  # 0.47 m at 0.12 m/s cannot arrive in 0.2 s
    stretch.hold()
    time.sleep(0.1)
    stopped_at = stretch.joints().base_x
    time.sleep(0.3)
    assert ("base", "translate_by", 0.0) in log and stretch.joints().base_x == pytest.approx(stopped_at, abs=1e-3)


def test_the_gripper_uses_stretch_bodys_percent_scale_and_conversion(stretch):
    fake, log = stretch.robot, stretch.robot.world.log
    gripper = fake.end_of_arm.get_joint("stretch_gripper")
    assert gripper.pct_max_open == pytest.approx(177.6, abs=0.1)  # the SE3 SG3's range_t, far above 50
    assert stretch.command({"gripper": GRIPPER_OPEN}, 5.0).reached
    open_pct = [e[2] for e in log if e[:2] == ("stretch_gripper", "move_to")][-1]
    assert open_pct == pytest.approx(79.8, abs=0.1)  # gripper_conversion.finger_to_robotis(0.3 rad)
    # the demos' opening: ~10 cm between the fingertips (50 pct would have given 6.4 cm)
    assert gripper.gripper_conversion.robotis_to_aperture(open_pct) == pytest.approx(0.1026, abs=1e-3)
    assert gripper.gripper_conversion.robotis_to_aperture(50.0) == pytest.approx(0.064, abs=1e-3)
    assert stretch.joints().gripper == pytest.approx(GRIPPER_OPEN, abs=1e-3)
    assert stretch.command({"gripper": GRIPPER_CLOSED}, 5.0).reached
    assert log[-1] == ("robot", "push_command") and ("stretch_gripper", "move_to", -35.0) in log[-3:]


def test_a_grasp_is_waited_for_and_arrives_when_the_fingers_stop_on_the_object(monkeypatch):
    fake = started_fake(object_pct=20.0)  # an object ~2.6 cm wide between the pads
    robot = StretchBodyRobot(StretchBodyConfig(), robot=fake)
    assert robot.command({"gripper": GRIPPER_OPEN}, 5.0).reached
    t0 = time.monotonic()
    result = robot.command({"gripper": GRIPPER_CLOSED}, 5.0)
    assert result.reached and time.monotonic() - t0 > 0.3  # ~60 pct of travel at ~120 pct/s, then two readings
    assert robot.joints().gripper == pytest.approx(fake.end_of_arm.get_joint("stretch_gripper").gripper_conversion
                                                   .robotis_to_finger(20.0), abs=1e-3)  # fmt: skip
    gripper = fake.end_of_arm.get_joint("stretch_gripper")
    assert gripper._axis.goal == -35.0  # squeezing while the session runs
    robot.close()
    assert not fake.world.dropped  # the end of the session keeps the grip...
    assert gripper._axis.goal == pytest.approx(20.0, abs=0.5)  # ...at where the fingers rest, not squeezing


def test_the_run_stop_drops_what_the_gripper_holds_sags_the_pitch_and_says_so():
    fake = started_fake(object_pct=20.0)
    robot = StretchBodyRobot(StretchBodyConfig(), robot=fake)
    assert robot.command({"gripper": GRIPPER_CLOSED, "wrist_pitch": -0.2}, 5.0).reached
    pitch = robot.joints().wrist_pitch
    fake.world.runstop = True
    time.sleep(0.3)  # the status threads run the sentry
    with pytest.raises(RobotStopped, match="a held object drops and the wrist pitch sags under the phone"):
        robot.joints()
    servos = {name: fake.end_of_arm.get_joint(name).torque_enabled
              for name in ("wrist_yaw", "wrist_pitch", "wrist_roll", "stretch_gripper")}  # fmt: skip
    assert servos == dict.fromkeys(servos, False) and fake.world.dropped
    fake.world.runstop = False  # released: torque back, holding where the pitch fell
    time.sleep(0.3)
    assert robot.joints().wrist_pitch == pytest.approx(pitch - fake.world.pitch_flop, abs=0.02)
    assert all(fake.end_of_arm.get_joint(name).torque_enabled for name in servos)
    robot.close()


def test_release_on_close_lets_stretch_body_drop_the_torque():
    fake = started_fake(object_pct=20.0)
    robot = StretchBodyRobot(StretchBodyConfig(release_on_close=True), robot=fake)
    assert robot.command({"gripper": GRIPPER_CLOSED}, 5.0).reached
    robot.close()
    assert fake.world.dropped and not fake.end_of_arm.get_joint("wrist_yaw").torque_enabled


def test_a_sagging_pitch_arrives_and_does_not_drift():
    fake = started_fake(pitch_sag=0.05)  # the phone pulls the P-only pitch 0.05 rad below its goal
    robot = StretchBodyRobot(StretchBodyConfig(), robot=fake)
    for _ in range(3):
        target = robot.joints().wrist_pitch - 0.1
        assert robot.command({"wrist_pitch": target}, 5.0).reached
        assert robot.joints().wrist_pitch == pytest.approx(target)  # the commanded pitch, not the sagged one
    assert fake.end_of_arm.get_joint("wrist_pitch").status["pos"] == pytest.approx(-0.35, abs=0.01)  # -0.3 - sag
    fake.world.pitch_sag = 0.3  # pushed far off: that is reported, and the move does not arrive
    time.sleep(0.2)
    assert robot.joints().wrist_pitch == pytest.approx(-0.6, abs=0.01)
    result = robot.command({"wrist_pitch": -0.4}, 0.5)
    assert not result.reached and result.pending == ("wrist_pitch",)
    robot.close()


def test_an_unhomed_robot_is_refused_with_the_command_that_homes_it():
    fake = started_fake(homed=False)
    fake.lift.move_to(0.9)  # what stretch_body does then: a warning, no motion
    fake.push_command()
    assert fake.lift._axis.goal == 0.6
    with pytest.raises(RobotStopped, match="not homed.*stretch_robot_home.py"):
        StretchBodyRobot(StretchBodyConfig(), robot=fake)
    assert ("robot", "stop") in fake.world.log


def test_the_run_stop_ends_the_episode_holds_and_nothing_resumes(stretch, tmp_path):
    rec = synthetic.make_recording(tmp_path / "r.r3d", n_frames=6)
    kin = StretchKinematics()
    assert stretch.command({"lift": 0.8, "arm": 0.2, "wrist_roll": 0.0}, 10.0).reached
    fake = stretch.robot
    loop = ControlLoop(stretch, ReplayCamera(rec.path), StillPolicy(), MotionPlanner(kin, 0.5), kin)
    step = loop.step

    def step_then_runstop(i, recorder=None):
        record = step(i, recorder)
        if i == 1:
            fake.world.runstop = True  # the operator presses the button after the second step
            time.sleep(0.1)
        return record

    loop.step = step_then_runstop
    result = loop.run_episode(0)
    assert result.end_reason == "robot_stopped" and result.steps == 2 and "run-stop" in result.message
    with pytest.raises(RobotStopped):  # refused while the run-stop is on
        stretch.joints()
    fake.world.runstop = False  # released: nothing is commanded again
    time.sleep(0.2)
    held = stretch.joints()
    time.sleep(0.3)
    assert stretch.joints() == held


def test_unknown_commands_are_refused(stretch):
    with pytest.raises(KeyError, match="head_pan"):
        stretch.command({"head_pan": 1.0}, 1.0)


@pytest.mark.parametrize("joint, value", [("wrist_pitch", 0.5), ("wrist_yaw", -1.0), ("wrist_roll", 2.0)])
def test_a_home_outside_the_wrist_limits_is_refused_before_the_robot_moves(joint, value):
    from robot_server.robots.stretch import make_robot

    with pytest.raises(ValueError, match=rf"stretch\.home\.{joint} = {value:g} rad is outside the wrist limits"):
        make_robot({"stretch": {"home": {"lift": 0.8, "arm": 0.05, joint: value}}})


@pytest.mark.parametrize("section, message", [
    ({"hom": {"lift": 0.8}}, r"stretch: unknown key\(s\) \['hom'\]"),
    ({"home": {"lfit": 0.8}}, r"stretch.home: unknown key\(s\) \['lfit'\]"),
    ({"tolerance": {"position": 0.01}}, r"stretch.tolerance: unknown key\(s\) \['position'\]"),
    ({"home": {"lift": 1.3}}, r"stretch.home.lift = 1.3 m is outside its travel \[0, 1.1\]"),
    ({"home": {"arm": 0.6}}, r"stretch.home.arm = 0.6 m is outside its travel \[0, 0.52\]"),
    ({"home": {"lift": 0.8}, "start_offsets": [[0.0, 0.0], [0.0, 0.4]]}, r"stretch.start_offsets\[1\] puts the lift at 1.2 m"),
])  # fmt: skip
def test_a_misspelt_or_impossible_stretch_setting_is_refused_naming_it(section, message):
    from robot_server.robots.stretch import make_robot

    with pytest.raises(ValueError, match=message):
        make_robot({"stretch": section})


def test_a_misspelt_remote_key_is_refused():
    from robot_server.runner import build_policy

    with pytest.raises(ValueError, match=r"remote: unknown key\(s\) \['hots'\]"):
        build_policy({"remote": {"hots": "gpu-box"}})


def test_the_lift_and_arm_travel_are_hello_robots(tmp_path):
    import xml.etree.ElementTree as ET

    from hardware.stretch import ARM_JOINTS, ARM_RANGE, LIFT_RANGE
    from hardware.stretch.urdf import ROBOT_URDFS, urdf_path

    for model in ROBOT_URDFS:
        limits = {j.get("name"): j.find("limit") for j in ET.parse(urdf_path(model)).getroot().iter("joint")}
        assert (float(limits["joint_lift"].get("lower")), float(limits["joint_lift"].get("upper"))) == LIFT_RANGE
        assert sum(float(limits[j].get("upper")) for j in ARM_JOINTS) == pytest.approx(ARM_RANGE[1])


def test_a_start_that_is_not_reached_is_reported_and_the_episode_does_not_begin(stretch):
    from robot_server.runner import Session, run_one, summarize

    fake = stretch.robot
    fake.world.jammed.add("lift")  # start 1 is 2 cm lower: the lift cannot get there
    stretch.config = StretchBodyConfig(home=stretch.config.home, start_offsets=stretch.config.start_offsets,
                                       start_timeout_s=0.5)  # fmt: skip
    asked = []
    session = Session(stretch, None, None, None, None, None, "drawer_open")
    result = run_one(session, 1, 0, ask=asked.append)
    assert result.end_reason == "start_failed" and result.steps == 0 and not asked
    assert result.message.startswith("start 1 not reached (lift did not arrive)")
    summary = summarize("drawer_open", "stretch", [result], None)
    assert summary["judged_episodes"] == 0 and summary["episodes"] == 1  # not counted against the policy


def test_missing_stretch_body_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "stretch_body", None)
    monkeypatch.setitem(sys.modules, "stretch_body.robot", None)
    with pytest.raises(RuntimeError, match="hello-robot-stretch-body"):
        StretchBodyRobot()


class StillPolicy:
    axis_change, gripper_threshold = "landscape", 0.5

    def act(self, rgb, depth=None):
        return np.array([0.0, 0.0, -0.01, 0.0, 0.0, 0.0, 1.0])  # 1 cm down (the label frame's z is up)


def test_a_lift_that_stops_moving_ends_the_episode_as_blocked_while_holding(stretch, tmp_path):
    rec = synthetic.make_recording(tmp_path / "r.r3d", n_frames=8)
    kin = StretchKinematics()
    assert stretch.command({"lift": 0.8, "arm": 0.2, "wrist_roll": 0.0}, 10.0).reached
    fake = stretch.robot
    fake.world.jammed.add("lift")  # the gripper pressing on the counter: the lift motor cannot go down
    safety = SafetyConfig(move_timeout_s=0.4)
    loop = ControlLoop(stretch, ReplayCamera(rec.path), StillPolicy(), MotionPlanner(kin, 0.5, safety), kin)
    result = loop.run_episode(0)
    assert result.end_reason == "blocked" and result.steps == safety.max_blocked_in_a_row == 3
    assert result.message.startswith("lift did not arrive on 3 commanded moves in a row")
    assert all(r.executed and r.reached is False and "lift" in r.pending for r in result.records)
    held = fake.lift._axis.goal
    assert held == pytest.approx(fake.lift._axis.pos, abs=1e-6)  # holding where it is, not pressing on


def test_the_loop_drives_the_stretch_backend_from_a_replayed_recording(stretch, tmp_path):
    rec = synthetic.make_recording(tmp_path / "r.r3d", n_frames=3)
    kin = StretchKinematics()
    assert stretch.command({"lift": 0.8, "arm": 0.2, "wrist_roll": 0.0}, 10.0).reached
    loop = ControlLoop(stretch, ReplayCamera(rec.path), StillPolicy(), MotionPlanner(kin, 0.5), kin)
    before = kin.camera_pose(stretch.joints())
    result = loop.run_episode(0)
    assert result.end_reason == "camera_lost" and result.steps == 3  # the recording ends: the robot holds
    assert all(r.reached for r in result.records)
    moved = np.linalg.norm(kin.camera_pose(stretch.joints())[:3, 3] - before[:3, 3])
    assert moved == pytest.approx(0.03, abs=0.006)


# ---------------------------------------------------------------- Record3D over USB


@pytest.fixture
def phone(monkeypatch):
    monkeypatch.setitem(sys.modules, "record3d", fake_record3d.module())
    camera = Record3DCamera(0)
    stream = fake_record3d.Record3DStream.last
    yield camera, stream
    camera.close()
    assert stream.thread_exceptions == []  # nothing ever raised on the library's thread


def test_portrait_phones_are_turned_to_the_training_orientation_with_the_real_intrinsics(phone):
    camera, stream = phone
    rgb = np.random.default_rng(0).integers(0, 255, (640, 480, 3), dtype=np.uint8)  # portrait: taller than wide
    depth = np.arange(256 * 192, dtype=np.float32).reshape(256, 192)
    stream.emit(rgb, depth, fake_record3d.IntrinsicMatrixCoeffs(500.0, 501.0, 240.0, 320.0))
    frame = camera.read(timeout=1.0)
    np.testing.assert_array_equal(frame.rgb, to_landscape_rgb(rgb, portrait=True))
    assert frame.rgb.shape == (480, 640, 3) and frame.depth.shape == (192, 256)
    # the depth turns with its image: the portrait's bottom-left corner becomes the top-left
    assert frame.depth[0, 0] == depth[-1, 0] and frame.depth[0, -1] == depth[0, 0]
    # K (get_intrinsic_mat: the RGB image's fx, fy, tx, ty) follows the rotation: (u, v) lands at (h - 1 - v, u)
    k = frame.intrinsics
    assert (k[0, 0], k[1, 1]) == (501.0, 500.0) and (k[0, 2], k[1, 2]) == (640 - 1 - 320.0, 240.0)


def test_frames_are_copied_in_the_callback_so_reused_buffers_do_not_tear_them(phone):
    camera, stream = phone
    a, b = np.full((480, 640, 3), 10, np.uint8), np.full((480, 640, 3), 200, np.uint8)
    stream.emit(a, np.ones((192, 256), np.float32))
    stream.overwrite(b, np.full((192, 256), 2.0, np.float32))  # the library writes the next frame in place
    frame = camera.read(timeout=1.0)
    assert int(frame.rgb.max()) == 10 and float(frame.depth.max()) == 1.0  # what the callback saw, whole
    stream.emit(b, np.full((192, 256), 2.0, np.float32))
    assert int(camera.read(timeout=1.0).rgb.min()) == 200 and int(frame.rgb.max()) == 10
    with pytest.raises(CameraLost, match="no frame"):
        camera.read(timeout=0.05)  # each frame is handed out once


def test_landscape_phones_pass_through_and_any_depth_size_is_kept(phone):
    camera, stream = phone
    stream.emit(np.zeros((720, 960, 3), np.uint8), np.ones((144, 192), np.float32))
    frame = camera.read(timeout=1.0)
    assert frame.rgb.shape == (720, 960, 3) and frame.depth.shape == (144, 192)


def test_a_silent_or_unplugged_phone_is_a_lost_camera(phone):
    camera, stream = phone
    with pytest.raises(CameraLost, match="no frame"):
        camera.read(timeout=0.05)
    stream.stop()
    with pytest.raises(CameraLost, match="unplugged"):
        camera.read(timeout=0.05)


def test_an_unplugged_phone_that_comes_back_streams_again(phone, monkeypatch):
    camera, stream = phone
    stream.stop()  # unplugged: the library calls on_stream_stopped
    monkeypatch.setattr(fake_record3d.Record3DStream, "devices", [])
    assert camera.reconnect(0.3, poll_s=0.05) is False  # not back within the time
    threading.Timer(0.2, lambda: monkeypatch.setattr(fake_record3d.Record3DStream, "devices",
                                                     [fake_record3d.DeviceInfo()])).start()  # fmt: skip
    assert camera.reconnect(2.0, poll_s=0.05) is True
    new = fake_record3d.Record3DStream.last
    assert new is not stream and new.connected is not None
    new.emit(np.zeros((720, 960, 3), np.uint8), np.ones((144, 192), np.float32))
    assert camera.read(timeout=1.0).rgb.shape == (720, 960, 3)
    camera.stream = stream  # the fixture checks the first stream's thread


class _UnpluggedPhone(ReplayCamera):
    """A phone that streams a few frames, then stops; ``back`` says whether it returns when waited for."""

    def __init__(self, path, back: bool):
        super().__init__(path)
        self.back, self.waits = back, []

    def reconnect(self, timeout_s: float) -> bool:
        self.waits.append(timeout_s)
        if self.back:
            self.index = 0
        return self.back


@pytest.mark.parametrize("back", [False, True], ids=["gone", "comes_back"])
def test_an_unplugged_phone_ends_the_run_once_and_costs_the_policy_nothing(stretch, tmp_path, back):
    from robot_server.runner import Session, run_scripted, summarize

    rec = synthetic.make_recording(tmp_path / "r.r3d", n_frames=2)
    kin = StretchKinematics()
    camera = _UnpluggedPhone(rec.path, back)
    loop = ControlLoop(stretch, camera, StillPolicy(), MotionPlanner(kin, 0.5), kin)
    session = Session(stretch, camera, StillPolicy(), loop, None, None, "drawer_open")
    asked = []
    results = run_scripted(session, {"episodes": 5, "camera_reconnect_s": 7}, ask=lambda q: asked.append(q) or "n")
    assert [r.end_reason for r in results] == ["camera_lost"] * (5 if back else 1)
    assert camera.waits == [7.0] * len(results) and asked == []  # nobody asked to judge a lost camera
    summary = summarize("drawer_open", "stretch", results, None)
    assert summary["judged_episodes"] == 0 and summary["success_rate"] == 0.0  # none counted against the policy


def test_the_first_frame_may_arrive_inside_connect(monkeypatch):
    monkeypatch.setitem(sys.modules, "record3d", fake_record3d.module())
    monkeypatch.setattr(fake_record3d.Record3DStream, "frame_on_connect",
                        (np.zeros((480, 640, 3), np.uint8), np.ones((192, 256), np.float32)))  # fmt: skip
    camera = Record3DCamera(0)
    assert fake_record3d.Record3DStream.last.thread_exceptions == []
    assert camera.read(timeout=0.5).rgb.shape == (480, 640, 3)


def test_a_failed_connect_or_the_front_camera_is_refused(monkeypatch):
    monkeypatch.setitem(sys.modules, "record3d", fake_record3d.module())
    monkeypatch.setattr(fake_record3d.Record3DStream, "connect_result", False)
    with pytest.raises(CameraLost, match="could not connect to the iPhone fake-iphone"):
        Record3DCamera(0)
    monkeypatch.setattr(fake_record3d.Record3DStream, "connect_result", True)
    monkeypatch.setattr(fake_record3d.Record3DStream, "device_type", fake_record3d.DEVICE_TYPE_TRUEDEPTH)
    camera = Record3DCamera(0)
    stream = fake_record3d.Record3DStream.last
    stream.emit(np.zeros((480, 640, 3), np.uint8), np.ones((192, 256), np.float32))
    with pytest.raises(CameraLost, match="TrueDepth"):
        camera.read(timeout=0.5)
    assert stream.thread_exceptions == []


def test_no_phone_connected(monkeypatch):
    monkeypatch.setitem(sys.modules, "record3d", fake_record3d.module())
    monkeypatch.setattr(fake_record3d.Record3DStream, "devices", [])
    with pytest.raises(CameraLost, match="no iPhone"):
        Record3DCamera(0)


def test_a_phone_unplugged_mid_episode_ends_it_and_the_robot_holds(stretch, phone):
    camera, stream = phone
    kin = StretchKinematics()
    assert stretch.command({"lift": 0.8, "arm": 0.2, "wrist_roll": 0.0}, 10.0).reached
    loop = ControlLoop(stretch, camera, StillPolicy(), MotionPlanner(kin, 0.5), kin)
    step = loop.step
    frame = (np.zeros((480, 640, 3), np.uint8), np.ones((192, 256), np.float32))

    def streaming_step(i, recorder=None):
        if i < 2:
            stream.emit(*frame)
        else:
            stream.stop()  # the cable comes out
        return step(i, recorder)

    loop.step = streaming_step
    log = stretch.robot.world.log
    result = loop.run_episode(0)
    assert result.end_reason == "camera_lost" and result.steps == 2 and "unplugged" in result.message
    assert log[-1] == ("robot", "push_command") and ("base", "translate_by", 0.0) in log[-8:]  # held


# ---------------------------------------------------------------- robot-server run


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """A checkpoint from policy-train (2 demos, 1 epoch: it need not be good, only real)."""
    from policy import train
    from sim.cli import RecordJob, record
    from stick_data.convert import ConvertOptions, convert_batch

    base = tmp_path_factory.mktemp("robot_cli")
    jobs = [RecordJob("drawer_open", 0, i, (5, 5), base / "rec", (160, 120), "landscape", False, False) for i in (0, 1)]
    assert all(r.success for r in record(jobs, workers=1, progress=False))
    opts = ConvertOptions(out=base / "ds", task="Drawer_Opening", home="Sim", env="Env1", gripper_from_metadata=True)
    convert_batch(sorted((base / "rec").glob("*.r3d")), opts, workers=1, progress=False)
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(ROOT / "configs" / "finetune"), version_base=None):
        cfg = compose(config_name="cpu", overrides=[f"data.root={base / 'ds'}", f"out_dir={base / 'policy'}",
                                                    "train.epochs=1", "data.val_fraction=0.5"])  # fmt: skip
    train.run(OmegaConf.to_container(cfg, resolve=True))
    return base / "policy" / "best.pt"


def test_robot_server_run_drives_the_simulated_stretch(checkpoint, tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "robot_server.cli", "run", f"policy={checkpoint}", "robot=sim", "task=drawer_open",
         "episodes=2", "first_start=4", "safety.max_steps=3", "rgb_size=[160,120]", f"log_dir={tmp_path}"],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["episodes"] == 2 and summary["robot"] == "sim" and len(summary["steps"]) == 2
    assert 0 <= summary["successes"] <= 2 and summary["success_rate"] == summary["successes"] / 2
    assert "| start | success |" in out.stdout and "| 4 |" in out.stdout and "| 5 |" in out.stdout
    assert {p.name for p in tmp_path.glob("episode_*")} >= {"episode_000.r3d", "episode_000.json", "episode_001.r3d"}
    assert json.loads((tmp_path / "summary.json").read_text())["episodes"] == 2


def test_robot_server_run_drives_the_stretch_through_stretch_body(checkpoint, tmp_path):
    """``robot-server run robot=stretch camera=replay`` with the fake stretch_body importable as the real one."""
    rec = synthetic.make_recording(tmp_path / "replay.r3d", n_frames=6)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "tests"), str(ROOT / "tests" / "fakes" / "site")])}
    out = subprocess.run(
        [sys.executable, "-m", "robot_server.cli", "run", f"policy={checkpoint}", "robot=stretch", "camera=replay",
         f"camera_file={rec.path}", "task=drawer_open", "episodes=1", "safety.max_steps=3", f"log_dir={tmp_path / 'log'}"],
        capture_output=True, text=True, cwd=ROOT, timeout=300, env=env, input="n\n",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["robot"] == "stretch" and summary["episodes"] == 1 and summary["end_reasons"] == ["max_steps"]
    episode = json.loads((tmp_path / "log" / "episode_000.json").read_text())
    moves = [step for step in episode["steps"] if step["targets"] is not None]
    assert len(episode["steps"]) == 3 and moves and all(step["reached"] for step in moves)
    assert "success? [y/N]" in out.stdout  # the operator judges a real episode


def test_the_built_wheel_installs_and_runs_outside_the_source_tree(checkpoint, tmp_path):
    """``pip install`` of the wheel (not editable) into a fresh environment, then the robot server from there:
    configs come from the installed package, and the robot-side modules load no simulator."""
    src = tmp_path / "src"  # the working tree's tracked files, so the build writes nothing into the checkout
    files = subprocess.run(["git", "ls-files", "-z"], capture_output=True, cwd=ROOT, check=True).stdout.split(b"\0")
    for name in filter(None, (f.decode() for f in files)):
        if (ROOT / name).is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    wheels = tmp_path / "wheels"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", str(src), "-w", str(wheels)], check=True,
                   capture_output=True, timeout=300)  # fmt: skip
    wheel = next(wheels.glob("dobbe_home-*.whl"))
    with zipfile.ZipFile(wheel) as z:
        assert {"configs/robot/default.yaml", "configs/finetune/cpu.yaml", "configs/pretrain/default.yaml"} <= set(
            z.namelist()
        )
    env_dir = tmp_path / "env"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True, timeout=120)
    python = env_dir / "bin" / "python"
    site = subprocess.run([python, "-c", "import site; print(site.getsitepackages()[0])"], capture_output=True,
                          text=True, check=True).stdout.strip()  # fmt: skip
    # the dependencies (torch, mujoco, ...) from this environment's site-packages, without its editable finder
    deps = [p for p in sys.path if p.endswith("site-packages")]
    Path(site, "dobbe_deps.pth").write_text("\n".join(deps) + "\n")
    subprocess.run([*pip, "--python", str(python), "install", "--no-deps", "--no-index", str(wheel)], check=True,
                   capture_output=True, timeout=300)  # fmt: skip
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    where = subprocess.run([python, "-c", "import configs, robot_server; print(configs.config_dir('robot'), robot_server.__file__)"],
                           capture_output=True, text=True, cwd=work, env=env, check=True).stdout.split()  # fmt: skip
    assert all(p.startswith(site) for p in where), where  # the installed copy, not the checkout
    modules = [
        "robot_server.runner",
        "robot_server.cli",
        "robot_server.robots.stretch",
        "robot_server.cameras.record3d",
    ]
    loaded = subprocess.run([python, "-c", f"import sys; [__import__(m) for m in {modules!r}]; "
                             "print(sorted({m.split('.')[0] for m in sys.modules} & {'sim', 'mujoco'}))"],
                            capture_output=True, text=True, cwd=work, env=env, check=True).stdout.strip()  # fmt: skip
    assert loaded == "[]"
    server = env_dir / "bin" / "robot-server"
    urdf = subprocess.run([server, "urdf", "--out", "stretch.urdf"], capture_output=True, text=True, cwd=work, env=env)
    assert urdf.returncode == 0, urdf.stderr[-2000:]
    assert "joint_iphone" in (work / "stretch.urdf").read_text()
    run = subprocess.run([server, "run", f"policy={checkpoint}", "robot=sim", "task=drawer_open", "episodes=1",
                          "safety.max_steps=2", "rgb_size=[160,120]", "log_dir=log"],
                         capture_output=True, text=True, cwd=work, env=env, timeout=300)  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]
    summary = json.loads(run.stdout.strip().splitlines()[-1])
    assert summary["episodes"] == 1 and summary["steps"][0] >= 1 and (work / "log" / "episode_000.json").is_file()


def test_robot_server_refuses_an_unhomed_stretch_in_one_line(checkpoint, tmp_path):
    env = {**os.environ, "FAKE_STRETCH_HOMED": "0",
           "PYTHONPATH": os.pathsep.join([str(ROOT / "tests"), str(ROOT / "tests" / "fakes" / "site")])}  # fmt: skip
    out = subprocess.run([sys.executable, "-m", "robot_server.cli", "run", f"policy={checkpoint}", "robot=stretch",
                          "camera=replay", "camera_file=none.r3d", f"log_dir={tmp_path}"],
                         capture_output=True, text=True, cwd=ROOT, timeout=300, env=env)  # fmt: skip
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines()[-1] == ("robot-server: the Stretch is not homed (stretch_body ignores "
                                                   "moves until it is): run stretch_robot_home.py, then start again")  # fmt: skip


def test_keyboard_commands(checkpoint, tmp_path):
    from robot_server.runner import run

    cfg = {"policy": str(checkpoint), "robot": "sim", "task": "drawer_open", "interactive": True,
           "rgb_size": [160, 120], "safety": {"max_steps": 40}, "log_dir": str(tmp_path)}  # fmt: skip
    stdin = io.StringIO("status\nstart 2\nstep\nfly\nrun 2\nhome\nquit\n")
    stdout = io.StringIO()
    summary = run(cfg, stdin=stdin, stdout=stdout)
    text = stdout.getvalue()
    assert "at start 2" in text and "step: " in text and "bad command 'fly'" in text
    assert "run: " in text and "home: reached" in text
    assert summary["episodes"] == 1 and summary["steps"][0] <= 2


def test_a_stale_frame_in_the_console_is_reported_and_the_console_goes_on(checkpoint, tmp_path):
    from robot_server.runner import run

    cfg = {"policy": str(checkpoint), "robot": "sim", "task": "drawer_open", "interactive": True,
           "rgb_size": [160, 120], "record": False, "log_dir": None}  # fmt: skip
    from robot_server.cameras import sim as sim_backend

    real_read, calls = sim_backend.SimCamera.read, {"n": 0}

    def stale_once(self, timeout):
        calls["n"] += 1
        if calls["n"] == 1:
            raise CameraLost("stale frame: 0.90 s old (limit 0.5 s)")
        return real_read(self, timeout)

    stdout = io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sim_backend.SimCamera, "read", stale_once)
        run(cfg, stdin=io.StringIO("step\nstep\nstatus\nquit\n"), stdout=stdout)
    text = stdout.getvalue()
    assert "step: no fresh frame (stale frame: 0.90 s old" in text and "the robot holds" in text
    assert "step: ok" in text and "joints {" in text  # the next step ran, and the console still answers


def test_stop_interrupts_a_run(checkpoint, tmp_path):
    from robot_server.runner import Console, build_session

    cfg = {"policy": str(checkpoint), "robot": "sim", "task": "drawer_open", "rgb_size": [160, 120],
           "log_dir": None, "record": False}  # fmt: skip
    session = build_session(cfg)
    read, write = io.StringIO(), io.StringIO()
    console = Console(session, read, write)
    calls = {"n": 0}
    step = session.loop.step

    def step_then_stop(i, recorder=None):
        calls["n"] += 1
        if calls["n"] == 2:
            console.lines.put("stop")  # typed while the robot is running
        return step(i, recorder)

    session.loop.step = step_then_stop
    console._do("run", ["30"])
    session.close()
    assert "run: stopped after 2 steps" in write.getvalue()
    assert threading.active_count() >= 1


def test_move_checks_the_directions_on_the_robot(checkpoint, tmp_path):
    """The operator's direction check (docs/real-robot.md): 3 cm toward the tips, then 3 cm up, moves the
    camera that far along its view, then toward the top of its image, on the simulated Stretch 3."""
    from robot_server.runner import Console, build_session

    cfg = {"policy": str(checkpoint), "robot": "sim", "task": "drawer_open", "rgb_size": [160, 120],
           "log_dir": None, "record": False}  # fmt: skip
    session = build_session(cfg)
    env = session.robot.env
    out = io.StringIO()
    console = Console(session, io.StringIO(), out)
    try:
        console._do("start", ["0"])
        before = env.camera_pose()
        console._do("move", ["0", "0.03", "0"])
        forward = env.camera_pose()
        console._do("move", ["0", "0", "0.03"])
        up = env.camera_pose()
        with pytest.raises(ValueError, match="move takes X Y Z"):
            console._do("move", ["0", "0"])
    finally:
        session.close()
    view = -before[:3, 2]  # the camera looks along its -z
    np.testing.assert_allclose(forward[:3, 3] - before[:3, 3], 0.03 * view, atol=2e-3)
    image_up = -before[:3, 0]  # the camera link's x points down the image
    np.testing.assert_allclose(up[:3, 3] - forward[:3, 3], 0.03 * image_up, atol=2e-3)
    assert out.getvalue().count("move: reached") == 2


def test_view_rerun_saves_each_episode_as_an_rrd_that_rerun_verifies(checkpoint, tmp_path):
    """``view=rerun`` with no viewer running: one ``.rrd`` per episode beside its log, which Rerun's own
    ``rerun rrd verify`` loads, holding the camera images, the action, the goal, the targets and the end."""
    from robot_server import viewer
    from robot_server.runner import run

    assert not viewer.viewer_listening()  # nothing listens here in the tests: the file path is taken
    cfg = {"policy": str(checkpoint), "robot": "sim", "task": "drawer_open", "episodes": 1, "view": "rerun",
           "rgb_size": [160, 120], "safety": {"max_steps": 2}, "log_dir": str(tmp_path)}  # fmt: skip
    run(cfg, stdout=io.StringIO())
    rrd = tmp_path / "episode_000.rrd"
    rerun_cli = Path(sys.executable).parent / "rerun"
    verified = subprocess.run([rerun_cli, "rrd", "verify", rrd], capture_output=True, text=True, timeout=120)
    assert verified.returncode == 0, verified.stderr[-2000:]
    printed = subprocess.run([rerun_cli, "rrd", "print", "--verbose", rrd], capture_output=True, text=True,
                             timeout=120)  # fmt: skip
    assert printed.returncode == 0, printed.stderr[-2000:]
    for entity in ("/camera/rgb", "/camera/depth", "/action/x", "/world/goal", "/targets/lift", "/log"):
        assert entity in printed.stdout, entity


def test_a_bad_setting_is_one_line_and_exit_code_2(checkpoint, tmp_path):
    out = subprocess.run([sys.executable, "-m", "robot_server.cli", "run", f"policy={checkpoint}", "robot=sim",
                          "robot_model=stretch2", f"log_dir={tmp_path}"], capture_output=True, text=True, cwd=ROOT,
                         timeout=300)  # fmt: skip
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines()[-1] == ("robot-server: robot_model=stretch2: the simulated Stretch is a "
                                                   "Stretch 3 (robot_model=stretch3)")  # fmt: skip


def test_view_must_be_known(checkpoint, tmp_path):
    from robot_server.runner import run

    cfg = {"policy": str(checkpoint), "robot": "sim", "task": "drawer_open", "view": "rerunn", "log_dir": None}
    with pytest.raises(ValueError, match="view must be one of \\['rerun'\\] or null, got 'rerunn'"):
        run(cfg, stdout=io.StringIO())
    with pytest.raises(ValueError, match="view=rerun: no Rerun viewer is running here and nothing is recorded"):
        run({**cfg, "view": "rerun"}, stdout=io.StringIO())
