"""MuJoCo model of the Hello Robot Stretch SE3 with the dex wrist, built from the URDF that
``hello-robot-stretch-urdf`` installs (one source of truth: no converted model is committed) and the
description in :mod:`hardware.stretch` (joints, limits, gripper range).

The iPhone camera sits on the wrist at the pose of :mod:`hardware.iphone_mount`, so what the simulated
robot sees is what the simulated Stick records. See ``sim/stretch/README.md`` for the edits and gains.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from itertools import pairwise

import mujoco
import numpy as np

from hardware import DOBBE_MOUNT, IPHONE_SIZE, IPhoneMount, iphone_fovy, phone_body_pose
from hardware.stretch import (
    ARM_JOINTS,
    BASE_X_RANGE,
    COMMAND_JOINTS,
    FINGER_JOINTS,
    GRIPPER_CTRL_RANGE,
    GRIPPER_RANGE,
    StretchJointState,
    command_values,
)
from hardware.stretch.urdf import urdf_path
from sim.render import RENDER_IN_CAMERA_LINK, camera_link_to_world

ROOT_BODY = "stretch_base"
CAMERA = "iphone"

# The robot's description (joints, limits, gripper range, state) is ``hardware.stretch``; the model's
# actuators carry its command names.
ACTUATORS = tuple(COMMAND_JOINTS)
JOINTS = tuple(joint for joints in COMMAND_JOINTS.values() for joint in joints)
ARM_TENDON = "arm_extension"
FINGERTIP_SITES = ("fingertip_right", "fingertip_left")
FINGERTIP_LINKS = ("link_gripper_fingertip_right", "link_gripper_fingertip_left")
GRASP_SITE = "grasp_center"

PASSIVE_JOINTS = ("joint_right_wheel", "joint_left_wheel", "joint_head_pan", "joint_head_tilt")
# Collision meshes dropped: the wheels and caster (the base slides, it does not roll) and the stickers,
# speaker and IMU, whose "collision" is their detailed visual mesh.
NO_COLLISION_LINKS = (
    "link_right_wheel",
    "link_left_wheel",
    "caster_link",
    "respeaker_base",
    "base_imu",
    "link_aruco_right_base",
    "link_aruco_left_base",
    "link_aruco_shoulder",
    "link_aruco_top_wrist",
    "link_aruco_inner_wrist",
    "link_aruco_fingertip_right",
    "link_aruco_fingertip_left",
)
# Nothing is removed: the Stretch 3 mount variant (hardware.design) keeps the SG3's D405 out of the phone's view.
REMOVED_LINKS: tuple[str, ...] = ()
CONVEX_MESH_LINKS = ("link_gripper_s3_body",)  # its 46-vertex hull is kept; other collision meshes become boxes
BASE_CLEARANCE = 0.015  # lift the base's collision box off the floor: the base slides, so floor contact would brake it
FINGERTIP_FRICTION = (1.5, 0.02, 0.0001)  # sliding, torsional, rolling; a grasped handle must not slip
# The SG3 pads are rubber discs ~4 cm across. The box the compiler fits to each pad mesh has corners 6 mm
# outside the rubber that catch edges (a rocker switch's top edge), so a pad collides as the ellipsoid
# fitted to the same mesh (inscribed in that box), on the robot and on the Stick alike.
PAD_COLLISION = mujoco.mjtGeom.mjGEOM_ELLIPSOID
# Stiff pad contacts: at the default softness a squeeze sinks the pads ~1 cm into what they hold, which
# the camera sees (the Stick's and the robot's grasps must look alike whatever squeezes them).
PAD_SOLREF = (0.004, 1.0)  # time constant >= 2 physics steps (TIMESTEP 1/600 s)
PAD_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
FINGER_LIMIT_SOLREF = (0.005, 1.0)  # stiff closure limit: a squeeze in free space stops where the pads touch
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1  # collides with default scene geoms (contype 1), never with itself
# MuJoCo renders groups 0-2 by default, so collision boxes stay hidden. Everything up to the wrist yaw (base,
# mast, head, lift, arm: ~85 % of the robot's triangles, behind the iPhone unless the wrist turns back) gets
# its own group, which a renderer may hide for the iPhone view: much faster on a software renderer.
BODY_VISUAL_GROUP, VISUAL_GROUP, COLLISION_GROUP = 1, 2, 3


IPHONE_FOVY_DEG = iphone_fovy(1280, 720)  # landscape 16:9 video: ~40.9 degrees


@dataclass(frozen=True)
class Servo:
    """One position servo: its setpoint slews toward the command at ``speed``, then a critically damped
    PD (``dampratio=1`` at the compiled inertia) tracks it, like the real robot's speed-limited moves."""

    kp: float
    speed: float  # setpoint slew rate (m/s or rad/s)
    force: float  # symmetric force (N) or torque (N m) limit, within the URDF's effort (100; 1000 for the base)
    armature: float  # reflected rotor inertia added to the joint(s): keeps light links stable
    damping: float = 0.0  # passive joint damping


SERVOS: dict[str, Servo] = {
    "base_x": Servo(kp=20000.0, speed=0.3, force=1000.0, armature=1.0, damping=50.0),
    "lift": Servo(kp=8000.0, speed=0.2, force=100.0, armature=0.5, damping=20.0),
    "arm": Servo(kp=4000.0, speed=0.2, force=100.0, armature=0.1, damping=10.0),
    "wrist_yaw": Servo(kp=60.0, speed=1.5, force=8.0, armature=0.02, damping=0.1),
    "wrist_pitch": Servo(kp=60.0, speed=1.5, force=8.0, armature=0.02, damping=0.1),
    "wrist_roll": Servo(kp=30.0, speed=1.5, force=5.0, armature=0.01, damping=0.05),
    # ~30 N at the pads: enough to pull a drawer by its handle without the bar slipping out of the pads.
    "gripper": Servo(kp=75.0, speed=1.0, force=6.0, armature=0.005, damping=0.02),
}


@lru_cache(maxsize=1)
def _urdf_xml() -> str:
    """The URDF with the edits MuJoCo needs (mesh dir, no ``.dae`` visual), finger limits and the base joint.

    ``stretch_base`` is where the base stands when ``joint_base_x`` is 0; ``base_link`` slides along its x.
    """
    path = urdf_path()
    root = ET.fromstring(path.read_text())
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is not None and mesh.get("filename", "").endswith(".dae"):
                link.remove(visual)
    for joint in root.findall("joint"):
        if joint.get("name") in FINGER_JOINTS:  # the URDF's 0..0 would leave them unlimited
            joint.find("limit").attrib.update(lower=str(GRIPPER_RANGE[0]), upper=str(GRIPPER_RANGE[1]))
    compiler = ET.SubElement(ET.SubElement(root, "mujoco"), "compiler")
    compiler.attrib.update(
        meshdir=str(path.parent / "meshes"),
        strippath="true",
        discardvisual="false",
        fusestatic="false",
        balanceinertia="true",
    )
    ET.SubElement(root, "link", name=ROOT_BODY)
    joint = ET.SubElement(root, "joint", name="joint_base_x", type="prismatic")
    ET.SubElement(joint, "parent", link=ROOT_BODY)
    ET.SubElement(joint, "child", link="base_link")
    ET.SubElement(joint, "axis", xyz="1 0 0")
    limit = {"lower": str(BASE_X_RANGE[0]), "upper": str(BASE_X_RANGE[1]), "effort": str(SERVOS["base_x"].force)}
    ET.SubElement(joint, "limit", limit, velocity="1")
    return ET.tostring(root, encoding="unicode")


def _edit_geoms(spec: mujoco.MjSpec) -> None:
    """Visual meshes never collide and are grouped for rendering; collision meshes become boxes (except the
    gripper body's hull) that collide with the scene only; the D405 goes."""
    wrist = {body.name for body in _subtree(spec.body("link_wrist_yaw"))}
    for geom in spec.geoms:
        link = geom.parent.name
        if link in REMOVED_LINKS:
            spec.delete(geom)
            continue
        if geom.contype == 0 and geom.conaffinity == 0:
            geom.group = VISUAL_GROUP if link in wrist else BODY_VISUAL_GROUP
            continue
        if link in NO_COLLISION_LINKS or geom.type != mujoco.mjtGeom.mjGEOM_MESH:
            spec.delete(geom)
            continue
        if link not in CONVEX_MESH_LINKS:
            geom.type = mujoco.mjtGeom.mjGEOM_BOX  # fitted to the mesh by the compiler
        if link == "base_link":
            geom.pos = geom.pos + np.array([0.0, 0.0, BASE_CLEARANCE])
        if link.startswith("link_gripper_fingertip"):
            geom.type, geom.friction, geom.condim = PAD_COLLISION, FINGERTIP_FRICTION, 4
            geom.solref, geom.solimp = PAD_SOLREF, PAD_SOLIMP
        geom.contype, geom.conaffinity, geom.group = ROBOT_CONTYPE, ROBOT_CONAFFINITY, COLLISION_GROUP


def _drop_unused_meshes(spec: mujoco.MjSpec) -> None:
    used = {geom.meshname for geom in spec.geoms}
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            spec.delete(mesh)


def _subtree(body: mujoco.MjsBody) -> list[mujoco.MjsBody]:
    return [body, *body.find_all(mujoco.mjtObj.mjOBJ_BODY)]


def _couple(spec: mujoco.MjSpec, leader: str, follower: str) -> None:
    """Equality constraint ``follower == leader`` (telescoping segments, mirrored fingers)."""
    spec.add_equality(
        type=mujoco.mjtEq.mjEQ_JOINT,
        objtype=mujoco.mjtObj.mjOBJ_JOINT,
        name1=follower,
        name2=leader,
        data=np.r_[0.0, 1.0, np.zeros(10)],
    )


def _add_actuators(spec: mujoco.MjSpec) -> None:
    """Position servos; the arm servo pulls a fixed tendon (sum of the 4 segments) kept even by equalities."""
    tendon = spec.add_tendon(name=ARM_TENDON)
    for joint in ARM_JOINTS:
        tendon.wrap_joint(joint, 1.0)
    for leader, follower in pairwise(ARM_JOINTS):
        _couple(spec, leader, follower)
    _couple(spec, *FINGER_JOINTS)
    for name, joints in COMMAND_JOINTS.items():
        target, ctrlrange = joints[0], tuple(spec.joint(joints[0]).range)
        if name == "arm":
            target, ctrlrange = ARM_TENDON, (0.0, sum(spec.joint(j).range[1] for j in joints))
        elif name == "gripper":
            ctrlrange = GRIPPER_CTRL_RANGE
        servo = SERVOS[name]
        trn = mujoco.mjtTrn.mjTRN_TENDON if name == "arm" else mujoco.mjtTrn.mjTRN_JOINT
        act = spec.add_actuator(name=name, target=target, trntype=trn)
        act.set_to_pid(kp=servo.kp, dampratio=1.0, slewmax=servo.speed, ctrlspec=mujoco.mjtCtrlInput.mjINPUT_POS)
        act.ctrlrange, act.ctrllimited = ctrlrange, True
        act.forcerange, act.forcelimited = (-servo.force, servo.force), True
        for joint in joints:
            if name == "gripper":
                spec.joint(joint).solref_limit = FINGER_LIMIT_SOLREF
            spec.joint(joint).armature = servo.armature
            spec.joint(joint).damping = [servo.damping, 0.0, 0.0]  # linear term; the rest is polynomial


def _quat(r: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(r, dtype=np.float64).flatten())
    return q


def _add_iphone(spec: mujoco.MjSpec, mount: IPhoneMount, fovy: float) -> None:
    """A frame at the mount's camera link S; in it, the camera turned to render the upright landscape view
    (``RENDER_IN_CAMERA_LINK``) and the phone's body lying in landscape behind the lens."""
    link = spec.body(mount.parent_link)
    frame = link.add_frame(pos=list(mount.xyz), quat=_quat(mount.rotation()))
    frame.add_camera(name=CAMERA, fovy=fovy, quat=_quat(RENDER_IN_CAMERA_LINK[:3, :3]))
    length, width, thickness = IPHONE_SIZE
    body = phone_body_pose()
    frame.add_geom(
        name="iphone_body",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[length / 2, width / 2, thickness / 2],
        pos=body[:3, 3],
        quat=_quat(body[:3, :3]),
        rgba=[0.12, 0.12, 0.14, 1.0],
        contype=0,
        conaffinity=0,
        group=VISUAL_GROUP,
        mass=0.0,
    )


def _add_sites(spec: mujoco.MjSpec) -> None:
    """Frames others need by name: the grasp centre and the fingertip pads (the camera must see them)."""
    spec.body("link_grasp_center").add_site(name=GRASP_SITE)
    for site, link in zip(FINGERTIP_SITES, FINGERTIP_LINKS, strict=True):
        body = spec.body(link)
        body.add_site(name=site, pos=body.ipos, size=[0.005, 0.005, 0.005])  # the pad's centre of mass


def set_physics_options(spec: mujoco.MjSpec, timestep: float = 0.002) -> None:
    """Apply the physics the gains and grasps were tuned for to a (scene) spec.

    The robot spec authors no options: on attachment MuJoCo keeps the parent's options anyway.
    """
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0


def stretch_spec(mount: IPhoneMount = DOBBE_MOUNT, fovy: float = IPHONE_FOVY_DEG) -> mujoco.MjSpec:
    """A fresh spec of the robot alone, rooted at body ``stretch_base``, ready to attach into a scene.

    Fresh on every call (a copy of a cached build): MuJoCo moves, not copies, an attached body into
    its new parent, so one spec can be attached once only.
    """
    return _built_spec(mount, fovy).copy()


@lru_cache(maxsize=4)
def _built_spec(mount: IPhoneMount, fovy: float) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_string(_urdf_xml())
    for joint in PASSIVE_JOINTS:
        spec.delete(spec.joint(joint))
    _edit_geoms(spec)
    _drop_unused_meshes(spec)
    for body in _subtree(spec.body("link_lift")):
        body.gravcomp = 1.0  # the lift motor holds the arm; payloads still load the servos
    _add_sites(spec)
    _add_iphone(spec, mount, fovy)
    _add_actuators(spec)
    _fuse_static(spec)
    return spec


def _fuse_static(spec: mujoco.MjSpec) -> None:
    """Merge the URDF's ~50 fixed links into their moving parents (fewer bodies, faster steps).

    A placeholder joint keeps ``stretch_base`` (the root, itself static) from being fused into the world.
    """
    keep = spec.body(ROOT_BODY).add_joint(name="_keep", type=mujoco.mjtJoint.mjJNT_SLIDE)
    spec.fuse_static()
    spec.delete(keep)


def read_joints(model: mujoco.MjModel, data: mujoco.MjData, prefix: str = "") -> StretchJointState:
    """Current joint positions of a robot whose names carry ``prefix`` (as given to ``attach_body``)."""
    q = {j: float(data.qpos[model.joint(prefix + j).qposadr[0]]) for joints in COMMAND_JOINTS.values() for j in joints}
    return StretchJointState.from_joint_positions(q)


def set_targets(
    model: mujoco.MjModel, data: mujoco.MjData, targets: StretchJointState | Mapping[str, float], prefix: str = ""
) -> None:
    """Set position-servo targets; a mapping may name a subset of ``ACTUATORS``, the others keep theirs.

    MuJoCo clamps each target to its actuator's ``ctrlrange`` (the joint limits).
    """
    for name, value in command_values(targets).items():
        data.ctrl[model.actuator_ctrladr[model.actuator(prefix + name).id]] = value


def set_joint_positions(
    model: mujoco.MjModel, data: mujoco.MjData, state: StretchJointState | Mapping[str, float], prefix: str = ""
) -> None:
    """Place the robot at ``state`` at rest (targets equal, velocities zero), e.g. to reset an episode."""
    values = command_values(state)
    for name, value in values.items():
        joints = COMMAND_JOINTS[name]
        share = value / len(joints) if name == "arm" else value
        for joint in joints:
            j = model.joint(prefix + joint)
            data.qpos[j.qposadr[0]] = np.clip(share, *model.jnt_range[j.id])
            data.qvel[j.dofadr[0]] = 0.0
    set_targets(model, data, values, prefix)
    for name, value in values.items():  # the servos' slewing setpoints start at the target
        act = model.actuator(prefix + name)
        data.act[model.actuator_actadr[act.id]] = np.clip(value, *model.actuator_ctrlrange[act.id])
    mujoco.mj_forward(model, data)


def camera_pose(model: mujoco.MjModel, data: mujoco.MjData, name: str = CAMERA) -> np.ndarray:
    """4x4 camera-to-world pose of the camera link S of iPhone camera ``name`` (the URDF's camera link)."""
    return camera_link_to_world(model, data, name)
