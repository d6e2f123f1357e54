"""The simulated Stick: a free-floating gripper with the iPhone, driven by a scripted expert,
recording genuine ``.r3d`` files through ``stick_data``'s writer.

The gripper's wrist frame W is the Stretch's ``link_wrist_roll`` frame and the camera sits at
``hardware.DOBBE_MOUNT`` in W. The fingers are the robot's SG3 fingers, taken from the MuJoCo Stretch
(``sim.stretch``, built from Hello Robot's URDF): the same finger and fingertip meshes, on hinges at the
same pose in W with the same axes and ``GRIPPER_RANGE``. So the camera sees them exactly as the robot's
camera sees its own (the real Stick's tips are made to match the robot's, which is why demos transfer);
``tests/test_sim_stick.py`` compares finger pixels of both cameras. An opening o in [0, 1] is the finger
angle ``o * GRIPPER_RANGE[1]``, and ``set_gripper`` commands angles over ``GRIPPER_CTRL_RANGE`` as the
robot's gripper servo is commanded. Collision: the robot's, pads included (``sim.stretch.model.PAD_COLLISION``,
stiff contacts), with a squeeze matched to the robot's servo (``FINGER_FORCE``), so a grasp looks the same
to both cameras. A mocap body pulls the gripper through a stiff weld, so contacts push back physically.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from hardware import DOBBE_MOUNT, IPHONE_SIZE, IPhoneMount, iphone_fovy, phone_body_pose
from stick_data import pose
from stick_data.image import to_portrait_intrinsics, to_portrait_plane
from stick_data.r3d import R3DWriter

from .render import RENDER_IN_CAMERA_LINK, RGBDCamera, camera_link_to_world, intrinsics
from .scene import MJCFParts, vec
from .stretch import stretch_spec
from .stretch.model import GRIPPER_CTRL_RANGE, GRIPPER_RANGE, SERVOS
from .tasks import Segment, Task

FPS = 30.0
SUBSTEPS = 20  # physics steps per 30 fps frame (TIMESTEP = 1/600 s)
SIDES = ("left", "right")
# The trigger is squeezed as hard as the robot's gripper servo squeezes: harder, the pads would sink deeper
# and close further around an object than the robot's fingers ever do, and a policy would meet grasps on the
# robot that it never saw in the demos (with the original 37 N the Stick closed to 0.027 rad on the 4 cm
# block, the robot to 0.11, and the pick_place policy stalled after every grasp). Each Stick finger has its
# own actuator while the robot's servo drives one finger and a coupling the other, so the per-finger limit
# is set by measurement: both close to ~0.084 rad on the pick_place block (tests/test_sim_stick.py).
FINGER_KP = SERVOS["gripper"].kp  # N m/rad, stiff up to the force limit
FINGER_FORCE = 8.0  # N m per finger (the robot's servo: 6 N m for the pair)
# A small palm between the finger hinges (where the SG3 body is on the robot), out of the camera's view, so
# it hides no more of the fingers than the robot's gripper body does; centre and half sizes in W, metres.
PALM_POS, PALM_HALF = (0.0, 0.0, 0.04), (0.02, 0.015, 0.02)
_SG3 = "sg3/"  # name prefix of what is attached from the robot spec


def _quat_wxyz(r: np.ndarray) -> str:
    x, y, z, w = pose.matrix_to_quat(r)
    return vec((w, x, y, z))


def stick_parts(parts: MJCFParts, start: np.ndarray, fovy: float, mount: IPhoneMount = DOBBE_MOUNT) -> None:
    """Add the Stick's body (pole, palm, phone, camera; fingers come from ``stick_spec``) and its mocap handle
    at ``start`` (W pose). ``fovy``: the iPhone camera's vertical field of view for the render size."""
    link = mount.transform()
    cam = link @ RENDER_IN_CAMERA_LINK  # renders the upright landscape view
    body = link @ phone_body_pose()  # the phone lies in landscape behind its lens
    half = [s / 2 for s in IPHONE_SIZE]
    p, q = vec(start[:3, 3]), _quat_wxyz(start[:3, :3])
    parts.worldbody.append(f"""    <body name="stick_target" mocap="true" pos="{p}" quat="{q}"/>
    <body name="stick" pos="{p}" quat="{q}" gravcomp="1">
      <freejoint name="stick_free"/>
      <inertial pos="0 0 0.12" mass="0.6" diaginertia="0.004 0.004 0.002"/>
      <geom name="stick_pole" type="capsule" fromto="0 0 -0.5 0 0 0.02" size="0.011" rgba="0.55 0.55 0.58 1" contype="0" conaffinity="0"/>
      <geom name="stick_palm" type="box" pos="{vec(PALM_POS)}" size="{vec(PALM_HALF)}" rgba="0.12 0.12 0.13 1"/>
      <geom name="phone" type="box" pos="{vec(body[:3, 3])}" quat="{_quat_wxyz(body[:3, :3])}" size="{vec(half)}" rgba="0.05 0.05 0.06 1" contype="0" conaffinity="0"/>
      <camera name="iphone" pos="{vec(cam[:3, 3])}" quat="{_quat_wxyz(cam[:3, :3])}" fovy="{fovy:.4f}"/>
    </body>""")
    parts.equality.append('    <weld body1="stick_target" body2="stick" relpose="0 0 0 1 0 0 0" solref="0.01 1"/>')


def stick_spec(parts: MJCFParts, start: np.ndarray, fovy: float, mount: IPhoneMount = DOBBE_MOUNT,
               name: str = "stick") -> mujoco.MjSpec:  # fmt: skip
    """The scene of ``parts`` with the Stick at ``start``, its fingers the SG3's (see ``attach_sg3_fingers``)."""
    stick_parts(parts, start, fovy, mount)
    spec = mujoco.MjSpec.from_string(parts.xml(name))
    attach_sg3_fingers(spec, spec.body("stick"))
    return spec


def attach_sg3_fingers(spec: mujoco.MjSpec, body: mujoco.MjsBody) -> None:
    """Mount the Stretch's SG3 finger bodies on ``body`` (a W frame) at their pose on ``link_wrist_roll``.

    They are taken from ``sim.stretch.stretch_spec()``, so the meshes, hinge axes, ``GRIPPER_RANGE`` limits
    and finger collision geoms are the robot's. Bodies and joints are renamed ``finger_{side}``; each finger
    gets its own position actuator over ``GRIPPER_CTRL_RANGE`` with the robot servo's gain and the force limit
    ``FINGER_FORCE`` (the fingers close independently around an object).
    """
    robot = stretch_spec()
    for element in [*robot.actuators, *robot.equalities, *robot.tendons]:  # only the bodies are wanted
        robot.delete(element)
    for side in SIDES:
        finger = robot.body(f"link_gripper_finger_{side}")
        pos, quat = _frame_pose(finger)  # fused into link_wrist_roll, the finger sits in a frame of it
        body.add_frame(pos=pos, quat=quat).attach_body(finger, _SG3, "")
        spec.body(f"{_SG3}link_gripper_finger_{side}").name = f"finger_{side}"
        joint = spec.joint(f"{_SG3}joint_gripper_finger_{side}")
        joint.name = f"finger_{side}"
        spec.add_exclude(bodyname1=body.name, bodyname2=f"finger_{side}")
        act = spec.add_actuator(name=f"finger_{side}", target=f"finger_{side}", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=FINGER_KP, dampratio=1.0)
        act.ctrlrange, act.ctrllimited = GRIPPER_CTRL_RANGE, True
        act.forcerange, act.forcelimited = (-FINGER_FORCE, FINGER_FORCE), True
    used = {geom.meshname for geom in spec.geoms}
    for mesh in list(spec.meshes):  # attaching copies every robot mesh; compile only the fingers'
        if mesh.name.startswith(_SG3) and mesh.name not in used:
            spec.delete(mesh)


def _frame_pose(body: mujoco.MjsBody) -> tuple[np.ndarray, np.ndarray]:
    """Pose (pos, wxyz quat) in its parent body of the chain of frames that ``body`` sits in."""
    pos, quat = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    frame = body.frame
    while frame is not None:
        outer_pos, outer_quat = np.zeros(3), np.zeros(4)
        mujoco.mju_mulPose(outer_pos, outer_quat, np.asarray(frame.pos), np.asarray(frame.quat), pos, quat)
        pos, quat, frame = outer_pos, outer_quat, frame.frame
    return pos, quat


def add_depth_faults(
    depth: np.ndarray, rng: np.random.Generator, severity: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """LiDAR-like faults: range-dependent noise, a few holes (NaN, as on reflective or dark
    surfaces) and bleeding at depth edges; confidence drops where the depth is unreliable. ``severity``
    scales the noise, the share of bleeding edge pixels and the number of holes (1: up to 3)."""
    d = depth.astype(np.float32).copy()
    conf = np.full(d.shape, 2, np.uint8)
    d += rng.normal(0.0, 1.0, d.shape).astype(np.float32) * 0.004 * severity * d * d
    edges = np.zeros(d.shape, bool)
    edges[:, 1:] |= np.abs(np.diff(depth, axis=1)) > 0.05
    edges[1:, :] |= np.abs(np.diff(depth, axis=0)) > 0.05
    conf[edges] = 1
    bleed = edges & (rng.random(d.shape) < 0.5 * min(severity, 2.0))
    d[bleed] = np.roll(d, 1, axis=1)[bleed]
    rows, cols = d.shape
    for _ in range(int(rng.integers(0, max(1, round(4 * severity))))):
        r, c = int(rng.integers(0, rows)), int(rng.integers(0, cols))
        h, w = int(rng.integers(3, rows // 8)), int(rng.integers(3, cols // 8))
        d[r : r + h, c : c + w] = np.nan
        conf[r : r + h, c : c + w] = 0
    return d, conf


def reflective_depth(depth: np.ndarray, rng: np.random.Generator, severity: float = 1.0) -> np.ndarray:
    """A shiny fixture front: the LiDAR sees the reflected room, 0.3-1 m too far (times ``severity``), over the
    middle of the view (the paper's failure on reflective surfaces)."""
    d = depth.copy()
    rows, cols = d.shape
    r0, c0 = int(rng.integers(rows // 6, rows // 3)), int(rng.integers(cols // 6, cols // 3))
    d[r0 : rows - r0, c0 : cols - c0] += rng.uniform(0.3, 1.0) * severity
    return d


def scene_metadata(task: Task) -> dict:
    """What a recording says about its scene: the task and its scene seed, or the task and its numbered home (no
    scene seed then: provenance reads a seed as the scene a policy is evaluated in, and a home is not one)."""
    if task.home is None:
        return {"task": task.name, "seed": task.seed}
    return {"task": task.name, "home": task.home.number}


def min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s)


def gripper_command(opening: float) -> float:
    """Finger angle command (rad) for a Stick gripper command in [0, 1]: linear over the robot's
    ``GRIPPER_CTRL_RANGE``, so 1 is fully open and 0 aims past closure (a grasp presses)."""
    g = float(np.clip(opening, 0.0, 1.0))
    lo, hi = GRIPPER_CTRL_RANGE
    return lo + g * (hi - lo)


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
        self.model = stick_spec(task.parts(), start, iphone_fovy(*rgb_size), name=f"{task.name}_stick").compile()
        self.data = mujoco.MjData(self.model)
        self._mocap = self.model.body("stick_target").mocapid[0]
        self._fingers = [self.model.actuator(f"finger_{s}").id for s in SIDES]
        self._finger_q = [self.model.joint(f"finger_{s}").qposadr[0] for s in SIDES]
        self.set_gripper(1.0)
        for i in self._finger_q:
            self.data.qpos[i] = GRIPPER_RANGE[1]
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
        """Command both fingers: ``gripper_command(opening)`` rad, as the robot's ``gripper`` servo target."""
        self.data.ctrl[self._fingers] = gripper_command(opening)

    def gripper_opening(self) -> float:
        """Measured opening in [0, 1]: the mean finger angle over ``GRIPPER_RANGE`` (the ground truth recorded
        under metadata ``gripper``; the robot's finger joint at ``opening * GRIPPER_RANGE[1]`` looks the same)."""
        q = float(np.mean(self.data.qpos[self._finger_q]))
        return float(np.clip((q - GRIPPER_RANGE[0]) / (GRIPPER_RANGE[1] - GRIPPER_RANGE[0]), 0.0, 1.0))

    def stick_pose(self) -> np.ndarray:
        b = self.model.body("stick").id
        return pose.make_transform(self.data.xmat[b].reshape(3, 3), self.data.xpos[b])

    def camera_pose(self) -> np.ndarray:
        """The phone's camera link S in the world (where the robot's URDF puts its camera)."""
        return camera_link_to_world(self.model, self.data, "iphone")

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
             depth_faults: np.random.Generator | None = None, keep_failures: bool = False) -> DemoResult:  # fmt: skip
        """Run a demonstration; with ``out``, record it to a ``.r3d``, written only on success unless
        ``keep_failures`` (a recording to look at rather than to learn from)."""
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
                if ok or keep_failures:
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
        """A file as each app version writes the landscape hold: >= 1.10.1 ``landscape`` (upright frames, poses
        in N), <= 1.10 ``portrait`` (frames turned counter-clockwise, poses in S)."""
        if self.camera is None:
            raise ValueError("recording needs rendering (render=True)")
        pose.file_frame_in_camera_link(orientation)  # refused before a file is opened
        w, h = self.rgb_size
        dw, dh = self.depth_size
        k = intrinsics(self.model, "iphone", w, h)
        if orientation == "portrait":
            k = to_portrait_intrinsics(k, w)
            w, h, dw, dh = h, w, dh, dw
        return R3DWriter(out, w, h, dw, dh, k, fps=FPS, jpeg_quality=jpeg_quality,
                         extra_metadata={"simulator": scene_metadata(self.task)})  # fmt: skip

    def _record(self, writer: R3DWriter, i: int, orientation: str) -> None:
        rgb, depth = self.camera.render(self.data)
        if self._faults is not None:
            depth, conf = add_depth_faults(depth, self._faults)
        else:
            conf = np.full(depth.shape, 2, np.uint8)
        c2w = pose.camera_link_to_file_pose(self.camera_pose(), orientation)
        if orientation == "portrait":
            rgb, depth, conf = (to_portrait_plane(a) for a in (rgb, depth, conf))
        writer.add_frame(rgb, depth, c2w, confidence=conf, timestamp=i / FPS, gripper=self.gripper_opening())
