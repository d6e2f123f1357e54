"""The simulated Stick: a free-floating gripper with the iPhone, driven by a scripted expert,
recording genuine ``.r3d`` files through ``stick_data``'s writer.

The gripper's wrist frame W is the Stretch's ``link_wrist_roll`` frame, the camera sits at
``hardware.DOBBE_MOUNT`` in W and the fingertips where the SG3 gripper's are, so the camera
sees the fingers as the robot's camera does (the reason Stick demos transfer to the robot).
A mocap body pulls the gripper through a stiff weld, so contacts push back physically.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from hardware import DOBBE_MOUNT, IPHONE_SIZE, IPhoneMount, iphone_fovy, phone_body_centre
from stick_data import pose
from stick_data.r3d import R3DWriter

from .render import RGBDCamera, camera_to_world, intrinsics
from .scene import MJCFParts, vec
from .tasks import Segment, Task

FPS = 30.0
SUBSTEPS = 20  # physics steps per 30 fps frame (TIMESTEP = 1/600 s)
FINGER_TRAVEL = 0.05  # metres each finger moves out from closed: opening 1.0 = 10 cm gap
FINGER_SQUEEZE = 0.025  # a closed command aims this far past closure, so the grip presses (~40 N)


def _quat_wxyz(r: np.ndarray) -> str:
    x, y, z, w = pose.matrix_to_quat(r)
    return vec((w, x, y, z))


def stick_parts(parts: MJCFParts, start: np.ndarray, fovy: float, mount: IPhoneMount = DOBBE_MOUNT) -> None:
    """Add the Stick (gripper, fingers, phone camera) and its mocap handle at ``start`` (W pose).
    ``fovy``: the iPhone camera's vertical field of view for the render size (``iphone_fovy``)."""
    cam = mount.transform()
    phone_centre = cam @ np.array([*phone_body_centre(), 1.0])  # the phone extends behind the lens
    half = [s / 2 for s in IPHONE_SIZE]
    p, q = vec(start[:3, 3]), _quat_wxyz(start[:3, :3])
    parts.worldbody.append(f"""    <body name="stick_target" mocap="true" pos="{p}" quat="{q}"/>
    <body name="stick" pos="{p}" quat="{q}" gravcomp="1">
      <freejoint name="stick_free"/>
      <inertial pos="0 0 0.12" mass="0.6" diaginertia="0.004 0.004 0.002"/>
      <geom name="stick_pole" type="capsule" fromto="0 0 -0.5 0 0 0.1" size="0.011" rgba="0.55 0.55 0.58 1" contype="0" conaffinity="0"/>
      <geom name="stick_palm" type="box" pos="0 0 0.16" size="0.03 0.014 0.028" rgba="0.12 0.12 0.13 1"/>
      <geom name="phone" type="box" pos="{vec(phone_centre[:3])}" quat="{_quat_wxyz(cam[:3, :3])}" size="{vec(half)}" rgba="0.05 0.05 0.06 1" contype="0" conaffinity="0"/>
      <camera name="iphone" pos="{vec(cam[:3, 3])}" quat="{_quat_wxyz(cam[:3, :3])}" fovy="{fovy:.4f}"/>
      <body name="finger_left" pos="0.004 0 0.19" gravcomp="1">
        <joint name="finger_left" type="slide" axis="1 0 0" range="0 {FINGER_TRAVEL}" damping="5" armature="0.01"/>
        <geom type="box" pos="0.004 0 0.02" size="0.004 0.012 0.024" rgba="0.15 0.15 0.16 1" friction="1.5"/>
        <geom name="tip_left" type="box" pos="0.003 0 0.048" size="0.005 0.012 0.007" rgba="0.75 0.35 0.2 1" friction="1.5"/>
      </body>
      <body name="finger_right" pos="-0.004 0 0.19" gravcomp="1">
        <joint name="finger_right" type="slide" axis="-1 0 0" range="0 {FINGER_TRAVEL}" damping="5" armature="0.01"/>
        <geom type="box" pos="-0.004 0 0.02" size="0.004 0.012 0.024" rgba="0.15 0.15 0.16 1" friction="1.5"/>
        <geom name="tip_right" type="box" pos="-0.003 0 0.048" size="0.005 0.012 0.007" rgba="0.75 0.35 0.2 1" friction="1.5"/>
      </body>
    </body>""")
    parts.equality.append('    <weld body1="stick_target" body2="stick" relpose="0 0 0 1 0 0 0" solref="0.01 1"/>')
    parts.contact += [
        '    <exclude body1="stick" body2="finger_left"/>',
        '    <exclude body1="stick" body2="finger_right"/>',
    ]
    for side in ("left", "right"):
        parts.actuators.append(
            f'    <position name="finger_{side}" joint="finger_{side}" kp="1500" kv="20" ctrlrange="{-FINGER_SQUEEZE} {FINGER_TRAVEL}"/>'
        )


def add_depth_faults(depth: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """LiDAR-like faults: range-dependent noise, a few holes (NaN, as on reflective or dark
    surfaces) and bleeding at depth edges; confidence drops where the depth is unreliable."""
    d = depth.astype(np.float32).copy()
    conf = np.full(d.shape, 2, np.uint8)
    d += rng.normal(0.0, 1.0, d.shape).astype(np.float32) * 0.004 * d * d
    edges = np.zeros(d.shape, bool)
    edges[:, 1:] |= np.abs(np.diff(depth, axis=1)) > 0.05
    edges[1:, :] |= np.abs(np.diff(depth, axis=0)) > 0.05
    conf[edges] = 1
    bleed = edges & (rng.random(d.shape) < 0.5)
    d[bleed] = np.roll(d, 1, axis=1)[bleed]
    rows, cols = d.shape
    for _ in range(int(rng.integers(0, 4))):
        r, c = int(rng.integers(0, rows)), int(rng.integers(0, cols))
        h, w = int(rng.integers(3, rows // 8)), int(rng.integers(3, cols // 8))
        d[r : r + h, c : c + w] = np.nan
        conf[r : r + h, c : c + w] = 0
    return d, conf


def min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s)


@dataclass
class DemoResult:
    success: bool
    frames: int
    path: Path | None
    final_state: float | None = None  # task-specific progress (e.g. drawer opening in metres)
    camera_poses: np.ndarray | None = None  # (N, 4, 4) simulated iPhone camera-to-world per frame


class StickSim:
    """One task scene with the Stick in it, ready to play scripted demonstrations."""

    def __init__(self, task: Task, start: np.ndarray, rgb_size: tuple[int, int] = (640, 480),
                 depth_size: tuple[int, int] = (256, 192), render: bool = True):  # fmt: skip
        self.task = task
        parts = task.parts()
        stick_parts(parts, start, iphone_fovy(*rgb_size))
        self.model = mujoco.MjModel.from_xml_string(parts.xml(f"{task.name}_stick"))
        self.data = mujoco.MjData(self.model)
        self._mocap = self.model.body("stick_target").mocapid[0]
        self._fingers = [self.model.actuator(f"finger_{s}").id for s in ("left", "right")]
        self._finger_q = [self.model.joint(f"finger_{s}").qposadr[0] for s in ("left", "right")]
        self.set_gripper(1.0)
        for i in self._finger_q:
            self.data.qpos[i] = FINGER_TRAVEL
        task.initialize(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        self.rgb_size, self.depth_size = rgb_size, depth_size
        self.camera = RGBDCamera(self.model, "iphone", rgb_size, depth_size, shadows=task.shadows) if render else None

    def close(self) -> None:
        if self.camera is not None:
            self.camera.close()

    def set_target(self, w_pose: np.ndarray) -> None:
        self.data.mocap_pos[self._mocap] = w_pose[:3, 3]
        x, y, z, w = pose.matrix_to_quat(w_pose[:3, :3])
        self.data.mocap_quat[self._mocap] = (w, x, y, z)

    def set_gripper(self, opening: float) -> None:
        g = float(np.clip(opening, 0.0, 1.0))
        self.data.ctrl[self._fingers] = g * FINGER_TRAVEL - (1.0 - g) * FINGER_SQUEEZE

    def gripper_opening(self) -> float:
        """Measured opening in [0, 1] (the ground truth recorded under metadata ``gripper``)."""
        q = self.data.qpos[self._finger_q]
        return float(np.clip(q.sum() / (2 * FINGER_TRAVEL), 0.0, 1.0))

    def stick_pose(self) -> np.ndarray:
        b = self.model.body("stick").id
        return pose.make_transform(self.data.xmat[b].reshape(3, 3), self.data.xpos[b])

    def camera_pose(self) -> np.ndarray:
        return camera_to_world(self.model, self.data, "iphone")

    def step_frame(self) -> None:
        mujoco.mj_step(self.model, self.data, nstep=SUBSTEPS)

    def frames(self, plan: list[Segment], start: np.ndarray):
        """Advance through the plan one 30 fps frame at a time; yields after each frame."""
        current, grip = start, self.gripper_opening()
        yield  # frame 0: the start
        for seg in plan:
            n = max(1, round(seg.duration * FPS))
            for k in range(1, n + 1):
                s = min_jerk(k / n)
                self.set_target(pose.interpolate_pose(current, seg.pose, s))
                self.set_gripper(grip + (seg.gripper - grip) * s)
                self.step_frame()
                yield
            current, grip = seg.pose, seg.gripper

    def play(self, plan: list[Segment], start: np.ndarray, out: str | os.PathLike | None = None,
             orientation: str = "landscape", jpeg_quality: int = 90,
             depth_faults: np.random.Generator | None = None) -> DemoResult:  # fmt: skip
        """Run a demonstration; with ``out``, record it to a ``.r3d`` (written only on success)."""
        self._faults = depth_faults
        writer = None
        if out is not None:
            writer = self._writer(Path(out), orientation, jpeg_quality)
        poses = []
        try:
            for _ in self.frames(plan, start):
                if writer is not None:
                    self._record(writer, len(poses), orientation)
                poses.append(self.camera_pose())
            ok = self.task.success(self.model, self.data)
            path = None
            if writer is not None:
                if ok:
                    path = writer.close()
                else:
                    writer.abort()
            progress = getattr(self.task, "opening", None)
            final = progress(self.model, self.data) if progress else None
            return DemoResult(ok, len(poses), path, final, np.stack(poses))
        except BaseException:
            if writer is not None:
                writer.abort()
            raise

    def _writer(self, out: Path, orientation: str, jpeg_quality: int) -> R3DWriter:
        if self.camera is None:
            raise ValueError("recording needs rendering (render=True)")
        w, h = self.rgb_size
        dw, dh = self.depth_size
        k = intrinsics(self.model, "iphone", w, h)
        if orientation == "portrait":  # the phone held upright stores frames rotated counter-clockwise
            k = np.array([[k[1, 1], 0, k[1, 2]], [0, k[0, 0], (w - 1) - k[0, 2]], [0, 0, 1.0]])
            w, h, dw, dh = h, w, dh, dw
        return R3DWriter(out, w, h, dw, dh, k, fps=FPS, jpeg_quality=jpeg_quality,
                         extra_metadata={"simulator": {"task": self.task.name, "seed": self.task.seed}})  # fmt: skip

    def _record(self, writer: R3DWriter, i: int, orientation: str) -> None:
        rgb, depth = self.camera.render(self.data)
        if self._faults is not None:
            depth, conf = add_depth_faults(depth, self._faults)
        else:
            conf = np.full(depth.shape, 2, np.uint8)
        c2w = self.camera_pose()
        if orientation == "portrait":
            rgb, depth, conf = (np.ascontiguousarray(np.rot90(a, 1)) for a in (rgb, depth, conf))
            c2w = c2w @ _PORTRAIT_CAMERA
        writer.add_frame(rgb, depth, c2w, confidence=conf, timestamp=i / FPS, gripper=self.gripper_opening())


# A portrait phone's ARKit camera frame is the landscape one turned 90 degrees about the optical
# axis: image x (right) of the upright phone is the landscape image's -y.
_PORTRAIT_CAMERA = pose.make_transform(np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3))
