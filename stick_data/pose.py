"""The one place for pose math, shared by every stage (stick_data, policy, robot_server, sim).

Conventions (see docs/formats.md):
- Quaternions are ``[x, y, z, w]`` (scalar last), as Record3D and scipy's ``as_quat()`` use.
- Rigid transforms are 4x4 float64 matrices; batches have shape ``(..., 4, 4)``.
- Rotation vectors are axis * angle (radians).
- ``P_PORTRAIT`` / ``P_LANDSCAPE`` change the axes of the frame a Record3D file's poses are in (its
  "file frame") into the label frame the HoNY labels use (x right, y toward the tips, z up):
  ``rel' = P @ rel @ P.T``.
- Every camera frame of one phone looks along its -z; they differ by turns about that axis, given here in
  the portrait-file frame S (the URDF's camera link). docs/formats.md, "The chain of frames", says where
  each comes from.

Everything is vectorised numpy; no scipy at run time (scipy is the test oracle).
"""

from __future__ import annotations

import numpy as np

P_PORTRAIT = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
P_LANDSCAPE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
# A camera optical frame (x right, y down, z forward: ROS, RealSense; stretch_ai's gripper camera
# poses) into the same robot camera convention (x right, y forward, z up).
P_OPTICAL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

_AXIS_CHANGE = {"portrait": P_PORTRAIT, "landscape": P_LANDSCAPE, "optical": P_OPTICAL}


def rotation_about_z(degrees: float) -> np.ndarray:
    """3x3 right-handed rotation by ``degrees`` about z (exact for multiples of 90)."""
    c, s = (np.round(f(np.radians(degrees)), 15) for f in (np.cos, np.sin))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# The phone lies in landscape, lens on its lower edge, screen toward the operator (the original's photos).
# S: the frame of Record3D <= 1.10's portrait-saved files and of the URDF's camera link (x down, y right).
# N: the frame of Record3D >= 1.10.1's landscape files and of an upright landscape image (x right, y up).
# C: ARKit's camera frame for this hold (x along the long side toward the phone's bottom: left; y down).
LANDSCAPE_FILE_IN_CAMERA_LINK = rotation_about_z(90.0)  # N = S @ Rz(90)
ARKIT_IN_CAMERA_LINK = rotation_about_z(-90.0)  # C = S @ Rz(-90)
# The file frame of each app version in S: what the sim Stick writes and what ACTION_AXIS_CHANGE undoes.
FILE_FRAME_IN_CAMERA_LINK = {"portrait": np.eye(3), "landscape": LANDSCAPE_FILE_IN_CAMERA_LINK}
# The robot's camera link is S whatever app recorded the training data, so an action (label frame) always
# goes back through P_portrait (robot-utility-models deploys every checkpoint so).
ACTION_AXIS_CHANGE = "portrait"


def axis_change_matrix(orientation: str) -> np.ndarray:
    """The 3x3 ARKit-to-robot axis change for a recording orientation."""
    try:
        return _AXIS_CHANGE[orientation].copy()
    except KeyError:
        raise ValueError(f"orientation must be one of {sorted(_AXIS_CHANGE)}, got {orientation!r}") from None


# ---------------------------------------------------------------- quaternions and rotations


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """``[x, y, z, w]`` quaternion(s) to rotation matrices; the input need not be unit length."""
    q = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm == 0) or not np.all(np.isfinite(norm)):
        raise ValueError("quaternion with zero or non-finite norm")
    x, y, z, w = np.moveaxis(q / norm, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.stack(
        [
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ],
        axis=-1,
    )  # fmt: skip
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Rotation matrices to ``[x, y, z, w]``, with the same branch choice and sign as scipy's
    ``Rotation.from_matrix(r).as_quat()`` (not sign-canonicalised), so labels match the original."""
    r = np.asarray(r, dtype=np.float64)
    batch = r.shape[:-2]
    m = r.reshape(-1, 3, 3)
    diag = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]], axis=1)
    choice = np.argmax(diag, axis=1)
    q = np.empty((m.shape[0], 4))
    trace_case = choice == 3
    if np.any(trace_case):
        t = m[trace_case]
        q[trace_case, 0] = t[:, 2, 1] - t[:, 1, 2]
        q[trace_case, 1] = t[:, 0, 2] - t[:, 2, 0]
        q[trace_case, 2] = t[:, 1, 0] - t[:, 0, 1]
        q[trace_case, 3] = 1 + diag[trace_case, 3]
    for i in range(3):
        sel = choice == i
        if not np.any(sel):
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        t = m[sel]
        q[sel, i] = 1 - diag[sel, 3] + 2 * t[:, i, i]
        q[sel, j] = t[:, j, i] + t[:, i, j]
        q[sel, k] = t[:, k, i] + t[:, i, k]
        q[sel, 3] = t[:, k, j] - t[:, j, k]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(batch + (4,))


def rotvec_to_matrix(v: np.ndarray) -> np.ndarray:
    """Axis-angle vectors to rotation matrices (Rodrigues, stable near zero)."""
    v = np.asarray(v, dtype=np.float64)
    theta = np.linalg.norm(v, axis=-1)[..., None, None]
    k = _skew(v)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a * k + b * (k @ k)


def matrix_to_rotvec(r: np.ndarray) -> np.ndarray:
    """Rotation matrices to axis-angle vectors, through the quaternion (accurate up to pi)."""
    q = matrix_to_quat(r)
    q = np.where(q[..., 3:4] < 0, -q, q)  # w >= 0 gives the angle in [0, pi]
    xyz, w = q[..., :3], q[..., 3]
    s = np.linalg.norm(xyz, axis=-1)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-12
    scale = np.where(small, 2.0 / np.where(w == 0, 1.0, w), angle / np.where(small, 1.0, s))
    return xyz * scale[..., None]


def _skew(v: np.ndarray) -> np.ndarray:
    x, y, z = np.moveaxis(v, -1, 0)
    zero = np.zeros_like(x)
    return np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(v.shape[:-1] + (3, 3))


# ---------------------------------------------------------------- rigid transforms


def make_transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Stack rotation(s) ``(..., 3, 3)`` and translation(s) ``(..., 3)`` into ``(..., 4, 4)``."""
    rotation = np.asarray(rotation, dtype=np.float64)
    translation = np.asarray(translation, dtype=np.float64)
    batch = np.broadcast_shapes(rotation.shape[:-2], translation.shape[:-1])
    t = np.zeros(batch + (4, 4))
    t[..., :3, :3] = rotation
    t[..., :3, 3] = translation
    t[..., 3, 3] = 1.0
    return t


def invert_transform(t: np.ndarray) -> np.ndarray:
    """Inverse of rigid transform(s), using R^T rather than a general matrix inverse."""
    t = np.asarray(t, dtype=np.float64)
    r_inv = np.swapaxes(t[..., :3, :3], -1, -2)
    return make_transform(r_inv, -(r_inv @ t[..., :3, 3:4])[..., 0])


def r3d_pose_to_matrix(poses: np.ndarray) -> np.ndarray:
    """Record3D poses ``[qx, qy, qz, qw, tx, ty, tz]`` to 4x4 camera-to-world transforms."""
    poses = np.asarray(poses, dtype=np.float64)
    return make_transform(quat_to_matrix(poses[..., :4]), poses[..., 4:7])


def matrix_to_r3d_pose(t: np.ndarray) -> np.ndarray:
    """4x4 transforms to Record3D's ``[qx, qy, qz, qw, tx, ty, tz]``."""
    t = np.asarray(t, dtype=np.float64)
    return np.concatenate([matrix_to_quat(t[..., :3, :3]), t[..., :3, 3]], axis=-1)


def xyz_quat_to_matrix(xyz: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """HoNY label fields (``xyz``, ``quats`` xyzw) to 4x4 transforms."""
    return make_transform(quat_to_matrix(quat), xyz)


def matrix_to_xyz_quat(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """4x4 transforms to HoNY label fields (``xyz``, ``quats`` xyzw)."""
    t = np.asarray(t, dtype=np.float64)
    return t[..., :3, 3].copy(), matrix_to_quat(t[..., :3, :3])


def change_axes(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``P @ T @ P.T`` with P embedded in a 4x4: rotation conjugated, translation ``P @ t``."""
    p4 = np.eye(4)
    p4[:3, :3] = p
    return p4 @ np.asarray(t, dtype=np.float64) @ p4.T


def file_frame_in_camera_link(orientation: str) -> np.ndarray:
    """4x4 of the file frame of a Record3D file of ``orientation`` in the camera link S."""
    try:
        return make_transform(FILE_FRAME_IN_CAMERA_LINK[orientation], np.zeros(3))
    except KeyError:
        raise ValueError(f"orientation must be portrait or landscape, got {orientation!r}") from None


def file_pose_to_camera_link(camera_to_world: np.ndarray, orientation: str) -> np.ndarray:
    """Poses as a Record3D file of ``orientation`` stores them -> the same camera's link frame S, (..., 4, 4)."""
    return np.asarray(camera_to_world, dtype=np.float64) @ invert_transform(file_frame_in_camera_link(orientation))


def camera_link_to_file_pose(camera_to_world: np.ndarray, orientation: str) -> np.ndarray:
    """The camera link's poses (S) -> the poses a Record3D file of ``orientation`` stores, (..., 4, 4)."""
    return np.asarray(camera_to_world, dtype=np.float64) @ file_frame_in_camera_link(orientation)


def relative_poses(camera_to_world: np.ndarray, orientation: str) -> np.ndarray:
    """HoNY relative poses: ``P @ inv(T_0) @ T_i @ P.T`` for every frame; frame 0 is exactly I."""
    t = np.asarray(camera_to_world, dtype=np.float64)
    if t.ndim != 3 or t.shape[1:] != (4, 4) or len(t) == 0:
        raise ValueError(f"expected (N>0, 4, 4) transforms, got shape {t.shape}")
    rel = invert_transform(t[0]) @ t
    rel[0] = np.eye(4)
    return change_axes(rel, axis_change_matrix(orientation))


def relative_actions(rel: np.ndarray, gripper: np.ndarray, k: int = 8) -> np.ndarray:
    """Behaviour-cloning actions (formats.md section 3): for each frame i with a frame i+k,
    ``A = inv(rel_i) @ rel_{i+k}`` -> ``[A.t (3), rotvec(A.R) (3), gripper_{i+k}]``."""
    rel = np.asarray(rel, dtype=np.float64)
    gripper = np.asarray(gripper, dtype=np.float64)
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    n = len(rel) - k
    if n <= 0:
        return np.zeros((0, 7))
    a = invert_transform(rel[:n]) @ rel[k:]
    return np.concatenate([a[:, :3, 3], matrix_to_rotvec(a[:, :3, :3]), gripper[k:, None]], axis=1)


def path_length(t: np.ndarray) -> float:
    """Total distance travelled by the translation part of a pose sequence, metres."""
    xyz = np.asarray(t, dtype=np.float64)[:, :3, 3]
    return float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum()) if len(xyz) > 1 else 0.0


def slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """Spherical interpolation between ``[x, y, z, w]`` quaternions along the shorter arc."""
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    q0, q1 = q0 / np.linalg.norm(q0), q1 / np.linalg.norm(q1)
    dot = float(q0 @ q1)
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly parallel: linear is exact enough and stable
        q = q0 + t * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    return (np.sin((1 - t) * theta) * q0 + np.sin(t * theta) * q1) / np.sin(theta)


def interpolate_pose(a: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    """Pose between 4x4 transforms ``a`` (t=0) and ``b`` (t=1): linear translation, slerp rotation."""
    q = slerp(matrix_to_quat(a[:3, :3]), matrix_to_quat(b[:3, :3]), t)
    return make_transform(quat_to_matrix(q), (1 - t) * a[:3, 3] + t * b[:3, 3])
