"""The chain of frames (docs/formats.md, "The chain of frames") pinned to the worked example read from the
original's photos and robot-utility-models (shared/reference/real-world-notes.md): the photo hold, the Stick
moved 10 cm toward the tips, then 10 cm up. Each link of the chain is checked against those numbers, not
against another part of this code: the file poses each Record3D version writes, the labels both convert to,
and the joint motions the planner commands for those labels at home."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from hardware.stretch import HOME
from hardware.stretch.urdf import build_urdf
from robot_server.kinematics import StretchKinematics
from robot_server.planner import MotionPlanner
from robot_server.safety import SafetyConfig
from stick_data import pose
from stick_data.convert import ConvertOptions, convert_batch
from stick_data.r3d import R3DWriter
from stick_data.trajectory import Trajectory

# The notes' numbers, [qx, qy, qz, qw, tx, ty, tz] per frame, as each app version writes them.
WORKED_FILE_POSES = {
    "landscape": [[0, 0, 0, 1, 0, 0, 0], [0, 0, 0, 1, 0, 0, -0.1], [0, 0, 0, 1, 0, 0.1, -0.1]],  # >= 1.10.1
    "portrait": [[0, 0, 0, 1, 0, 0, 0], [0, 0, 0, 1, 0, 0, -0.1], [0, 0, 0, 1, -0.1, 0, -0.1]],  # <= 1.10
}
WORKED_LABELS = [(0.0, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.1, 0.1)]  # x right, y toward the tips, z up
WORKED_FRAME_SIZE = {"landscape": (64, 48), "portrait": (48, 64)}  # w > h: today's files; w < h: the old app's


def physical_motion_of_the_camera_link() -> np.ndarray:
    """The Stick's camera link S (x down, y right, looking along -z) moved 10 cm toward the tips (along the
    view, -z), then 10 cm up (-x), in a world whose origin is the first pose."""
    toward_tips, up = np.array([0.0, 0.0, -0.1]), np.array([-0.1, 0.0, 0.0])
    return pose.make_transform(np.eye(3), np.stack([np.zeros(3), toward_tips, toward_tips + up]))


@pytest.mark.parametrize("orientation", ["landscape", "portrait"])
def test_each_app_version_writes_the_worked_file_poses(orientation):
    link = physical_motion_of_the_camera_link()
    written = pose.camera_link_to_file_pose(link, orientation)
    relative = pose.invert_transform(written[0]) @ written  # a file's world is where its session began
    np.testing.assert_allclose(pose.matrix_to_r3d_pose(relative), WORKED_FILE_POSES[orientation], atol=1e-12)
    np.testing.assert_allclose(pose.file_pose_to_camera_link(written, orientation), link, atol=1e-12)


def test_arkit_frame_of_the_photo_hold_is_apples():
    """Apple (ARCamera.transform): x along the long side from the front camera toward the bottom, y up in
    landscape-right, z out of the screen. Held with the lens on the lower edge (the photos), the phone's top
    is on the operator's right: ARKit's x points left, its y down, its z toward the operator."""
    c = pose.ARKIT_IN_CAMERA_LINK  # columns: C's axes in S (x down, y right, z toward the operator)
    left, down, toward_operator = [0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]
    np.testing.assert_allclose(c.T, [left, down, toward_operator], atol=1e-15)
    # the landscape file frame is ARKit's turned half a turn (upright image: x right, y up)
    np.testing.assert_allclose(c.T @ pose.LANDSCAPE_FILE_IN_CAMERA_LINK, pose.rotation_about_z(180.0), atol=1e-15)


def test_both_label_conventions_meet_in_one_label_frame():
    """P_portrait S = P_landscape N: the two axis changes differ by exactly the turn between the file frames."""
    np.testing.assert_allclose(pose.P_PORTRAIT.T @ pose.P_LANDSCAPE, pose.LANDSCAPE_FILE_IN_CAMERA_LINK, atol=0)


def write_worked_recording(path, orientation: str) -> None:
    w, h = WORKED_FRAME_SIZE[orientation]
    k = np.array([[50.0, 0, (w - 1) / 2], [0, 50.0, (h - 1) / 2], [0, 0, 1]])
    writer = R3DWriter(path, w, h, h // 4 if w < h else w // 4, w // 4 if w < h else h // 4, k)
    dw, dh = writer.depth_width, writer.depth_height
    for i in range(12):  # the path, then standing still
        p7 = WORKED_FILE_POSES[orientation][min(i, 2)]
        writer.add_frame(np.full((h, w, 3), 90, np.uint8), np.ones((dh, dw), np.float32), np.array(p7, float),
                         gripper=1.0)  # fmt: skip
    writer.close()


def test_recordings_of_both_app_versions_convert_to_the_worked_labels(tmp_path):
    paths = []
    for orientation in ("landscape", "portrait"):
        paths.append(tmp_path / f"{orientation}.r3d")
        write_worked_recording(paths[-1], orientation)
    results = convert_batch(paths, ConvertOptions(out=tmp_path / "data", task="T", home="H", env="E",
                                                  gripper_from_metadata=True), workers=1, progress=False)  # fmt: skip
    assert [r.status for r in results] == ["converted", "converted"], results
    for result, orientation in zip(results, ("landscape", "portrait"), strict=True):
        trajectory = Trajectory(result.output)
        rel, _ = trajectory.labels()
        np.testing.assert_allclose(rel[:3, :3, 3], WORKED_LABELS, atol=1e-9)
        np.testing.assert_allclose(rel[:, :3, :3], np.broadcast_to(np.eye(3), rel[:, :3, :3].shape), atol=1e-9)
        assert trajectory.conversion_info()["axis_change"] == orientation


# The notes' joint motions at home for a policy translation on the original (Stretch 2) mount, whose view
# dips 15 degrees: toward the tips is mostly arm, up mostly lift, right is the base backwards.
WORKED_MOTIONS = {
    (0.0, 0.1, 0.0): {"arm": 0.097, "lift": -0.026},
    (0.0, 0.0, 0.1): {"lift": 0.097, "arm": 0.026},
    (0.1, 0.0, 0.0): {"base_x": -0.1},
}


@pytest.fixture(scope="module")
def stretch2_planner():
    kinematics = StretchKinematics(urdf=build_urdf(robot="stretch2"))
    return MotionPlanner(kinematics, 0.5, SafetyConfig(max_translation_m=0.15))


@pytest.mark.parametrize("translation", list(WORKED_MOTIONS), ids=["toward_tips", "up", "right"])
def test_the_planner_turns_the_worked_labels_into_the_stated_joint_motions(stretch2_planner, translation):
    plan = stretch2_planner.plan(np.array([*translation, 0.0, 0.0, 0.0, 1.0]), HOME)
    assert plan.executable and plan.clipped == (), plan.reason
    home = HOME.as_dict()
    for joint in ("base_x", "lift", "arm", "wrist_yaw", "wrist_pitch", "wrist_roll"):
        expected = WORKED_MOTIONS[translation].get(joint, 0.0)
        assert plan.targets[joint] - home[joint] == pytest.approx(expected, abs=1e-3), joint


def plan_cli(capsys, *args: str) -> dict:
    """``robot-server plan ARGS`` through the CLI's own entry point; its last line, parsed."""
    from robot_server.cli import main

    assert main(["plan", *args]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_plan_gives_the_same_motion_for_both_data_orientations_and_an_original_checkpoint(tmp_path, capsys):
    """A 3 cm move toward the tips on the Stretch 3 mount (30 degree dip): arm +26 mm, lift -15 mm, whatever app
    recorded the training data; an original Dobb-E checkpoint (portrait data) moves the same."""
    from tests.original_dobbe import write_policy_checkpoint

    write_policy_checkpoint(tmp_path / "original.pt", use_depth=True)
    action = ["--action", "0", "0.03", "0", "0", "0", "0", "1"]
    runs = [plan_cli(capsys, *action, "--data-orientation", o) for o in ("landscape", "portrait")]
    runs.append(plan_cli(capsys, *action, "--policy", str(tmp_path / "original.pt")))
    assert runs[2]["data_orientation"] == "portrait"
    for run in runs:
        assert run["reason"] == "ok" and run["delta"] == runs[0]["delta"]
    delta = runs[0]["delta"]
    assert delta["arm"] == pytest.approx(0.03 * np.cos(np.radians(30)), abs=5e-4)
    assert delta["lift"] == pytest.approx(-0.03 * np.sin(np.radians(30)), abs=5e-4)
    assert all(abs(delta[j]) < 1e-3 for j in ("base_x", "wrist_yaw", "wrist_pitch", "wrist_roll"))


def test_plan_refuses_bad_joints_and_names_the_problem():
    out = subprocess.run([sys.executable, "-m", "robot_server.cli", "plan", "--action", *"0 0 0 0 0 0 1".split(),
                          "--joints", '{"lift": "high"}'], capture_output=True, text=True)  # fmt: skip
    assert out.returncode == 2 and "--joints" in out.stderr
