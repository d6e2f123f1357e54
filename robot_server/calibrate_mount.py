"""``robot-server calibrate-mount``: measure where the phone really sits on the wrist.

The wrist (yaw, pitch, roll only: lift, arm and base stay where they are) visits ``STATIONS``, a dozen
poses a few tens of degrees around where it starts. At each, once the joints have arrived, the phone's own
pose (ARKit odometry, as Record3D streams it) is averaged over ``frames`` frames, and the wrist's pose
comes from forward kinematics of the measured joints on the URDF. ``hardware.calibration`` solves
A X = X B for X, the camera in ``link_wrist_roll``. Written to ``--out``: ``mount.json`` (the mount,
the residual, how far it is from ``hardware.DOBBE_MOUNT``) and ``stretch_iphone.urdf`` (the URDF with the
calibrated camera joint). The wrist returns to where it started.

Pose sources, by camera type: ``record3d`` reads ``Record3DStream.get_camera_pose()`` (``CameraPose`` with
qx, qy, qz, qw, tx, ty, tz: camera-to-world, record3d 1.4.1). The USB stream is portrait, and its poses are
taken to follow its frames' axes as the files' do (the old app's portrait frame S, which is the URDF's
camera link: docs/formats.md, "The chain of frames"), so X is the camera joint itself. ``sim`` reads the
simulated camera link's pose and adds ARKit-like errors (``ArkitNoise``) in a world frame of its own, as
ARKit's is. ``--robot-model`` names the URDF and the nominal mount (``hardware.MOUNTS``).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hardware import DOBBE_MOUNT, IPhoneMount, mount_for
from hardware.calibration import DegenerateMotion, HandEyeResult, mean_pose, solve_hand_eye
from hardware.design import DEFAULT_ROBOT, MOUNT_VARIANTS
from hardware.stretch import WRIST_COMMANDS, StretchJointState, WristLimits
from stick_data import pose
from stick_data.atomic import write_bytes_atomic
from stick_data.progress import progress_bar

# (yaw, pitch, roll) offsets (rad) from the starting wrist: turns about all three wrist axes, up to ~35 deg,
# and pairs of them, so every pair of stations rotates about a different axis (a one-axis set is degenerate).
STATIONS: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.0, 0.0), (0.35, 0.0, 0.0), (-0.35, 0.0, 0.0), (0.0, -0.5, 0.0), (0.0, 0.0, 0.6), (0.0, 0.0, -0.6),
    (0.35, -0.4, 0.5), (-0.35, -0.4, -0.5), (0.35, 0.0, -0.6), (-0.35, -0.5, 0.6), (0.0, -0.3, 0.3),
    (0.2, -0.2, -0.3),
)  # fmt: skip
LIMIT_MARGIN = 0.05  # rad kept from each wrist limit


WRIST_LIMITS = WristLimits()


def station_targets(start: StretchJointState, offsets=STATIONS, limits: WristLimits = WRIST_LIMITS) -> list[dict]:
    """Wrist targets of each station, clipped into ``limits`` less ``LIMIT_MARGIN``."""
    out = []
    for offset in offsets:
        target = {}
        for name, d in zip(WRIST_COMMANDS, offset, strict=True):
            lo, hi = limits.of(name)
            target[name] = float(np.clip(getattr(start, name) + d, lo + LIMIT_MARGIN, hi - LIMIT_MARGIN))
        out.append(target)
    return out


# ---------------------------------------------------------------- where the phone's poses come from


@dataclass(frozen=True)
class ArkitNoise:
    """ARKit-like odometry errors for the simulated phone: white jitter on every frame, and a drift that
    grows with the path the camera travels (visual-inertial odometry drifts with motion, not with time)."""

    jitter_mm: float = 0.8
    jitter_deg: float = 0.15
    drift_per_metre: float = 0.005  # random-walk translation drift, as a fraction of the distance travelled
    drift_deg_per_metre: float = 0.1


class SimPoses:
    """The simulated wrist camera's pose in an ARKit-like world of its own, with ``ArkitNoise``."""

    def __init__(self, env, noise: ArkitNoise = ArkitNoise(), seed: int = 0):
        self.env = env
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        # ARKit's world: gravity-aligned, origin and heading wherever the session started
        self.world = pose.make_transform(pose.rotvec_to_matrix([0.0, 0.0, self.rng.uniform(-np.pi, np.pi)]),
                                         self.rng.uniform(-1, 1, 3))  # fmt: skip
        self.drift = np.eye(4)
        self._last: np.ndarray | None = None

    def read(self, timeout: float) -> np.ndarray:
        true = self.env.camera_pose()
        if self._last is not None:
            path = np.linalg.norm(true[:3, 3] - self._last[:3, 3])
            step = pose.make_transform(
                pose.rotvec_to_matrix(self.rng.normal(scale=np.radians(self.noise.drift_deg_per_metre) * path, size=3)),
                self.rng.normal(scale=self.noise.drift_per_metre * path, size=3))  # fmt: skip
            self.drift = step @ self.drift
        self._last = true
        jitter = pose.make_transform(pose.rotvec_to_matrix(self.rng.normal(scale=np.radians(self.noise.jitter_deg), size=3)),
                                     self.rng.normal(scale=self.noise.jitter_mm / 1000.0, size=3))  # fmt: skip
        return self.world @ self.drift @ true @ jitter


class Record3DPoses:
    """The iPhone's ARKit pose from a Record3D USB stream, read after each new frame."""

    def __init__(self, camera):
        self.camera = camera

    def read(self, timeout: float) -> np.ndarray:
        self.camera.read(timeout)  # a fresh frame, so the pose is the phone's current one
        p = self.camera.stream.get_camera_pose()
        return pose.xyz_quat_to_matrix(np.array([p.tx, p.ty, p.tz]), np.array([p.qx, p.qy, p.qz, p.qw]))


def _sim_source(setup, camera, args) -> SimPoses:
    env = setup.robot.env
    if args.sim_mount_error is not None:
        env.knock_mount(mount_error(*args.sim_mount_error, seed=args.seed))
    return SimPoses(env, seed=args.seed)


POSE_SOURCES: dict[str, Callable] = {
    "sim": _sim_source,
    "record3d": lambda setup, camera, args: Record3DPoses(camera),
}


def mount_error(mm: float, deg: float, seed: int = 0) -> np.ndarray:
    """A mount error of exactly ``mm`` and ``deg`` in random directions (in the camera's own frame)."""
    rng = np.random.default_rng(seed)
    axis, shift = rng.normal(size=3), rng.normal(size=3)
    return pose.make_transform(pose.rotvec_to_matrix(axis / np.linalg.norm(axis) * np.radians(deg)),
                               shift / np.linalg.norm(shift) * mm / 1000.0)  # fmt: skip


# ---------------------------------------------------------------- the procedure


@dataclass
class Calibration:
    result: HandEyeResult
    mount: IPhoneMount
    stations_used: int
    stations_skipped: int
    robot_model: str = DEFAULT_ROBOT

    def report(self) -> dict:
        nominal = mount_for(self.robot_model)
        mm, deg = self.result.distance_from(nominal.transform())
        return {
            "mount": asdict(self.mount),
            "robot_model": self.robot_model,
            "residual": {"rotation_deg": round(self.result.rotation_residual_deg, 4),
                         "translation_mm": round(self.result.translation_residual_mm, 3)},
            "from_nominal": {"translation_mm": round(mm, 3), "rotation_deg": round(deg, 4), "nominal": asdict(nominal)},
            "stations": {"used": self.stations_used, "skipped": self.stations_skipped, "pairs": self.result.pairs,
                         "axis_spread_deg": round(self.result.axis_spread_deg, 2)},
        }  # fmt: skip


def calibrate(robot, poses, wrist_pose: Callable[[StretchJointState], np.ndarray], offsets=STATIONS, frames: int = 15,
              settle_s: float = 0.0, timeout_s: float = 8.0, frame_timeout_s: float = 1.0,
              robot_model: str = DEFAULT_ROBOT) -> Calibration:  # fmt: skip
    """Visit the stations, record (wrist FK, mean ARKit pose) at each, return to the start and solve."""
    start = robot.joints()
    wrists, cameras, skipped = [], [], 0
    try:
        for target in progress_bar(station_targets(start, offsets), desc="mount stations", unit="station"):
            moved = robot.command(target, timeout=timeout_s)
            if not moved.reached:
                skipped += 1
                print(f"calibrate-mount: station {target} not reached ({', '.join(moved.pending)}); skipped",
                      file=sys.stderr)  # fmt: skip
                continue
            if settle_s:
                time.sleep(settle_s)
            cameras.append(mean_pose(np.array([poses.read(frame_timeout_s) for _ in range(frames)])))
            wrists.append(wrist_pose(robot.joints()))
    finally:
        robot.command({name: getattr(start, name) for name in WRIST_COMMANDS}, timeout=timeout_s)
    result = solve_hand_eye(np.array(wrists).reshape(-1, 4, 4), np.array(cameras).reshape(-1, 4, 4))
    mount = IPhoneMount.from_transform(result.mount, DOBBE_MOUNT.parent_link)
    return Calibration(result, mount, len(wrists), skipped, robot_model)


def kinematic_wrist_pose(robot_model: str = DEFAULT_ROBOT) -> Callable[[StretchJointState], np.ndarray]:
    """link_wrist_roll in the URDF's root frame from the measured joints (the IK's own forward kinematics)."""
    from hardware.stretch.urdf import build_urdf

    from .kinematics import StretchKinematics

    kin = StretchKinematics(urdf=build_urdf(robot=robot_model))
    to_wrist = pose.invert_transform(mount_for(robot_model).transform())  # the URDF's camera link: the nominal mount
    return lambda state: kin.camera_pose(state) @ to_wrist


def write_outputs(cal: Calibration, out: Path) -> dict:
    from hardware.stretch.urdf import write_urdf

    out.mkdir(parents=True, exist_ok=True)
    report = cal.report()
    urdf = write_urdf(out / "stretch_iphone.urdf.tmp", cal.mount, cal.robot_model)
    urdf.replace(out / "stretch_iphone.urdf")
    report["urdf"] = str(out / "stretch_iphone.urdf")
    write_bytes_atomic(out / "mount.json", (json.dumps(report, indent=2) + "\n").encode())
    return report


def _pose_source_kind(args, setup) -> str:
    """The camera type whose poses are recorded; a ValueError says why there are none."""
    kind = setup.default_camera if args.camera == "auto" else args.camera
    if kind not in POSE_SOURCES:
        raise ValueError(f"camera={kind} gives no phone pose; use one of {sorted(POSE_SOURCES)}")
    if args.sim_mount_error is not None and kind != "sim":
        raise ValueError("--sim-mount-error knocks the simulated phone; it needs robot=sim")
    return kind


def run(args) -> int:
    from .registry import make_camera, make_robot
    from .runner import robot_model

    try:
        robot_model({"robot": args.robot, "robot_model": args.robot_model})
    except ValueError as e:
        print(f"calibrate-mount: {e}", file=sys.stderr)
        return 2
    cfg = {"robot": args.robot, "camera": args.camera, "task": args.task, "seed": args.seed,
           "camera_device": args.camera_device, "rgb_size": (320, 240)}  # fmt: skip
    setup = make_robot(cfg)
    camera = None
    try:
        kind = _pose_source_kind(args, setup)
        camera = make_camera(cfg, setup)
        poses = POSE_SOURCES[kind](setup, camera, args)
        cal = calibrate(setup.robot, poses, kinematic_wrist_pose(args.robot_model), frames=args.frames,
                        settle_s=args.settle, robot_model=args.robot_model)  # fmt: skip
    except DegenerateMotion as e:
        print(f"calibrate-mount: cannot solve the mount: {e}", file=sys.stderr)
        return 1
    except ValueError as e:
        print(f"calibrate-mount: {e}", file=sys.stderr)
        return 2
    finally:
        if camera is not None:
            camera.close()
        setup.robot.close()
    report = write_outputs(cal, Path(args.out))
    r, d = report["residual"], report["from_nominal"]
    print(f"calibrated mount: xyz {list(cal.mount.xyz)} m, rpy {list(cal.mount.rpy)} rad on {cal.mount.parent_link}\n"
          f"residual {r['translation_mm']:.2f} mm / {r['rotation_deg']:.3f} deg over {cal.result.pairs} motion pairs "
          f"({cal.stations_used} stations, {cal.stations_skipped} skipped); "
          f"{d['translation_mm']:.2f} mm / {d['rotation_deg']:.3f} deg from the nominal mount\n"
          f"wrote {Path(args.out) / 'mount.json'} and {report['urdf']}")  # fmt: skip
    return 0


def add_parser(sub) -> None:
    c = sub.add_parser("calibrate-mount", help="measure the phone's mount on the wrist (hand-eye calibration)",
                       description=__doc__.split("\n\n")[1])  # fmt: skip
    c.add_argument("--out", required=True, help="folder for mount.json and stretch_iphone.urdf")
    c.add_argument("--robot", default="sim", help="sim | stretch")
    c.add_argument(
        "--robot-model",
        default=DEFAULT_ROBOT,
        choices=sorted(MOUNT_VARIANTS),
        help="stretch3 (SG3 + D405; the simulated Stretch) | stretch2 (Dex Wrist, standard gripper)",
    )
    c.add_argument("--camera", default="auto", help="auto | record3d | sim")
    c.add_argument("--camera-device", type=int, default=0, help="record3d: index of the connected iPhone")
    c.add_argument("--task", default="drawer_open", help="sim: the home the robot stands in")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--frames", type=int, default=15, help="phone poses averaged at each station")
    c.add_argument("--settle", type=float, default=0.5, help="seconds to wait after each move before recording")
    c.add_argument("--sim-mount-error", type=float, nargs=2, metavar=("MM", "DEG"),
                   help="sim: knock the simulated phone this far off its nominal mount first")  # fmt: skip
    c.set_defaults(handler=run)
