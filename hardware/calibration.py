"""Hand-eye calibration of the phone on the wrist: solve A X = X B for X = link_wrist_roll -> camera.

Inputs are matched absolute poses: ``wrist[i]`` (the robot's base -> link_wrist_roll, from forward
kinematics of the measured joints) and ``camera[i]`` (ARKit world -> camera, the phone's own odometry, as
Record3D streams and records it). For every pair of stations i < j the wrist moved by
A = wrist[i]^-1 wrist[j] and the camera by B = camera[i]^-1 camera[j], and A X = X B.

Rotation: Park & Martin (1994), "Robot sensor calibration: solving AX = XB on the Euclidean group": with
alpha = log(R_A), beta = log(R_B), R_X = (M^T M)^(-1/2) M^T for M = sum(beta alpha^T). Translation: linear
least squares of (R_A - I) t_X = R_X t_B - t_A. Then a Gauss-Newton refinement on the stations themselves,
wrist[i] X = Y camera[i] with Y (base -> ARKit world) unknown too (the "AX = YB" form), where each noisy
pose counts once. A motion set whose rotations share one axis leaves X's translation along that axis
(and a rotation about it) unobservable (Tsai & Lenz 1989): such a set is refused with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from stick_data import pose

MIN_ROTATION_DEG = 5.0  # pairs that barely rotate carry no rotation information, only noise
MIN_AXIS_SPREAD_DEG = 15.0  # the motion set's rotation axes must spread at least this far from one line


class DegenerateMotion(ValueError):
    """The recorded motions cannot determine the mount; the message says why and what to add."""


@dataclass(frozen=True)
class HandEyeResult:
    mount: np.ndarray  # 4x4 link_wrist_roll -> camera (metres)
    rotation_residual_deg: float  # RMS over the motion pairs of the angle of (A X)^-1 (X B)
    translation_residual_mm: float  # RMS of its translation
    pairs: int
    axis_spread_deg: float  # how far the motions' rotation axes spread from a single line

    def distance_from(self, nominal: np.ndarray) -> tuple[float, float]:
        """(mm, deg) between this mount and ``nominal``."""
        return translation_mm(self.mount, nominal), angle_deg(self.mount[:3, :3], nominal[:3, :3])


def angle_deg(ra: np.ndarray, rb: np.ndarray) -> float:
    """Angle (degrees) of the rotation taking ``ra`` to ``rb``."""
    return float(np.degrees(np.linalg.norm(pose.matrix_to_rotvec(ra.T @ rb))))


def translation_mm(ta: np.ndarray, tb: np.ndarray) -> float:
    return float(np.linalg.norm(ta[:3, 3] - tb[:3, 3]) * 1000.0)


def mean_pose(poses: np.ndarray) -> np.ndarray:
    """The average of nearby 4x4 poses: mean translation, and the rotation nearest the mean of the matrices
    (the chordal L2 mean), which is what averaging a still phone's jittering odometry needs."""
    u, _, vt = np.linalg.svd(poses[:, :3, :3].mean(axis=0))
    r = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    return pose.make_transform(r, poses[:, :3, 3].mean(axis=0))


def motion_pairs(wrist: np.ndarray, camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) for every pair of stations that rotates at least ``MIN_ROTATION_DEG``."""
    if len(wrist) != len(camera):
        raise ValueError(f"{len(wrist)} wrist poses but {len(camera)} camera poses")
    a, b = [], []
    for i, j in combinations(range(len(wrist)), 2):
        ai = pose.invert_transform(wrist[i]) @ wrist[j]
        if np.degrees(np.linalg.norm(pose.matrix_to_rotvec(ai[:3, :3]))) >= MIN_ROTATION_DEG:
            a.append(ai)
            b.append(pose.invert_transform(camera[i]) @ camera[j])
    return np.array(a).reshape(-1, 4, 4), np.array(b).reshape(-1, 4, 4)


def axis_spread_deg(a: np.ndarray) -> float:
    """How far the rotation axes of the motions ``a`` spread from one line (degrees): the angle whose tangent is
    the ratio of the second to the first singular value of the stacked unit axes (0 for one axis only)."""
    if len(a) == 0:
        return 0.0
    axes = np.array([pose.matrix_to_rotvec(m[:3, :3]) for m in a])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    s = np.linalg.svd(axes, compute_uv=False)
    return float(np.degrees(np.arctan2(s[1], s[0]))) if len(s) > 1 else 0.0


def _park_martin(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    m = sum(
        np.outer(pose.matrix_to_rotvec(bi[:3, :3]), pose.matrix_to_rotvec(ai[:3, :3]))
        for ai, bi in zip(a, b, strict=True)
    )
    w, v = np.linalg.eigh(m.T @ m)
    r = v @ np.diag(1.0 / np.sqrt(w)) @ v.T @ m.T
    u, _, vt = np.linalg.svd(r)  # project onto SO(3) against round-off
    r = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    lhs = np.concatenate([ai[:3, :3] - np.eye(3) for ai in a])
    rhs = np.concatenate([r @ bi[:3, 3] - ai[:3, 3] for ai, bi in zip(a, b, strict=True)])
    t, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    return pose.make_transform(r, t)


# Residual weights: 1 mm of translation counts as much as 0.1 degree of rotation (ARKit's noise ratio).
TRANSLATION_SCALE = 1000.0
ROTATION_SCALE = np.degrees(1.0) * 10.0


def _pair_residuals(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, 6) rotation (rad) and translation (m) of (A X)^-1 (X B) for each pair."""
    out = []
    for ai, bi in zip(a, b, strict=True):
        e = pose.invert_transform(ai @ x) @ (x @ bi)
        out.append(np.concatenate([pose.matrix_to_rotvec(e[:3, :3]), e[:3, 3]]))
    return np.array(out)


def _station_residuals(params: tuple[np.ndarray, np.ndarray], wrist: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """Weighted residuals of wrist[i] X = Y camera[i] (Y: the robot's base -> ARKit's world): each station's
    pose enters once, so its noise is not counted twice as it is in the pairs."""
    x, y = params
    out = []
    for w, c in zip(wrist, camera, strict=True):
        e = pose.invert_transform(w @ x) @ (y @ c)
        out.append(np.concatenate([pose.matrix_to_rotvec(e[:3, :3]) * ROTATION_SCALE, e[:3, 3] * TRANSLATION_SCALE]))
    return np.concatenate(out)


def _perturb(x: np.ndarray, delta: np.ndarray) -> np.ndarray:
    return x @ pose.make_transform(pose.rotvec_to_matrix(delta[:3]), delta[3:])


def _refine(x: np.ndarray, wrist: np.ndarray, camera: np.ndarray, iterations: int = 15) -> np.ndarray:
    """Gauss-Newton on X and Y together (right perturbations; numerical Jacobian of twelve parameters)."""
    y = wrist[0] @ x @ pose.invert_transform(camera[0])
    eps = 1e-7

    def moved(delta):
        return _perturb(x, delta[:6]), _perturb(y, delta[6:])

    for _ in range(iterations):
        r0 = _station_residuals((x, y), wrist, camera)
        jac = np.column_stack([(_station_residuals(moved(eps * np.eye(12)[k]), wrist, camera) - r0) / eps
                               for k in range(12)])  # fmt: skip
        step, *_ = np.linalg.lstsq(jac, -r0, rcond=None)
        x, y = moved(step)
        if np.linalg.norm(step) < 1e-10:
            break
    return x


def solve_hand_eye(wrist: np.ndarray, camera: np.ndarray) -> HandEyeResult:
    """X (link_wrist_roll -> camera, metres) from matched wrist and camera poses; raises DegenerateMotion."""
    wrist, camera = np.asarray(wrist, float), np.asarray(camera, float)
    a, b = motion_pairs(wrist, camera)
    if len(a) < 2:
        raise DegenerateMotion(f"only {len(a)} pair(s) of stations rotate by {MIN_ROTATION_DEG:.0f} deg or more; "
                               "move the wrist through larger turns")  # fmt: skip
    spread = axis_spread_deg(a)
    if spread < MIN_AXIS_SPREAD_DEG:
        axis = pose.matrix_to_rotvec(
            a[np.argmax([np.linalg.norm(pose.matrix_to_rotvec(m[:3, :3])) for m in a])][:3, :3]
        )
        axis = np.round(axis / np.linalg.norm(axis), 2)
        raise DegenerateMotion(f"all rotations are about one axis ({axis.tolist()} in link_wrist_roll, spread "
                               f"{spread:.1f} deg < {MIN_AXIS_SPREAD_DEG:.0f}): the mount's offset along it cannot be "
                               "seen; add motions of another wrist joint")  # fmt: skip
    x = _refine(_park_martin(a, b), wrist, camera)
    res = _pair_residuals(x, a, b)
    rot = np.sqrt(np.mean(np.sum(res[:, :3] ** 2, axis=1)))
    trans = np.sqrt(np.mean(np.sum(res[:, 3:] ** 2, axis=1)))
    return HandEyeResult(x, float(np.degrees(rot)), float(trans * 1000.0), len(a), spread)
