"""``robot-server plan``: what one policy action would make the Stretch do, with nothing moving.

The action is read as a policy's output (label frame: x right, y toward the tips, z up; axis-angle; the
gripper opening) and planned exactly as ``robot-server run`` plans it: back through ``P_portrait`` onto
the URDF's camera link, clipped, IK from the given joints. The data orientation (the app version that
recorded the training data) is shown but changes nothing: both app versions' labels land in the one label
frame. The last line is one JSON object: ``reason``, the joint ``targets`` and the ``delta`` per joint.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from hardware.design import DEFAULT_ROBOT, MOUNT_VARIANTS
from hardware.stretch import HOME, PRISMATIC_COMMANDS, StretchJointState

ORIENTATIONS = ("landscape", "portrait")


def parse_joints(text: str | None) -> StretchJointState:
    """A JSON object naming some of the robot's joints (the rest at ``HOME``), or ``HOME``."""
    if not text:
        return HOME
    try:
        values = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"--joints is not JSON: {e}") from None
    known = set(HOME.as_dict())
    if not isinstance(values, dict) or set(values) - known:
        raise ValueError(f"--joints must be an object with keys among {sorted(known)}, got {text!r}")
    if not all(isinstance(v, int | float) and np.isfinite(v) for v in values.values()):
        raise ValueError(f"--joints values must be finite numbers, got {text!r}")
    return StretchJointState(**{**HOME.as_dict(), **{k: float(v) for k, v in values.items()}})


def checkpoint_orientation_and_threshold(path: str) -> tuple[str, float]:
    """The data orientation and gripper threshold a policy checkpoint (ours or the original's) records."""
    from policy import checkpoint

    payload = checkpoint.read(path)
    return str(payload.get("axis_change", "landscape")), float(payload["gripper_threshold"])


def plan_action(action: list[float], joints: StretchJointState, robot_model: str = DEFAULT_ROBOT,
                gripper_threshold: float = 0.5) -> dict:  # fmt: skip
    """The planner's answer for ``action`` at ``joints``, as the JSON ``plan`` prints."""
    from hardware.stretch.urdf import build_urdf

    from .kinematics import VARIABLES, StretchKinematics
    from .planner import MotionPlanner

    planner = MotionPlanner(StretchKinematics(urdf=build_urdf(robot=robot_model)), gripper_threshold)
    step = planner.plan(np.asarray(action, dtype=np.float64), joints)
    before = joints.as_dict()
    targets = None if step.targets is None else {k: round(float(v), 6) for k, v in step.targets.items()}
    delta = None if targets is None else {j: round(targets[j] - before[j], 6) for j in VARIABLES}
    return {"reason": step.reason, "targets": targets, "delta": delta, "clipped": list(step.clipped),
            "gripper_closed": step.gripper_closed}  # fmt: skip


def describe(result: dict) -> list[str]:
    """Human lines for the operator: each joint that moves, with its direction."""
    if result["delta"] is None:
        return [f"refused: {result['reason']} (nothing would move)"]
    lines = [f"{j:12s} {v * 1000:+9.1f} mm" if j in PRISMATIC_COMMANDS else f"{j:12s} {v:+9.1f} rad"
             for j, v in result["delta"].items() if abs(v) > 1e-4]  # fmt: skip
    return lines or ["no joint moves"]


def run(args) -> int:
    try:
        joints = parse_joints(args.joints)
        orientation, threshold = ("landscape", 0.5) if not args.policy else checkpoint_orientation_and_threshold(
            args.policy)  # fmt: skip
    except ValueError as e:
        print(f"robot-server plan: {e}", file=sys.stderr)
        return 2
    orientation = args.data_orientation or orientation
    result = plan_action(args.action, joints, args.robot_model, threshold)
    print(f"data orientation {orientation} (the labels' P); actions go back onto the camera link through "
          f"P_portrait whatever the orientation; {args.robot_model} mount")  # fmt: skip
    for line in describe(result):
        print(line)
    print(json.dumps({**result, "data_orientation": orientation, "robot_model": args.robot_model}))
    return 0 if result["targets"] is not None else 1


def add_parser(sub) -> None:
    p = sub.add_parser("plan", help="show the joint motion one action would command (nothing moves)",
                       description=__doc__.split("\n\n")[1])  # fmt: skip
    p.add_argument("--action", type=float, nargs=7, required=True, metavar=("X", "Y", "Z", "RX", "RY", "RZ", "G"),
                   help="a policy action: translation m, axis-angle rad (label frame), gripper opening")  # fmt: skip
    p.add_argument("--policy", help="checkpoint whose gripper threshold and data orientation to use")
    p.add_argument("--data-orientation", choices=ORIENTATIONS, help="the training data's orientation (shown only)")
    p.add_argument("--joints", help="JSON of the joints to plan from, e.g. '{\"lift\": 0.7}' (default: home)")
    p.add_argument("--robot-model", default=DEFAULT_ROBOT, choices=sorted(MOUNT_VARIANTS))
    p.set_defaults(handler=run)
