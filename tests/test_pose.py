"""The shared pose math against scipy's Rotation (the independent oracle)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from stick_data import pose


@pytest.fixture
def rotations():
    r = Rotation.random(500, random_state=1)
    special = Rotation.from_rotvec([[np.pi, 0, 0], [0, np.pi, 0], [0, 0, np.pi], [1e-9, 0, 0], [0, 0, 0],
                                    [np.pi / np.sqrt(2), np.pi / np.sqrt(2), 0]])  # fmt: skip
    return Rotation.concatenate([r, special])


def test_quaternion_matrix_round_trip_matches_scipy(rotations):
    m = rotations.as_matrix()
    np.testing.assert_allclose(pose.quat_to_matrix(rotations.as_quat()), m, atol=1e-12)
    # Same branch and sign as scipy (labels.json quats are not sign-canonicalised).
    np.testing.assert_allclose(pose.matrix_to_quat(m), Rotation.from_matrix(m).as_quat(), atol=1e-12)


def test_unnormalised_quaternion_is_normalised():
    q = np.array([0.0, 0.0, 2.0, 2.0])
    np.testing.assert_allclose(pose.quat_to_matrix(q), Rotation.from_quat(q).as_matrix(), atol=1e-12)
    with pytest.raises(ValueError):
        pose.quat_to_matrix([0.0, 0.0, 0.0, 0.0])


def test_rotvec_matches_scipy(rotations):
    m = rotations.as_matrix()
    ours = pose.matrix_to_rotvec(m)
    ref = rotations.as_rotvec()
    # At exactly pi, v and -v are the same rotation: compare as rotations there.
    np.testing.assert_allclose(pose.rotvec_to_matrix(ours), m, atol=1e-9)
    near_pi = np.linalg.norm(ref, axis=1) > np.pi - 1e-6
    np.testing.assert_allclose(ours[~near_pi], ref[~near_pi], atol=1e-9)
    np.testing.assert_allclose(pose.rotvec_to_matrix(ref), m, atol=1e-9)


def test_transform_inverse_and_batch_shapes(rotations):
    rng = np.random.default_rng(0)
    t = pose.make_transform(rotations.as_matrix(), rng.normal(size=(len(rotations), 3)))
    np.testing.assert_allclose(pose.invert_transform(t) @ t, np.broadcast_to(np.eye(4), t.shape), atol=1e-12)
    p7 = pose.matrix_to_r3d_pose(t)
    assert p7.shape == (len(rotations), 7)
    np.testing.assert_allclose(pose.r3d_pose_to_matrix(p7), t, atol=1e-12)


@pytest.mark.parametrize("orientation", ["portrait", "landscape"])
def test_relative_poses_and_actions_match_independent_computation(orientation):
    rng = np.random.default_rng(3)
    n, k = 40, 8
    rot = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.05, size=(n, 3)), axis=0))
    xyz = np.cumsum(rng.normal(scale=0.01, size=(n, 3)), axis=0)
    c2w = pose.make_transform(rot.as_matrix(), xyz)
    rel = pose.relative_poses(c2w, orientation)
    np.testing.assert_array_equal(rel[0], np.eye(4))

    p = {
        "portrait": [[0, 1, 0], [0, 0, -1], [-1, 0, 0]],
        "landscape": [[1, 0, 0], [0, 0, -1], [0, 1, 0]],
    }
    p = np.array(p[orientation], dtype=float)
    for i in range(n):
        r_rel = rot[0].inv() * rot[i]
        t_rel = rot[0].inv().apply(xyz[i] - xyz[0])
        np.testing.assert_allclose(rel[i, :3, :3], p @ r_rel.as_matrix() @ p.T, atol=1e-12)
        np.testing.assert_allclose(rel[i, :3, 3], p @ t_rel, atol=1e-12)

    gripper = rng.uniform(size=n)
    actions = pose.relative_actions(rel, gripper, k)
    assert actions.shape == (n - k, 7)
    for i in range(n - k):
        r_i, r_k = Rotation.from_matrix(rel[i, :3, :3]), Rotation.from_matrix(rel[i + k, :3, :3])
        expected_t = r_i.inv().apply(rel[i + k, :3, 3] - rel[i, :3, 3])
        np.testing.assert_allclose(actions[i, :3], expected_t, atol=1e-12)
        np.testing.assert_allclose(actions[i, 3:6], (r_i.inv() * r_k).as_rotvec(), atol=1e-9)
        assert actions[i, 6] == gripper[i + k]


def test_actions_of_short_trajectory_are_empty():
    assert pose.relative_actions(np.broadcast_to(np.eye(4), (5, 4, 4)), np.ones(5), 8).shape == (
        0,
        7,
    )


def test_axis_change_rejects_unknown_orientation():
    with pytest.raises(ValueError, match="orientation"):
        pose.axis_change_matrix("sideways")


def test_path_length():
    t = pose.make_transform(np.eye(3), np.array([[0, 0, 0], [3, 4, 0], [3, 4, 1]], float))
    assert pose.path_length(t) == pytest.approx(6.0)


def test_slerp_and_pose_interpolation_match_scipy():
    from scipy.spatial.transform import Slerp

    r = Rotation.random(2, random_state=7)
    ts = np.linspace(0, 1, 11)
    ref = Slerp([0, 1], r)(ts).as_matrix()
    a = pose.make_transform(r[0].as_matrix(), [0, 0, 0])
    b = pose.make_transform(r[1].as_matrix(), [1, 2, 3])
    for t, m in zip(ts, ref, strict=True):
        p = pose.interpolate_pose(a, b, t)
        np.testing.assert_allclose(p[:3, :3], m, atol=1e-9)
        np.testing.assert_allclose(p[:3, 3], t * np.array([1, 2, 3]), atol=1e-12)
