"""The simulated Stretch: built from the installed URDF, servos reach and hold targets, the iPhone camera
sits exactly at the mount pose and sees the fingertips, and the robot attaches into a scene."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from hardware.iphone_mount import DOBBE_MOUNT, IPhoneMount
from sim.stretch import (
    ACTUATORS,
    JOINTS,
    ROOT_BODY,
    StretchJointState,
    camera_pose,
    set_joint_positions,
    set_physics_options,
    set_targets,
    stretch_spec,
)
from sim.stretch import model as stretch

PREFIX = "robot/"
TOL = {name: 0.005 for name in ("base_x", "lift", "arm")} | {
    n: 0.02 for n in ("wrist_yaw", "wrist_pitch", "wrist_roll", "gripper")
}
START = StretchJointState()


def scene_spec(*robots: tuple[str, list[float], list[float]], mount: IPhoneMount = DOBBE_MOUNT) -> mujoco.MjSpec:
    """A floor, a light and one robot per (prefix, position, quaternion)."""
    spec = mujoco.MjSpec()
    set_physics_options(spec)
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
    spec.worldbody.add_light(pos=[0, 0, 3], dir=[0, 0, -1])
    for prefix, pos, quat in robots:
        spec.worldbody.add_frame(pos=pos, quat=quat).attach_body(stretch_spec(mount).body(ROOT_BODY), prefix, "")
    return spec


@pytest.fixture(scope="module")
def scene() -> mujoco.MjModel:
    return scene_spec((PREFIX, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])).compile()


def urdf_limits() -> dict[str, tuple[float, float]]:
    root = ET.parse(stretch.urdf_path()).getroot()
    return {
        j.get("name"): (float(j.find("limit").get("lower")), float(j.find("limit").get("upper")))
        for j in root.findall("joint")
        if j.find("limit") is not None
    }


def body_pose(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    pose = np.eye(4)
    body = model.body(name).id
    pose[:3, :3] = data.xmat[body].reshape(3, 3)
    pose[:3, 3] = data.xpos[body]
    return pose


def test_robot_compiles_alone_with_its_joints_and_actuators() -> None:
    model = stretch_spec().compile()
    assert model.body(ROOT_BODY).parentid[0] == 0  # a child of the world, fixed to it
    assert model.body_jntnum[model.body(ROOT_BODY).id] == 0
    assert [model.joint(i).name for i in range(model.njnt)] == list(JOINTS)  # wheels and head are fixed
    assert [model.actuator(i).name for i in range(model.nu)] == list(ACTUATORS)
    assert model.camera(stretch.CAMERA).bodyid[0] == model.body(DOBBE_MOUNT.parent_link).id


def test_limits_are_the_urdfs(scene: mujoco.MjModel) -> None:
    urdf = urdf_limits()
    for joint in JOINTS:
        expected = stretch.BASE_X_RANGE if joint == "joint_base_x" else urdf[joint]
        if joint in stretch.FINGER_JOINTS:  # the URDF's 0..0 is a placeholder
            expected = stretch.GRIPPER_RANGE
        assert scene.jnt_limited[scene.joint(PREFIX + joint).id]
        np.testing.assert_allclose(scene.jnt_range[scene.joint(PREFIX + joint).id], expected)
    arm_upper = sum(urdf[j][1] for j in stretch.ARM_JOINTS)
    for name, joints in stretch.COMMAND_JOINTS.items():
        ctrlrange = scene.actuator_ctrlrange[scene.actuator(PREFIX + name).id]
        if name == "arm":
            np.testing.assert_allclose(ctrlrange, (0.0, arm_upper))
        elif name == "gripper":
            np.testing.assert_allclose(ctrlrange, stretch.GRIPPER_CTRL_RANGE)
        else:
            np.testing.assert_allclose(ctrlrange, scene.jnt_range[scene.joint(PREFIX + joints[0]).id])


MOVES = [
    ("lift", 1.05),
    ("lift", 0.05),
    ("arm", 0.5),
    ("arm", 0.0),
    ("base_x", 0.8),
    ("base_x", -0.5),
    ("wrist_yaw", 1.5),
    ("wrist_pitch", -1.2),
    ("wrist_roll", -2.5),
    ("gripper", 0.0),
    ("gripper", 0.25),
]


@pytest.mark.parametrize(("name", "target"), MOVES)
def test_commanded_target_is_reached_and_held(scene: mujoco.MjModel, name: str, target: float) -> None:
    data = mujoco.MjData(scene)
    set_joint_positions(scene, data, START, PREFIX)
    set_targets(scene, data, {name: target}, PREFIX)
    distance = abs(target - getattr(START, name))
    budget = distance / stretch.SERVOS[name].speed + 1.0  # the slewing setpoint, then settling
    chunk = 25  # check every 50 ms of simulated time
    error, elapsed = np.inf, 0.0
    while elapsed < budget and error > TOL[name]:
        mujoco.mj_step(scene, data, chunk)
        elapsed += chunk * scene.opt.timestep
        now = stretch.read_joints(scene, data, PREFIX)
        error = abs(getattr(now, name) - target)
        overshoot = (getattr(now, name) - target) * np.sign(target - getattr(START, name))
        assert overshoot < TOL[name], f"{name} overshot {target} by {overshoot}"
    assert error <= TOL[name], f"{name} missed {target} by {error} after {budget:.1f} s"
    expected = {**START.as_dict(), name: target}
    for _ in range(10):  # and holds for 0.5 s, every joint still where it belongs (no oscillation, no sag)
        mujoco.mj_step(scene, data, chunk)
        now = stretch.read_joints(scene, data, PREFIX).as_dict()
        for key, value in expected.items():
            assert abs(now[key] - value) <= TOL[key], f"{key} drifted to {now[key]} (want {value})"


def test_lift_and_wrist_hold_a_payload_at_full_reach(scene: mujoco.MjModel) -> None:
    data = mujoco.MjData(scene)
    pose = StretchJointState(lift=1.0, arm=0.52, wrist_pitch=0.0, gripper=0.0)
    set_joint_positions(scene, data, pose, PREFIX)
    grasp = scene.site(PREFIX + stretch.GRASP_SITE)
    data.xfrc_applied[grasp.bodyid[0], 2] = -5.0  # 0.5 kg in the hand
    mujoco.mj_step(scene, data, 1000)  # 2 s
    now = stretch.read_joints(scene, data, PREFIX)
    assert abs(now.lift - pose.lift) < 0.005
    assert abs(now.arm - pose.arm) < 0.005
    assert abs(now.wrist_pitch - pose.wrist_pitch) < 0.02


def test_arm_segments_extend_evenly(scene: mujoco.MjModel) -> None:
    data = mujoco.MjData(scene)
    set_joint_positions(scene, data, START, PREFIX)
    set_targets(scene, data, {"arm": 0.4}, PREFIX)
    mujoco.mj_step(scene, data, 1000)
    segments = [data.qpos[scene.joint(PREFIX + j).qposadr[0]] for j in stretch.ARM_JOINTS]
    np.testing.assert_allclose(segments, 0.1, atol=1e-3)


def test_joint_state_round_trips_and_unknown_commands_are_refused(scene: mujoco.MjModel) -> None:
    data = mujoco.MjData(scene)
    state = StretchJointState(
        base_x=0.3, lift=0.8, arm=0.3, wrist_yaw=0.5, wrist_pitch=-0.4, wrist_roll=1.0, gripper=0.1
    )
    set_joint_positions(scene, data, state, PREFIX)
    read = stretch.read_joints(scene, data, PREFIX).as_dict()
    for key, value in state.as_dict().items():
        assert read[key] == pytest.approx(value, abs=1e-9)
    with pytest.raises(KeyError, match="head_pan"):
        set_targets(scene, data, {"head_pan": 0.0}, PREFIX)


POSES = [
    START,
    StretchJointState(base_x=0.4, lift=0.9, arm=0.4, wrist_yaw=1.0, wrist_pitch=-0.7, wrist_roll=0.8, gripper=0.0),
    StretchJointState(lift=0.2, arm=0.05, wrist_yaw=-1.2, wrist_pitch=0.4, wrist_roll=-2.5, gripper=0.3),
]


@pytest.mark.parametrize(
    "mount", [DOBBE_MOUNT, IPhoneMount(xyz=(0.01, -0.08, 0.05), rpy=(3.0, 0.3, 1.5))], ids=["dobbe", "other"]
)
def test_camera_sits_exactly_at_the_mount(mount: IPhoneMount) -> None:
    model = scene_spec((PREFIX, [0.5, -0.2, 0.0], [0.9238795, 0.0, 0.0, 0.3826834]), mount=mount).compile()
    data = mujoco.MjData(model)
    for pose in POSES:
        set_joint_positions(model, data, pose, PREFIX)
        link = body_pose(model, data, PREFIX + mount.parent_link)
        relative = np.linalg.inv(link) @ camera_pose(model, data, PREFIX + stretch.CAMERA)
        np.testing.assert_allclose(relative, mount.transform(), atol=1e-6)


@pytest.mark.parametrize("pose", POSES)
def test_camera_looks_along_minus_z_at_the_fingertips(scene: mujoco.MjModel, pose: StretchJointState) -> None:
    data = mujoco.MjData(scene)
    set_joint_positions(scene, data, pose, PREFIX)
    world_to_camera = np.linalg.inv(camera_pose(scene, data, PREFIX + stretch.CAMERA))
    half_y = np.radians(scene.cam_fovy[scene.camera(PREFIX + stretch.CAMERA).id]) / 2
    half_x = np.arctan(np.tan(half_y) * 16 / 9)  # a landscape 16:9 frame
    for site in (*stretch.FINGERTIP_SITES, stretch.GRASP_SITE):
        x, y, z = (world_to_camera @ np.append(data.site_xpos[scene.site(PREFIX + site).id], 1.0))[:3]
        assert z < -0.1, f"{site} is not in front of the camera (z={z})"
        assert abs(np.arctan2(x, -z)) < half_x and abs(np.arctan2(y, -z)) < half_y, f"{site} is out of view"


def test_iphone_field_of_view_follows_the_frame_aspect() -> None:
    assert stretch.iphone_fovy(1920, 1440) == pytest.approx(52.9, abs=0.1)  # ARKit's 4:3 frame
    assert stretch.IPHONE_FOVY_DEG == pytest.approx(stretch.iphone_fovy(1280, 720)) == pytest.approx(40.9, abs=0.1)
    with pytest.raises(ValueError, match="landscape"):
        stretch.iphone_fovy(720, 1280)


def test_two_robots_attach_into_a_scene_and_rest_without_contacts() -> None:
    model = scene_spec(
        ("a/", [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]), ("b/", [2.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0])
    ).compile()
    data = mujoco.MjData(model)
    for prefix in ("a/", "b/"):
        set_joint_positions(model, data, START, prefix)
    np.testing.assert_allclose(body_pose(model, data, "b/" + ROOT_BODY)[:3, 3], [2.0, 1.0, 0.0], atol=1e-9)
    mujoco.mj_step(model, data, 500)
    assert data.ncon == 0  # no self-contact, the base clears the floor
    for prefix in ("a/", "b/"):
        now = stretch.read_joints(model, data, prefix).as_dict()
        for key, value in START.as_dict().items():
            assert now[key] == pytest.approx(value, abs=1e-4)
