"""``robot=stretch``'s settings: the ``stretch:`` section of ``configs/robot/default.yaml``, typed and checked
(``StretchBodyConfig``, ``config_from_section``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from hardware.stretch import (
    ARM_RANGE,
    HOME,
    LIFT_RANGE,
    WRIST_COMMANDS,
    ArrivalTolerance,
    StretchJointState,
    WristLimits,
)

from ...registry import refuse_unknown_keys

# Per joint (m, rad): stretch_body's own SE3 ``distance_tol`` for the arm (0.008 m) and the wrist pitch
# (0.1 rad); yaw and roll carry the phone on a P-only loop, so 0.03 rad rather than their 0.015.
TOLERANCE = ArrivalTolerance(position_m=0.008, angle_rad=0.03, per_joint={"wrist_pitch": 0.1})


@dataclass(frozen=True)
class StretchBodyConfig:
    home: StretchJointState = HOME  # operator-set per home
    # episode starts: (lateral m via the base, height m via the lift) offsets from ``home``
    start_offsets: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    gripper_closed_pct: float = -35.0  # the squeeze for any closing command (the original's "tight")
    tolerance: ArrivalTolerance = field(default_factory=lambda: TOLERANCE)
    settle_readings: int = 2  # fresh, stopped, in-tolerance status readings that make a move arrive
    poll_s: float = 0.01  # how often the wait looks at the status the threads refresh
    release_on_close: bool = False  # True: stretch_body's stop() drops the torque of wrist yaw and gripper
    start_timeout_s: float = 20.0  # a start not reached by then is reported, and that episode does not begin


SECTION_KEYS = ("home", "start_offsets", "gripper_closed_pct", "tolerance", "release_on_close", "start_timeout_s")
TOLERANCE_KEYS = ("position_m", "angle_rad", "per_joint")
HOME_KEYS = ("lift", "arm", "wrist_yaw", "wrist_pitch", "wrist_roll", "gripper")


DEFAULT_CONFIG = StretchBodyConfig()


def config_from_section(section: dict | None) -> StretchBodyConfig:
    """The ``stretch:`` section of a ``robot-server run`` config, checked: unknown keys and poses outside
    the robot's travel are refused, naming the setting."""
    section = dict(section or {})
    refuse_unknown_keys(section, SECTION_KEYS, "stretch")
    refuse_unknown_keys(dict(section.get("home") or {}), HOME_KEYS, "stretch.home")
    home = StretchJointState(base_x=0.0, **dict(section.get("home") or {}))
    _check_wrist_within_limits(home, "stretch.home")
    offsets = tuple((float(a), float(b)) for a, b in section.get("start_offsets") or ((0.0, 0.0),))
    _check_starts_within_limits(home, offsets)
    tol = dict(section.get("tolerance") or {})
    refuse_unknown_keys(tol, TOLERANCE_KEYS, "stretch.tolerance")
    unknown = set(tol.get("per_joint") or {}) - set(StretchJointState().as_dict())
    if unknown:
        raise ValueError(f"stretch.tolerance.per_joint: unknown joint(s) {sorted(unknown)}")
    tolerance = ArrivalTolerance(position_m=float(tol.get("position_m", TOLERANCE.position_m)),
                                 angle_rad=float(tol.get("angle_rad", TOLERANCE.angle_rad)),
                                 per_joint={**TOLERANCE.per_joint, **dict(tol.get("per_joint") or {})})  # fmt: skip
    return StretchBodyConfig(home=home, start_offsets=offsets, tolerance=tolerance,
                             gripper_closed_pct=float(section.get("gripper_closed_pct", -35.0)),
                             release_on_close=bool(section.get("release_on_close", False)),
                             start_timeout_s=float(section.get("start_timeout_s", 20.0)))  # fmt: skip


def _check_starts_within_limits(home: StretchJointState, offsets: tuple[tuple[float, float], ...]) -> None:
    """Home and every start inside the lift's and the arm's travel (Hello Robot's URDF): a start outside would
    never be reached, and every episode from it would end before it began."""
    for name, value, (low, high) in (("lift", home.lift, LIFT_RANGE), ("arm", home.arm, ARM_RANGE)):
        if not low <= value <= high:
            raise ValueError(f"stretch.home.{name} = {value:g} m is outside its travel [{low:g}, {high:g}]")
    for i, (_, height) in enumerate(offsets):
        lift = home.lift + height
        if not LIFT_RANGE[0] <= lift <= LIFT_RANGE[1]:
            raise ValueError(f"stretch.start_offsets[{i}] puts the lift at {lift:g} m, outside its travel "
                             f"[{LIFT_RANGE[0]:g}, {LIFT_RANGE[1]:g}] (stretch.home.lift {home.lift:g} + {height:g})")  # fmt: skip


def _check_wrist_within_limits(state: StretchJointState, where: str) -> None:
    """The operator's home keeps the wrist inside the limits every policy step is held to (the starts move only
    the base and the lift; outside, the IK would drag the wrist back in on the first step, a sudden swing with
    the phone on it)."""
    limits = WristLimits()
    for name in WRIST_COMMANDS:
        low, high = limits.of(name)
        value = getattr(state, name)
        if not low <= value <= high:
            raise ValueError(f"{where}.{name} = {value:g} rad is outside the wrist limits [{low:g}, {high:g}] "
                             "that policy steps are held to (hardware.stretch.WristLimits)")  # fmt: skip
