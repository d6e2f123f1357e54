"""Demos that meet the dataset contract but look wrong: the checks behind ``stick-data check``'s SUSPECT lines.

Bad demos are the first cause of bad policies, and a file-level check cannot see them: a phone that
lost tracking for a moment, a gripper that never closed on a grasping task, a demo cut short, a
depth stream that is mostly holes, a camera feed that froze while the Stick moved, a demo started
somewhere else than the others. Each check is a small function registered by name that looks at
one demo's ``DemoMeasures`` (computed once per trajectory) beside its group (same task, home and
environment) and returns a reason, or None.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from . import pose
from . import trajectory as layout
from .measures import trajectory_fps, valid_fraction
from .progress import progress_bar
from .video import VideoSettings, iter_video

# Thresholds, with why they are where they are.
MAX_SPEED_M_S = 1.5  # a hand moves the Stick well under 1 m/s; ARKit relocalising jumps decimetres in a frame
MAX_TURN_RAD_S = 2 * np.pi  # a full turn per second between two frames is not a wrist motion
CLOSED_BELOW = 0.5  # the opening a grasp goes under (the Stick's fingers close to ~0.1 on a handle)
MIN_SECONDS, MAX_SECONDS = 1.0, 180.0
LENGTH_RATIO = 3.0  # too short / too long against the median of the demo's group
MIN_VALID_DEPTH = 0.5  # share of finite, positive depth pixels over the demo
# Mean grey-level change from the first frame of a stretch below which a frame is still the same picture:
# a keyframe re-encodes a repeated picture with changes under 1 level, 2 cm of camera motion changes it more.
FROZEN_DIFF = 1.0
FROZEN_SECONDS = 0.5
FROZEN_MOTION_M = 0.02  # ... while the camera moved at least this far: the picture should have changed
GROUP_MIN = 4  # "far from the others" needs enough others to say what usual is
START_FACTOR = 3.0  # start distance against the group's median start distance
START_DEPTH_M = 0.25  # and start depth difference that no framing change explains
THUMB = (16, 12)  # first-frame thumbnail (w, h) the start comparison uses
GRASP_WORDS = ("pick", "grasp", "open", "pull", "place", "pour", "lift", "take", "grab")
NO_GRASP_WORDS = ("press", "push", "switch", "button", "wipe", "close")


@dataclass
class DemoMeasures:
    folder: Path
    key: layout.TrajectoryKey
    fps: float
    frames: int
    step_m: np.ndarray  # (N-1,) camera translation between consecutive frames
    step_rad: np.ndarray  # (N-1,) camera rotation between consecutive frames
    gripper_min: float
    depth_valid: float
    start_thumb: np.ndarray  # first frame, grey, THUMB, zero mean unit norm
    start_depth: float  # median valid depth of the first frame (NaN when none)
    frozen: tuple[int, int, float] | None = None  # (first, last frame, camera motion m) of the longest frozen run

    @property
    def seconds(self) -> float:
        return self.frames / self.fps


@dataclass
class Group:
    """The demos of one task/home/environment, for checks that compare a demo with the others."""

    members: list[DemoMeasures]
    median_seconds: float = field(init=False)

    def __post_init__(self) -> None:
        self.median_seconds = float(np.median([m.seconds for m in self.members]))


def _thumb(rgb: np.ndarray) -> np.ndarray:
    grey = cv2.resize(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), THUMB, interpolation=cv2.INTER_AREA).astype(np.float64)
    grey -= grey.mean()
    return grey / (np.linalg.norm(grey) or 1.0)


def _frozen_run(small: list[np.ndarray], xyz: np.ndarray, min_frames: int) -> tuple[int, int, float] | None:
    """The longest stretch of one unchanged picture lasting ``min_frames`` while the camera moved, if any.
    Frames are compared with the stretch's first frame, so slow drift does not hide inside it; at a keyframe
    (every ``VideoSettings.gop`` frames) the encoder re-renders a still picture a little differently, so
    there the comparison moves on to the keyframe when it looks like the frame before it."""
    best, start, ref = None, 0, 0
    for j in range(1, len(small) + 1):
        if j < len(small) and np.abs(small[j] - small[ref]).mean() < FROZEN_DIFF:
            continue
        if j < len(small) and j % VideoSettings.gop == 0 and np.abs(small[j] - small[j - 1]).mean() < FROZEN_DIFF:
            ref = j
            continue
        last = j - 1
        if last - start >= min_frames:
            moved = float(np.linalg.norm(xyz[start + 1 : last + 1] - xyz[start], axis=1).max())
            if moved >= FROZEN_MOTION_M and (best is None or last - start > best[1] - best[0]):
                best = (start, last, moved)
        start = ref = j
    return best


def measure(t: layout.Trajectory, root: Path, decode_all: bool = True) -> DemoMeasures:
    rel, gripper = t.labels()
    fps = trajectory_fps(t)
    step = pose.invert_transform(rel[:-1]) @ rel[1:]
    depth = t.depth()
    first_rgb, small = None, []
    for rgb in iter_video(t.video_path()):
        first_rgb = rgb if first_rgb is None else first_rgb
        if not decode_all:
            break
        small.append(
            cv2.resize(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), (64, 64), interpolation=cv2.INTER_AREA).astype(np.float32)
        )
    d0 = depth[0][np.isfinite(depth[0]) & (depth[0] > 0)]
    m = DemoMeasures(
        folder=t.folder, key=t.key(root), fps=fps, frames=len(rel),
        step_m=np.linalg.norm(step[:, :3, 3], axis=1),
        step_rad=np.linalg.norm(pose.matrix_to_rotvec(step[:, :3, :3]), axis=1),
        gripper_min=float(np.min(gripper)), depth_valid=float(valid_fraction(depth).mean()),
        start_thumb=_thumb(first_rgb), start_depth=float(np.median(d0)) if len(d0) else float("nan"),
    )  # fmt: skip
    if decode_all:
        m.frozen = _frozen_run(small, rel[:, :3, 3], int(round(FROZEN_SECONDS * fps)))
    return m


# ---------------------------------------------------------------- the checks


Check = Callable[[DemoMeasures, Group], str | None]
CHECKS: dict[str, Check] = {}


def suspicion(name: str) -> Callable[[Check], Check]:
    def add(fn: Check) -> Check:
        CHECKS[name] = fn
        return fn

    return add


@suspicion("pose_jump")
def pose_jump(m: DemoMeasures, group: Group) -> str | None:
    if len(m.step_m) == 0:
        return None
    i = int(np.argmax(m.step_m))
    if m.step_m[i] * m.fps > MAX_SPEED_M_S:
        return f"pose jump of {m.step_m[i]:.2f} m between frames {i} and {i + 1} (tracking lost?)"
    j = int(np.argmax(m.step_rad))
    if m.step_rad[j] * m.fps > MAX_TURN_RAD_S:
        return f"pose jump of {np.degrees(m.step_rad[j]):.0f} degrees between frames {j} and {j + 1} (tracking lost?)"
    return None


def is_grasping_task(task: str) -> bool | None:
    """True / False when the task name says, None when it does not."""
    name = task.lower()
    if any(w in name for w in NO_GRASP_WORDS):
        return False
    return True if any(w in name for w in GRASP_WORDS) else None


@suspicion("gripper_never_closes")
def gripper_never_closes(m: DemoMeasures, group: Group) -> str | None:
    if is_grasping_task(m.key.task) and m.gripper_min >= CLOSED_BELOW:
        return f"gripper never closes on a grasping task (smallest opening {m.gripper_min:.2f})"
    return None


@suspicion("length")
def length(m: DemoMeasures, group: Group) -> str | None:
    others = f", the group's median is {group.median_seconds:.1f} s"
    if m.seconds < MIN_SECONDS:
        return f"too short: {m.seconds:.2f} s ({m.frames} frames){others}"
    if m.seconds > MAX_SECONDS:
        return f"too long: {m.seconds:.0f} s{others}"
    if len(group.members) >= GROUP_MIN:
        if m.seconds * LENGTH_RATIO < group.median_seconds:
            return f"too short: {m.seconds:.1f} s{others}"
        if m.seconds > LENGTH_RATIO * group.median_seconds:
            return f"too long: {m.seconds:.1f} s{others}"
    return None


@suspicion("depth_invalid")
def depth_invalid(m: DemoMeasures, group: Group) -> str | None:
    if m.depth_valid < MIN_VALID_DEPTH:
        return f"depth mostly invalid: {m.depth_valid:.0%} of the pixels are usable"
    return None


@suspicion("frozen_video")
def frozen_video(m: DemoMeasures, group: Group) -> str | None:
    if m.frozen is None:
        return None
    first, last, moved = m.frozen
    return (f"frozen video: frames {first}-{last} ({(last - first) / m.fps:.1f} s) show the same picture "
            f"while the camera moved {moved * 100:.0f} cm")  # fmt: skip


@suspicion("start_far")
def start_far(m: DemoMeasures, group: Group) -> str | None:
    others = [o for o in group.members if o.folder != m.folder]
    if len(others) + 1 < GROUP_MIN:
        return None
    depths = np.array([o.start_depth for o in others])
    if np.isfinite(m.start_depth) and np.isfinite(depths).any():
        usual = float(np.nanmedian(depths))
        spread = float(np.nanmedian(np.abs(depths - usual)))
        if abs(m.start_depth - usual) > max(START_DEPTH_M, 4 * spread):
            return f"starts far from the others: {m.start_depth:.2f} m from the scene, the others {usual:.2f} m"

    def distance(a: DemoMeasures, pool: list[DemoMeasures]) -> float:
        return float(np.median([np.linalg.norm(a.start_thumb - b.start_thumb) for b in pool if b is not a]))

    mine = distance(m, group.members)
    usual = float(np.median([distance(o, group.members) for o in others]))
    if mine > START_FACTOR * max(usual, 0.05):
        return (
            f"starts far from the others: its first frame differs {mine / max(usual, 0.05):.1f}x as much as theirs do"
        )
    return None


# ---------------------------------------------------------------- a dataset


def find_suspects(trajectories: list[layout.Trajectory], root: Path, quick: bool = False,
                  checks: dict[str, Check] | None = None, progress: bool = False) -> dict[Path, list[str]]:  # fmt: skip
    """Reasons per folder, for the folders with any; ``quick`` skips the checks that decode every frame."""
    bar = progress_bar(trajectories, unit="traj", desc="look at demos", disable=not progress)
    measures = [measure(t, root, decode_all=not quick) for t in bar]
    groups: dict[tuple[str, str, str], list[DemoMeasures]] = {}
    for m in measures:
        groups.setdefault((m.key.task, m.key.home, m.key.env), []).append(m)
    by_group = {k: Group(v) for k, v in groups.items()}
    found: dict[Path, list[str]] = {}
    for m in measures:
        group = by_group[(m.key.task, m.key.home, m.key.env)]
        reasons = [r for fn in (checks or CHECKS).values() if (r := fn(m, group))]
        if reasons:
            found[m.folder] = reasons
    return found
