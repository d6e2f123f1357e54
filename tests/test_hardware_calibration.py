"""The hand-eye solver on synthetic stations: exact without noise, within 2 mm / 0.5 deg with ARKit-like noise,
and refusing motion sets that rotate about one axis only."""

from __future__ import annotations

import numpy as np
import pytest

from hardware import DOBBE_MOUNT
from hardware.calibration import DegenerateMotion, angle_deg, solve_hand_eye, translation_mm
from stick_data import pose


def perturbed_mount(rng, mm=5.0, deg=3.0) -> np.ndarray:
    axis = rng.normal(size=3)
    rot = pose.rotvec_to_matrix(axis / np.linalg.norm(axis) * np.radians(deg))
    offset = rng.normal(size=3)
    return DOBBE_MOUNT.transform() @ pose.make_transform(rot, offset / np.linalg.norm(offset) * mm / 1000.0)


def stations(rng, n=10, axes=None, turn_deg=30.0) -> np.ndarray:
    """Wrist poses in the base frame: random turns about ``axes`` (default: all) and a few cm of travel."""
    out = []
    for _ in range(n):
        if axes is None:
            v = rng.normal(size=3)
        else:
            v = np.array(axes, float) * rng.choice([-1, 1])
        v = v / np.linalg.norm(v) * np.radians(rng.uniform(0.3, 1.0) * turn_deg)
        out.append(pose.make_transform(pose.rotvec_to_matrix(v), rng.uniform(-0.1, 0.1, 3) + [0.0, 0.4, 0.8]))
    return np.array(out)


def observe(wrist: np.ndarray, mount: np.ndarray, rng, noise_mm=0.0, noise_deg=0.0) -> np.ndarray:
    """What ARKit reports: camera poses in its own world frame (an arbitrary fixed frame), with noise."""
    world = pose.make_transform(pose.rotvec_to_matrix([0.3, -1.2, 0.5]), [1.0, -2.0, 0.3])
    out = []
    for w in wrist:
        c = world @ w @ mount
        if noise_deg:
            c[:3, :3] = c[:3, :3] @ pose.rotvec_to_matrix(rng.normal(scale=np.radians(noise_deg), size=3))
        if noise_mm:
            c[:3, 3] += rng.normal(scale=noise_mm / 1000.0, size=3)
        out.append(c)
    return np.array(out)


def test_exact_poses_give_the_mount_exactly():
    rng = np.random.default_rng(1)
    mount = perturbed_mount(rng)
    wrist = stations(rng)
    result = solve_hand_eye(wrist, observe(wrist, mount, rng))
    assert translation_mm(result.mount, mount) < 1e-6
    assert angle_deg(result.mount[:3, :3], mount[:3, :3]) < 1e-6
    assert result.rotation_residual_deg < 1e-6 and result.translation_residual_mm < 1e-6
    dist_mm, dist_deg = result.distance_from(DOBBE_MOUNT.transform())
    assert dist_mm == pytest.approx(5.0, abs=1e-6) and dist_deg == pytest.approx(3.0, abs=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_arkit_like_noise_is_recovered_within_2mm_and_half_a_degree(seed):
    rng = np.random.default_rng(100 + seed)
    mount = perturbed_mount(rng, mm=rng.uniform(3, 8), deg=rng.uniform(2, 5))
    wrist = stations(rng, n=12, turn_deg=45.0)
    # ARKit's jitter on a still phone averaged over a second at each station (what calibrate-mount records)
    result = solve_hand_eye(wrist, observe(wrist, mount, rng, noise_mm=0.5, noise_deg=0.1))
    assert translation_mm(result.mount, mount) < 2.0
    assert angle_deg(result.mount[:3, :3], mount[:3, :3]) < 0.5
    # the residual reports the noise: the order of the injected 0.5 mm / 0.1 deg, not zero and not wild
    assert 0.3 < result.translation_residual_mm < 3.0
    assert 0.05 < result.rotation_residual_deg < 0.4


def test_refinement_beats_the_closed_form_under_noise():
    from hardware.calibration import _park_martin, motion_pairs  # the closed form alone, before refinement

    errors_closed, errors_refined = [], []
    for seed in range(6):
        rng = np.random.default_rng(200 + seed)
        mount = perturbed_mount(rng)
        wrist = stations(rng, n=10)
        camera = observe(wrist, mount, rng, noise_mm=1.5, noise_deg=0.3)
        errors_closed.append(translation_mm(_park_martin(*motion_pairs(wrist, camera)), mount))
        errors_refined.append(translation_mm(solve_hand_eye(wrist, camera).mount, mount))
    assert np.mean(errors_refined) < np.mean(errors_closed)


def test_rotations_about_one_axis_only_are_refused_with_the_reason():
    rng = np.random.default_rng(3)
    wrist = stations(rng, axes=(0, 0, 1))  # wrist roll only
    with pytest.raises(DegenerateMotion, match=r"all rotations are about one axis \(\[0\.0, 0\.0, [-]?1\.0\]"):
        solve_hand_eye(wrist, observe(wrist, DOBBE_MOUNT.transform(), rng))


def test_too_little_rotation_is_refused():
    rng = np.random.default_rng(4)
    wrist = stations(rng, turn_deg=2.0)
    with pytest.raises(DegenerateMotion, match="rotate by 5 deg or more"):
        solve_hand_eye(wrist, observe(wrist, DOBBE_MOUNT.transform(), rng))


def test_mismatched_inputs_are_an_error():
    rng = np.random.default_rng(5)
    wrist = stations(rng)
    with pytest.raises(ValueError, match="10 wrist poses but 9 camera poses"):
        solve_hand_eye(wrist, observe(wrist, DOBBE_MOUNT.transform(), rng)[:9])
