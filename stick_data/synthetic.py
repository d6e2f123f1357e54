"""Synthetic Stick recordings: real ``.r3d`` files with known ground truth, made without a phone.

Used by tests, benchmarks and the stage-1 demo until the MuJoCo simulated Stick (``sim``)
exists, and kept afterwards for fast, exact tests: the camera path, the gripper opening and the
landscape depth are known, so every conversion step can be checked against them. The image is
a textured wall seen by a moving camera, with two dark gripper fingers at the bottom whose gap
follows the gripper opening (what the gripper labeler learns to read).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from . import pose
from .r3d import R3DWriter


@dataclass
class SyntheticRecording:
    path: Path
    camera_to_world: np.ndarray  # (N, 4, 4), ARKit convention, as stored in the file
    gripper: np.ndarray  # (N,)
    depth: np.ndarray  # (N, rows, cols) float32 landscape depth as the reader must return it
    orientation: str


def gripper_schedule(n: int) -> np.ndarray:
    """Open, close around 40 % of the demo, hold, reopen near the end (like a grasp-and-pull)."""
    t = np.linspace(0.0, 1.0, n)
    close = 1.0 / (1.0 + np.exp(-(t - 0.4) * 40))
    reopen = 1.0 / (1.0 + np.exp(-(t - 0.9) * 40))
    return np.clip(1.0 - 0.85 * close + 0.85 * reopen, 0.0, 1.0)


def camera_path(n: int, rng: np.random.Generator) -> np.ndarray:
    """A smooth approach-and-pull path: forward (ARKit -z), sideways drift, small rotations."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    start = rng.uniform(-0.2, 0.2, 3)
    forward = np.where(t < 0.5, -0.4 * t / 0.5, -0.4 + 0.3 * (t - 0.5) / 0.5)[:, 0]
    drift = rng.uniform(-0.1, 0.1, 2)
    xyz = np.stack([start[0] + drift[0] * t[:, 0], start[1] + drift[1] * t[:, 0], start[2] + forward], axis=1)
    rv_amp = rng.uniform(-0.15, 0.15, 3)
    rotvec = rv_amp[None, :] * np.sin(np.pi * t)
    return pose.make_transform(pose.rotvec_to_matrix(rotvec), xyz)


def draw_fingers(rgb: np.ndarray, opening: float) -> None:
    """Two dark fingers rising from the bottom edge; their gap grows with ``opening``."""
    h, w = rgb.shape[:2]
    cx, half_gap = w // 2, int(w * (0.04 + 0.16 * opening))
    fw, top = max(2, w // 16), int(h * 0.72)
    for x0 in (cx - half_gap - fw, cx + half_gap):
        cv2.rectangle(rgb, (x0, top), (x0 + fw, h - 1), (30, 30, 35), thickness=-1)
        cv2.rectangle(rgb, (x0, top), (x0 + fw, top + fw // 2), (200, 60, 40), thickness=-1)


def make_recording(path: str | os.PathLike, n_frames: int = 60, orientation: str = "landscape",
                   rgb_size: tuple[int, int] = (1280, 720), depth_size: tuple[int, int] = (256, 192),
                   seed: int = 0, confidence: bool = True, gripper_in_metadata: bool = True,
                   jpeg_quality: int = 90, fps: float = 30.0) -> SyntheticRecording:  # fmt: skip
    """Write a synthetic ``.r3d``. Sizes are landscape ``(width, height)``; a portrait file stores
    them transposed, with content rotated so that reading it back yields the landscape truth."""
    rng = np.random.default_rng(seed)
    lw, lh = rgb_size
    dlw, dlh = depth_size
    portrait = orientation == "portrait"
    if orientation not in ("portrait", "landscape"):
        raise ValueError(f"orientation must be portrait or landscape, got {orientation!r}")
    c2w = camera_path(n_frames, rng)
    grip = gripper_schedule(n_frames)

    texture = cv2.resize(rng.integers(0, 256, (24, 40, 3), dtype=np.uint8), (lw * 2, lh * 2),
                         interpolation=cv2.INTER_CUBIC)  # fmt: skip
    for _ in range(12):
        c = (int(rng.integers(0, lw * 2)), int(rng.integers(0, lh * 2)))
        cv2.circle(texture, c, int(rng.integers(lh // 20, lh // 4)), tuple(int(v) for v in rng.integers(0, 256, 3)), -1)
    fx = 0.8 * lw
    k_land = np.array([[fx, 0, (lw - 1) / 2], [0, fx, (lh - 1) / 2], [0, 0, 1.0]])
    if portrait:  # inverse of the reader's rotation: portrait K such that rotating gives k_land
        k_file = np.array([[fx, 0, (lh - 1) / 2], [0, fx, (lw - 1) / 2], [0, 0, 1.0]])
        size = dict(width=lh, height=lw, depth_width=dlh, depth_height=dlw)
    else:
        k_file = k_land
        size = dict(width=lw, height=lh, depth_width=dlw, depth_height=dlh)

    yy, xx = np.mgrid[0:dlh, 0:dlw].astype(np.float32)
    depths = []
    with R3DWriter(path, intrinsics=k_file, fps=fps, jpeg_quality=jpeg_quality, **size) as writer:
        for i in range(n_frames):
            x, y, z = c2w[i, :3, 3]
            ox = int(np.clip(lw / 2 + x * lw, 0, lw - 1))
            oy = int(np.clip(lh / 2 - y * lh, 0, lh - 1))
            rgb = np.ascontiguousarray(texture[oy : oy + lh, ox : ox + lw])
            draw_fingers(rgb, grip[i])
            d = (1.2 + z + 0.3 * xx / dlw + 0.1 * yy / dlh).astype(np.float32)
            d[dlh // 3 : dlh // 3 + 8, dlw // 2 : dlw // 2 + 12] = np.nan  # a reflective hole
            d[0, 0] = 0.0
            conf = np.full((dlh, dlw), 2, np.uint8)
            conf[np.isnan(d)] = 0
            depths.append(d)
            if portrait:  # store rotated counter-clockwise; the reader rotates clockwise
                rgb, d, conf = (np.ascontiguousarray(np.rot90(a, 1)) for a in (rgb, d, conf))
            writer.add_frame(rgb, d, c2w[i], confidence=conf if confidence else None,
                             gripper=grip[i] if gripper_in_metadata else None)  # fmt: skip
    return SyntheticRecording(Path(path), c2w, grip, np.stack(depths), orientation)
