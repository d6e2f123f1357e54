"""robot_server's Stretch-with-iPhone URDF and kinematics: the URDF carries the base slide and the mount,
its FK is the simulated robot's camera pose (issue 3: the wrist camera equals FK of the server's URDF),
and IK reaches small camera steps fast, within the limits, and fails cleanly on unreachable goals."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yourdfpy

from hardware import DOBBE_MOUNT
from hardware.stretch.urdf import BASE_X_JOINT, CAMERA_JOINT, CAMERA_LINK, ROOT_LINK, write_urdf
from robot_server.kinematics import EXPAND, StretchKinematics, WristLimits, q_from_state, state_from_q
from sim.robot_env import PREFIX, StretchEnv
from sim.stretch import StretchJointState, set_joint_positions
from stick_data import pose

# Keeps random goals reachable: a 5 cm / 10 deg camera step moves each joint less than this.
MARGIN = np.array([0.1, 0.1, 0.1, 0.2, 0.2, 0.2])


@pytest.fixture(scope="module")
def kin() -> StretchKinematics:
    return StretchKinematics()


def errors(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Position (m) and rotation (deg) distance between two poses."""
    angle = np.linalg.norm(pose.matrix_to_rotvec(a[:3, :3].T @ b[:3, :3]))
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])), float(np.degrees(angle))


def variables(state: StretchJointState) -> np.ndarray:
    return np.array([state.base_x, state.lift, state.arm, state.wrist_yaw, state.wrist_pitch, state.wrist_roll])


def within(kin: StretchKinematics, state: StretchJointState) -> bool:
    x = variables(state)
    return bool(np.all(x >= kin.lower - 1e-12) and np.all(x <= kin.upper + 1e-12))


def random_step(rng: np.random.Generator, t: np.ndarray, metres: float = 0.05, degrees: float = 10.0) -> np.ndarray:
    d, r = rng.normal(size=3), rng.normal(size=3)
    rotvec = np.radians(degrees) * r / np.linalg.norm(r)
    return t @ pose.make_transform(pose.rotvec_to_matrix(rotvec), metres * d / np.linalg.norm(d))


def test_urdf_has_the_base_slide_and_the_iphone_at_the_mount(tmp_path):
    path = write_urdf(tmp_path / "stretch_iphone.urdf")
    urdf = yourdfpy.URDF.load(str(path), load_meshes=False)
    base, camera = urdf.joint_map[BASE_X_JOINT], urdf.joint_map[CAMERA_JOINT]
    assert (base.type, base.parent, base.child) == ("prismatic", ROOT_LINK, "base_link")
    np.testing.assert_array_equal(base.axis, [1.0, 0.0, 0.0])
    assert (base.limit.lower, base.limit.upper) == (-1.0, 1.1)
    assert (camera.type, camera.parent, camera.child) == ("fixed", DOBBE_MOUNT.parent_link, CAMERA_LINK)
    assert urdf.base_link == ROOT_LINK
    mount = urdf.get_transform(CAMERA_LINK, DOBBE_MOUNT.parent_link)
    np.testing.assert_allclose(mount, DOBBE_MOUNT.transform(), atol=1e-9)
    meshes = [e.geometry.mesh.filename for link in urdf.robot.links for e in link.visuals if e.geometry.mesh]
    assert meshes and all(Path(m).is_file() for m in meshes)  # absolute: renders from any directory


def test_frozen_numpy_chain_equals_pytorch_kinematics(kin):
    rng = np.random.default_rng(0)
    low, high = (np.array(v) for v in kin.chain.get_joint_limits())
    for _ in range(5):
        q = rng.uniform(low, high)  # the 4 arm segments independently, too
        th = torch.tensor(q[None])
        np.testing.assert_allclose(kin.fk(q), kin.chain.forward_kinematics(th).get_matrix()[0].numpy(), atol=1e-12)
        np.testing.assert_allclose(kin.jacobian(q), kin.chain.jacobian(th)[0].numpy(), atol=1e-12)


def test_state_and_chain_joints_round_trip():
    state = StretchJointState(0.2, 0.7, 0.32, 0.5, -0.3, 1.0, gripper=0.1)
    q = q_from_state(state)
    np.testing.assert_allclose(q[2:6], 0.08)
    back = state_from_q(q, gripper=0.1)
    np.testing.assert_allclose(variables(back), variables(state), atol=1e-15)
    assert back.gripper == 0.1


def test_fk_equals_the_simulated_camera_pose(kin):
    rng = np.random.default_rng(1)
    with StretchEnv("drawer_open", render=False) as env:
        for _ in range(10):
            state = state_from_q(EXPAND @ rng.uniform(kin.lower, kin.upper))
            set_joint_positions(env.model, env.data, state, PREFIX)
            simulated = pose.invert_transform(env.base_pose) @ env.camera_pose()
            position, rotation = errors(kin.camera_pose(state), simulated)
            assert position < 1e-3 and rotation < 0.1


def test_ik_reaches_small_camera_steps_within_limits(kin):
    rng = np.random.default_rng(2)
    times, worst = [], (0.0, 0.0)
    for _ in range(200):
        seed = state_from_q(EXPAND @ rng.uniform(kin.lower + MARGIN, kin.upper - MARGIN))
        goal = random_step(rng, kin.camera_pose(seed))
        t0 = time.perf_counter()
        result = kin.ik(goal, seed)
        times.append(time.perf_counter() - t0)
        assert result.converged, result
        assert within(kin, result.state)
        position, rotation = errors(kin.camera_pose(result.state), goal)  # checked by FK, not the solver's word
        assert position < 1e-3 and rotation < 0.5
        worst = max(worst[0], position), max(worst[1], rotation)
    median = float(np.median(times))
    print(f"IK: median {median * 1e3:.2f} ms, worst {worst[0] * 1e3:.3f} mm / {worst[1]:.3f} deg")
    assert median < 5e-3


def test_unreachable_goal_fails_cleanly_near_the_seed(kin):
    seed = StretchJointState(0.0, 0.6, 0.2, 0.3, -0.3, 0.2)
    cfg = kin.config
    for offset in ([2.0, 0.0, 0.0], [0.0, -2.0, 0.0], [0.0, 0.0, 2.0]):
        goal = kin.camera_pose(seed)
        goal[:3, 3] += offset
        result = kin.ik(goal, seed)
        assert not result.converged and result.position_error_m > 1.0
        assert within(kin, result.state)
        travel = np.abs(variables(result.state) - variables(seed))
        assert np.all(travel[:3] <= cfg.max_travel_m + 1e-9) and np.all(travel[3:] <= cfg.max_travel_rad + 1e-9)


def test_seed_outside_the_wrist_limits_is_brought_inside(kin):
    seed = StretchJointState(0.0, 0.4, 0.1, 0.0, 0.0, -np.pi / 2)  # the sim's evaluation starts: roll -pi/2 < -1.57
    result = kin.ik(random_step(np.random.default_rng(3), kin.camera_pose(seed), 0.02, 5.0), seed)
    assert within(kin, result.state)


def test_wrist_limits_are_configurable(kin):
    narrow = StretchKinematics(urdf=kin.urdf, wrist_limits=WristLimits(yaw=(-0.1, 0.1)))
    assert (narrow.lower[3], narrow.upper[3]) == (-0.1, 0.1)
    seed = StretchJointState(0.0, 0.6, 0.2, 0.0, -0.3, 0.2)
    goal = kin.camera_pose(StretchJointState(0.0, 0.6, 0.2, 0.5, -0.3, 0.2))
    assert kin.ik(goal, seed).converged
    result = narrow.ik(goal, seed)
    assert not result.converged and abs(result.state.wrist_yaw) <= 0.1
    with pytest.raises(ValueError, match="overlap"):
        StretchKinematics(urdf=kin.urdf, wrist_limits=WristLimits(pitch=(1.0, 1.2)))


def test_non_finite_goal_is_rejected(kin):
    goal = np.eye(4)
    goal[0, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        kin.ik(goal, StretchJointState())


def test_cli_writes_the_urdf(tmp_path):
    import yourdfpy

    from robot_server.cli import main

    out = tmp_path / "urdf" / "stretch_iphone.urdf"
    assert main(["urdf", "--out", str(out)]) == 0
    robot = yourdfpy.URDF.load(str(out), build_scene_graph=False, load_meshes=False).robot
    names = {j.name for j in robot.joints}
    assert {"joint_base_x", "joint_iphone"} <= names


def test_a_calibrated_mount_file_moves_the_camera_the_ik_uses(kin, tmp_path):
    import json

    from hardware import IPhoneMount
    from robot_server.runner import build_kinematics

    knocked = np.array(DOBBE_MOUNT.transform())
    knocked[:3, 3] += (0.004, -0.002, 0.001)
    mount = IPhoneMount.from_transform(knocked, DOBBE_MOUNT.parent_link)
    path = tmp_path / "mount.json"
    path.write_text(json.dumps({"mount": {"parent_link": mount.parent_link, "xyz": mount.xyz, "rpy": mount.rpy}}))
    q = q_from_state(StretchJointState(0.0, 0.8, 0.2, 0.1, -0.2, 0.05))
    nominal, calibrated = build_kinematics({}).fk(q), build_kinematics({"mount": str(path)}).fk(q)
    np.testing.assert_allclose(nominal, kin.fk(q), atol=1e-12)
    wrist_offset = np.linalg.inv(nominal) @ calibrated  # camera to camera: the knock, seen from the camera
    expected = np.linalg.inv(DOBBE_MOUNT.transform()) @ knocked
    np.testing.assert_allclose(wrist_offset, expected, atol=1e-6)
    path.write_text("{}")
    with pytest.raises(ValueError, match="not a calibrated mount file"):
        build_kinematics({"mount": str(path)})
