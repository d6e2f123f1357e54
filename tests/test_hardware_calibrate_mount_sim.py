"""`robot-server calibrate-mount` on the simulated Stretch: a phone knocked a few mm and degrees off its mount,
seen through ARKit-like odometry errors, is found within 2 mm and 0.5 deg; one-axis motion is refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yourdfpy

from hardware import DOBBE_MOUNT, IPhoneMount
from hardware.calibration import DegenerateMotion, angle_deg, translation_mm
from hardware.stretch.urdf import CAMERA_JOINT
from robot_server import calibrate_mount as cm
from robot_server.cli import main
from robot_server.registry import make_robot
from stick_data import pose


@pytest.fixture(scope="module")
def sim_setup():
    setup = make_robot({"robot": "sim", "task": "drawer_open", "seed": 0, "rgb_size": (64, 48)})
    yield setup
    setup.robot.close()


def test_the_mount_hook_moves_the_simulated_camera_in_its_own_frame(sim_setup):
    env = sim_setup.robot.env
    before = pose.invert_transform(env.wrist_pose()) @ env.camera_pose()
    assert translation_mm(before, DOBBE_MOUNT.transform()) < 1e-6  # the simulator places the phone at DOBBE_MOUNT
    error = cm.mount_error(4.0, 2.0, seed=7)
    assert translation_mm(error, np.eye(4)) == pytest.approx(4.0) and angle_deg(
        error[:3, :3], np.eye(3)
    ) == pytest.approx(2.0)


@pytest.mark.parametrize("seed", [0, 1])
def test_perturbed_mount_is_recovered_within_2mm_and_half_a_degree(seed):
    setup = make_robot({"robot": "sim", "task": "drawer_open", "seed": seed, "rgb_size": (64, 48)})
    env = setup.robot.env
    error = cm.mount_error(6.0, 3.0, seed=seed)
    env.knock_mount(error)
    start = env.joints()
    cal = cm.calibrate(setup.robot, cm.SimPoses(env, seed=seed), cm.kinematic_wrist_pose())
    true = DOBBE_MOUNT.transform() @ error
    assert translation_mm(pose.invert_transform(env.wrist_pose()) @ env.camera_pose(), true) < 1e-6
    assert translation_mm(cal.result.mount, true) < 2.0
    assert angle_deg(cal.result.mount[:3, :3], true[:3, :3]) < 0.5
    # what it reports: the distance from nominal is the injected error, and the residual is the odometry noise
    report = cal.report()
    assert report["from_nominal"]["translation_mm"] == pytest.approx(6.0, abs=2.0)
    assert report["from_nominal"]["rotation_deg"] == pytest.approx(3.0, abs=0.5)
    assert 0.2 < report["residual"]["translation_mm"] < 3.0
    assert report["stations"]["used"] == len(cm.STATIONS)
    # and the wrist is back where it started
    end = env.joints()
    for name in ("wrist_yaw", "wrist_pitch", "wrist_roll"):
        assert getattr(end, name) == pytest.approx(getattr(start, name), abs=0.02)
    setup.robot.close()


def test_rotations_about_one_wrist_axis_only_are_refused(sim_setup):
    env = sim_setup.robot.env
    roll_only = [(0.0, 0.0, r) for r in (-0.6, -0.3, 0.0, 0.3, 0.6)]
    with pytest.raises(DegenerateMotion, match="all rotations are about one axis"):
        cm.calibrate(sim_setup.robot, cm.SimPoses(env), cm.kinematic_wrist_pose(), offsets=roll_only, frames=3)


def test_stations_stay_inside_the_wrist_limits():
    from hardware.stretch import HOME, WristLimits

    limits = WristLimits()
    for target in cm.station_targets(HOME):
        for name, value in target.items():
            lo, hi = limits.of(name)
            assert lo + cm.LIMIT_MARGIN - 1e-12 <= value <= hi - cm.LIMIT_MARGIN + 1e-12


def test_command_writes_the_calibrated_mount_and_urdf(tmp_path, capsys):
    out = tmp_path / "cal"
    rc = main(["calibrate-mount", "--out", str(out), "--sim-mount-error", "5", "2", "--settle", "0", "--seed", "3"])
    assert rc == 0
    report = json.loads((out / "mount.json").read_text())
    true = DOBBE_MOUNT.transform() @ cm.mount_error(5.0, 2.0, seed=3)
    written = IPhoneMount.load(out / "mount.json")
    assert written.xyz == tuple(report["mount"]["xyz"])
    assert translation_mm(written.transform(), true) < 2.0
    assert angle_deg(written.rotation(), true[:3, :3]) < 0.5
    urdf = yourdfpy.URDF.load(str(out / "stretch_iphone.urdf"), build_scene_graph=False, load_meshes=False)
    joint = urdf.joint_map[CAMERA_JOINT]
    assert joint.parent == "link_wrist_roll"
    np.testing.assert_allclose(joint.origin, written.transform(), atol=1e-6)
    stdout = capsys.readouterr().out
    assert "calibrated mount: xyz" in stdout and "from the nominal mount" in stdout


def test_a_broken_mount_file_is_one_clear_error(tmp_path):
    bad = tmp_path / "mount.json"
    bad.write_text('{"residual": {}}')
    with pytest.raises(ValueError, match=r"mount.json: not a calibrated mount file \(KeyError"):
        IPhoneMount.load(bad)


def test_record3d_poses_are_the_streams_camera_to_world(monkeypatch):
    """Record3DPoses against the record3d fake (names checked against the real wheel by the conformance test):
    CameraPose's qx, qy, qz, qw, tx, ty, tz become the phone's camera-to-world matrix, read after a new frame."""
    import sys

    from fakes import record3d as fake_record3d

    from robot_server.cameras.record3d import Record3DCamera

    class PosedStream(fake_record3d.Record3DStream):
        pose_to_report = fake_record3d.CameraPose()  # test control: what get_camera_pose() returns

        def get_camera_pose(self):
            return self.pose_to_report

    module = fake_record3d.module()
    module.Record3DStream = PosedStream
    monkeypatch.setitem(sys.modules, "record3d", module)
    camera = Record3DCamera(0)
    stream = PosedStream.last
    expected = pose.make_transform(pose.rotvec_to_matrix([0.2, -0.4, 0.9]), [0.1, -0.2, 0.3])
    p = fake_record3d.CameraPose()
    (p.tx, p.ty, p.tz), (p.qx, p.qy, p.qz, p.qw) = pose.matrix_to_xyz_quat(expected)
    PosedStream.pose_to_report = p
    stream.emit(np.zeros((480, 640, 3), np.uint8), np.ones((192, 256), np.float32))
    np.testing.assert_allclose(cm.Record3DPoses(camera).read(1.0), expected, atol=1e-12)
    camera.close()


def test_command_refuses_a_camera_without_poses(tmp_path, capsys):
    rc = main(["calibrate-mount", "--out", str(tmp_path / "cal"), "--camera", "replay"])
    assert rc == 2
    assert (
        "calibrate-mount: camera=replay gives no phone pose; use one of ['record3d', 'sim']" in capsys.readouterr().err
    )
    assert not (tmp_path / "cal").exists()
