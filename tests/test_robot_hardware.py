"""The real-robot code paths against fakes at the hardware edge (stretch_body, record3d), the replay camera,
and ``robot-server run`` end to end on the simulated Stretch with a checkpoint from policy-train."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from fakes import record3d as fake_record3d
from fakes import stretch_body as fake_stretch_body

from hardware.stretch import StretchJointState
from robot_server.backends.stretch import StretchBodyConfig, StretchBodyRobot
from robot_server.cameras.record3d import Record3DCamera
from robot_server.cameras.replay import ReplayCamera
from robot_server.interfaces import CameraLost
from robot_server.kinematics import StretchKinematics
from robot_server.loop import ControlLoop
from robot_server.planner import MotionPlanner
from stick_data import synthetic
from stick_data.image import to_landscape_rgb

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def stretch(monkeypatch):
    package = fake_stretch_body.module()
    monkeypatch.setitem(sys.modules, "stretch_body", package)
    monkeypatch.setitem(sys.modules, "stretch_body.robot", package.robot)
    offsets = ((0.0, 0.0), (0.03, -0.02))
    config = StretchBodyConfig(
        home=StretchJointState(base_x=0.0, lift=0.8, arm=0.05), poll_s=0.0, start_offsets=offsets
    )
    robot = StretchBodyRobot(config)
    yield robot
    robot.close()


def test_stretch_backend_starts_the_robot_through_stretch_body(stretch):
    fake = stretch.robot
    assert isinstance(fake, fake_stretch_body.Robot) and fake.started
    assert stretch.joints().base_x == 0.0  # odometry x of 1.25 m at startup is the origin of base_x


def test_base_moves_are_signed_and_joints_arrive(stretch):
    fake = stretch.robot
    result = stretch.command({"base_x": -0.03, "lift": 0.7, "arm": 0.2, "wrist_yaw": 0.3, "gripper": 0.3}, 5.0)
    assert result.reached
    assert ("base", "translate_by", pytest.approx(-0.03)) in fake.log  # backwards is negative
    got = stretch.joints()
    assert got.base_x == pytest.approx(-0.03, abs=1e-3) and got.lift == pytest.approx(0.7, abs=1e-3)
    assert got.wrist_yaw == pytest.approx(0.3, abs=1e-3) and got.gripper == pytest.approx(0.3, abs=1e-3)
    assert ("stretch_gripper", "move_to", pytest.approx(50.0)) in fake.log  # fully open = gripper_open_pct
    stretch.command({"base_x": 0.02}, 5.0)
    assert fake.log[-0:] and ("base", "translate_by", pytest.approx(0.05, abs=1e-3)) in fake.log
    stretch.command({"gripper": -0.1}, 5.0)
    assert ("stretch_gripper", "move_to", pytest.approx(-50.0 / 3)) in fake.log


def test_homing_never_drives_the_base_and_starts_offset_from_home(stretch):
    fake = stretch.robot
    stretch.command({"base_x": 0.1}, 5.0)
    fake.log.clear()
    assert stretch.home(timeout=5.0).reached
    assert not [e for e in fake.log if e[0] == "base"]
    assert stretch.joints().base_x == pytest.approx(0.1, abs=1e-3) and stretch.joints().lift == pytest.approx(
        0.8, abs=1e-3
    )
    stretch.start(3)  # modulo the 2 configured starts: start 1
    lateral, height = stretch.config.start_offsets[1]
    assert stretch.joints().base_x == pytest.approx(lateral, abs=1e-3)
    assert stretch.joints().lift == pytest.approx(0.8 + height, abs=1e-3)
    fake.log.clear()
    stretch.hold()
    assert ("base", "translate_by", 0.0) in fake.log and ("robot", "push_command") in fake.log


def test_unknown_commands_are_refused(stretch):
    with pytest.raises(KeyError, match="head_pan"):
        stretch.command({"head_pan": 1.0}, 1.0)


def test_missing_stretch_body_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "stretch_body", None)
    monkeypatch.setitem(sys.modules, "stretch_body.robot", None)
    with pytest.raises(RuntimeError, match="hello-robot-stretch-body"):
        StretchBodyRobot()


class StillPolicy:
    axis_change, gripper_threshold = "landscape", 0.5

    def act(self, rgb, depth=None):
        return np.array([0.0, 0.0, -0.01, 0.0, 0.0, 0.0, 1.0])  # 1 cm along the dataset's forward axis


def test_the_loop_drives_the_stretch_backend_from_a_replayed_recording(stretch, tmp_path):
    rec = synthetic.make_recording(tmp_path / "r.r3d", n_frames=3)
    kin = StretchKinematics()
    stretch.command({"lift": 0.8, "arm": 0.2, "wrist_roll": 0.0}, 5.0)
    loop = ControlLoop(stretch, ReplayCamera(rec.path), StillPolicy(), MotionPlanner(kin, "landscape", 0.5), kin)
    before = kin.camera_pose(stretch.joints())
    result = loop.run_episode(0)
    assert result.end_reason == "camera_lost" and result.steps == 3  # the recording ends: the robot holds
    moved = np.linalg.norm(kin.camera_pose(stretch.joints())[:3, 3] - before[:3, 3])
    assert moved == pytest.approx(0.03, abs=0.003)


# ---------------------------------------------------------------- Record3D over USB


@pytest.fixture
def phone(monkeypatch):
    monkeypatch.setitem(sys.modules, "record3d", fake_record3d.module())
    camera = Record3DCamera(0)
    yield camera, fake_record3d.Record3DStream.last
    camera.close()


def test_portrait_phones_are_turned_to_the_training_orientation(phone):
    camera, stream = phone
    rgb = np.random.default_rng(0).integers(0, 255, (640, 480, 3), dtype=np.uint8)  # portrait: taller than wide
    depth = np.arange(256 * 192, dtype=np.float32).reshape(256, 192)
    stream.emit(rgb, depth, fake_record3d.Intrinsics(500.0, 501.0, 240.0, 320.0))
    frame = camera.read(timeout=1.0)
    np.testing.assert_array_equal(frame.rgb, to_landscape_rgb(rgb, portrait=True))
    assert frame.rgb.shape == (480, 640, 3) and frame.depth.shape == (192, 256)
    # the depth turns with its image: the portrait's bottom-left corner becomes the top-left
    assert frame.depth[0, 0] == depth[-1, 0] and frame.depth[0, -1] == depth[0, 0]
    # K follows the rotation: a portrait pixel (u, v) lands at (h - 1 - v, u)
    k = frame.intrinsics
    assert (k[0, 0], k[1, 1]) == (501.0, 500.0) and (k[0, 2], k[1, 2]) == (640 - 1 - 320.0, 240.0)


def test_landscape_phones_pass_through_and_any_depth_size_is_kept(phone):
    camera, stream = phone
    rgb = np.zeros((720, 960, 3), np.uint8)
    stream.emit(rgb, np.ones((144, 192), np.float32))
    frame = camera.read(timeout=1.0)
    assert frame.rgb.shape == (720, 960, 3) and frame.depth.shape == (144, 192)


def test_a_silent_or_stopped_phone_is_a_lost_camera(phone):
    camera, stream = phone
    with pytest.raises(CameraLost, match="no frame"):
        camera.read(timeout=0.05)
    stream.stop()
    with pytest.raises(CameraLost, match="stopped"):
        camera.read(timeout=0.05)


def test_no_phone_connected(monkeypatch):
    monkeypatch.setitem(sys.modules, "record3d", fake_record3d.module())
    monkeypatch.setattr(fake_record3d.Record3DStream, "devices", [])
    with pytest.raises(CameraLost, match="no iPhone"):
        Record3DCamera(0)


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
