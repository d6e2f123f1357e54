"""``stick-data view``: look at one demo before training on it.

Three pictures of a trajectory folder: a contact sheet (every Nth RGB frame over its depth, with the
time and the gripper opening), the camera path in 3D with top and side views (coloured by time, the
frames where the gripper is closed marked), and the action curves the policy will learn (formats.md
section 3). ``--rerun FILE.rrd`` also writes all of it, frame by frame, to a Rerun recording (the
optional ``rerun-sdk``), which ``rerun FILE.rrd`` opens later; nothing is shown here.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import pose
from . import trajectory as layout
from .contract import ACTION_AXES, ACTION_UNITS
from .measures import trajectory_fps
from .video import read_video

SHEET_COLUMNS = 6
SHEET_FRAMES = 12  # frames on a contact sheet when --every is not given
CLOSED_BELOW = 0.5  # opening under which the path view marks the gripper as closed
DEPTH_RANGE_M = (0.1, 2.0)  # colour scale of the depth views: the reach of a Stick demo


@dataclass
class Demo:
    name: str
    fps: float
    rgb: np.ndarray  # (N, 256, 256, 3)
    depth: np.ndarray  # (N, 192, 256) metres
    rel: np.ndarray  # (N, 4, 4)
    gripper: np.ndarray  # (N,)

    @classmethod
    def load(cls, folder: Path) -> Demo:
        t = layout.Trajectory(folder)
        rel, gripper = t.labels()
        return cls(folder.name, trajectory_fps(t), read_video(t.video_path()), t.depth(), rel, gripper)

    @property
    def seconds(self) -> np.ndarray:
        return np.arange(len(self.rel)) / self.fps


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window
    import matplotlib.pyplot as plt

    return plt


def depth_colours(depth: np.ndarray) -> np.ndarray:
    """Depth as RGB uint8 (near red, far blue, invalid black) on the fixed DEPTH_RANGE_M scale,
    so sheets of different demos compare."""
    from matplotlib import colormaps

    lo, hi = DEPTH_RANGE_M
    valid = np.isfinite(depth) & (depth > 0)
    x = np.clip((np.where(valid, depth, hi) - lo) / (hi - lo), 0, 1)
    rgb = (colormaps["turbo"](1 - x)[..., :3] * 255).astype(np.uint8)
    rgb[~valid] = 0
    return rgb


def contact_sheet(demo: Demo, path: Path, every: int | None = None) -> Path:
    plt = _pyplot()
    n = len(demo.rel)
    every = every or max(1, int(np.ceil(n / SHEET_FRAMES)))
    frames = list(range(0, n, every))
    cols = min(SHEET_COLUMNS, len(frames))
    rows = int(np.ceil(len(frames) / cols))
    fig, axes = plt.subplots(rows * 2, cols, figsize=(2.3 * cols, 4.3 * rows),
                             gridspec_kw={"height_ratios": [256, 192] * rows}, squeeze=False)  # fmt: skip
    for ax in axes.ravel():
        ax.axis("off")
    for j, i in enumerate(frames):
        r, c = divmod(j, cols)
        top, bottom = axes[2 * r, c], axes[2 * r + 1, c]
        top.imshow(demo.rgb[i])
        top.set_title(f"frame {i}  {i / demo.fps:.1f} s\ngripper {demo.gripper[i]:.2f}", fontsize=9)
        bar = demo.gripper[i]  # the opening as a bar under the frame: closed grasps stand out
        top.add_patch(plt.Rectangle((0, 246), 256 * bar, 10, color="limegreen" if bar >= CLOSED_BELOW else "red"))
        bottom.imshow(depth_colours(demo.depth[i]))
        valid = np.isfinite(demo.depth[i]) & (demo.depth[i] > 0)
        med = f"{np.median(demo.depth[i][valid]):.2f} m" if valid.any() else "no depth"
        bottom.set_title(f"depth {med}, {valid.mean():.0%} valid", fontsize=8)
    fig.suptitle(f"{demo.name}: {n} frames, {n / demo.fps:.1f} s, every {every}th frame "
                 f"(depth {DEPTH_RANGE_M[0]}-{DEPTH_RANGE_M[1]} m, near = red)", fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def camera_path(demo: Demo, path: Path) -> Path:
    """3D path plus top (x-y) and side (y-z) views in the robot camera convention (x right, y forward,
    z up; metres from the first frame), the camera's forward axis drawn every few frames."""
    plt = _pyplot()
    xyz = demo.rel[:, :3, 3]
    forward = demo.rel[:, :3, 1]  # y: the direction the camera looks in this convention
    t = demo.seconds
    closed = demo.gripper < CLOSED_BELOW
    fig = plt.figure(figsize=(15, 5.2), layout="constrained")
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    ax3.plot(*xyz.T, color="0.6", lw=1)
    sc = ax3.scatter(*xyz.T, c=t, cmap="viridis", s=6)
    ax3.scatter(*xyz[0], color="black", s=40, marker="o", label="start")
    ax3.set_xlabel("x right (m)")
    ax3.set_ylabel("y forward (m)")
    ax3.set_zlabel("z up (m)")
    ax3.set_title("camera path (3D)")
    span = np.ptp(xyz, axis=0).max() / 2 or 0.05
    for setter, centre in zip((ax3.set_xlim, ax3.set_ylim, ax3.set_zlim), xyz.mean(0), strict=True):
        setter(centre - span, centre + span)  # equal scale on the three axes
    ax3.set_box_aspect(None, zoom=0.8)  # room for the z label beside the top view
    step = max(1, len(xyz) // 15)
    length = 0.1 * max(np.ptp(xyz, axis=0).max(), 0.05)
    for (a, b, title), sub in zip(((0, 1, "top view"), (1, 2, "side view")), (2, 3), strict=True):
        ax = fig.add_subplot(1, 3, sub)
        ax.plot(xyz[:, a], xyz[:, b], color="0.7", lw=1, zorder=1)
        ax.scatter(xyz[:, a], xyz[:, b], c=t, cmap="viridis", s=8, zorder=2)
        ax.scatter(xyz[closed, a], xyz[closed, b], facecolors="none", edgecolors="red", s=30, lw=0.8,
                   label=f"gripper closed (< {CLOSED_BELOW})", zorder=3)  # fmt: skip
        ax.quiver(xyz[::step, a], xyz[::step, b], forward[::step, a] * length, forward[::step, b] * length,
                  angles="xy", scale_units="xy", scale=1, width=0.004, color="0.3", label="camera forward")  # fmt: skip
        ax.scatter(*xyz[0, [a, b]], color="black", s=50, label="start", zorder=4)
        ax.scatter(*xyz[-1, [a, b]], color="black", marker="x", s=50, label="end", zorder=4)
        ax.set_xlabel(["x right (m)", "y forward (m)"][a])
        ax.set_ylabel(["y forward (m)", "z up (m)"][a])
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.set_title(title)
    ax.legend(fontsize=7, loc="best")
    fig.colorbar(sc, ax=ax, label="time (s)", shrink=0.9)
    fig.suptitle(f"{demo.name}: path {pose.path_length(demo.rel):.2f} m in {len(xyz) / demo.fps:.1f} s", fontsize=11)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def action_curves(demo: Demo, path: Path, k: int = 8) -> Path:
    plt = _pyplot()
    actions = pose.relative_actions(demo.rel, demo.gripper, k)
    fig, axes = plt.subplots(len(ACTION_AXES), 1, figsize=(9, 1.35 * len(ACTION_AXES) + 0.8), sharex=True)
    t = demo.seconds[: len(actions)]
    for i, (ax, name, unit) in enumerate(zip(axes, ACTION_AXES, ACTION_UNITS, strict=True)):
        ax.plot(t, actions[:, i], lw=1.3, color=f"C{i}")
        ax.axhline(0, color="0.8", lw=0.8)
        ax.set_ylabel(f"{name}\n({unit})", fontsize=9, rotation=0, ha="right", va="center")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time of the action's first frame (s)")
    fig.suptitle(f"{demo.name}: {len(actions)} actions over k = {k} frames ({demo.fps / k:.2f} Hz), "
                 "the motion from frame i to i + k in frame i's camera axes", fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_rerun(demo: Demo, path: Path, k: int = 8) -> Path:
    """The demo as a Rerun recording file: per frame the RGB and depth images, the camera pose, the
    gripper opening and the action; the whole path as a line. Written to a file, never to a viewer."""
    try:
        import rerun as rr
    except ImportError:
        raise ValueError("--rerun needs the rerun-sdk package: pip install 'dobbe-home[view]'") from None
    rec = rr.RecordingStream("stick_data_view", recording_id=demo.name)
    rec.save(str(path))
    rec.log("world/path", rr.LineStrips3D([demo.rel[:, :3, 3]]), static=True)
    actions = pose.relative_actions(demo.rel, demo.gripper, k)
    for i in range(len(demo.rel)):
        rec.set_time("frame", sequence=i)
        rec.set_time("time", duration=i / demo.fps)
        rec.log("world/camera", rr.Transform3D(translation=demo.rel[i, :3, 3], mat3x3=demo.rel[i, :3, :3]))
        rec.log("world/camera/rgb", rr.Image(demo.rgb[i]).compress(jpeg_quality=90))  # ~10x smaller files
        rec.log("world/camera/depth", rr.DepthImage(np.nan_to_num(demo.depth[i], nan=0.0, posinf=0.0), meter=1.0))
        rec.log("gripper", rr.Scalars([float(demo.gripper[i])]))
        if i < len(actions):
            for name, value in zip(ACTION_AXES, actions[i], strict=True):
                rec.log(f"action/{name}", rr.Scalars([float(value)]))
    rec.flush()
    rec.disconnect()
    return path


def view(folder: Path, out: Path, every: int | None = None, rerun: Path | None = None) -> list[Path]:
    demo = Demo.load(folder)
    out.mkdir(parents=True, exist_ok=True)
    written = [contact_sheet(demo, out / f"{demo.name}_sheet.png", every),
               camera_path(demo, out / f"{demo.name}_path.png"),
               action_curves(demo, out / f"{demo.name}_actions.png")]  # fmt: skip
    if rerun is not None:
        written.append(write_rerun(demo, rerun))
    return written


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="draw one trajectory: contact sheet, camera path, action curves",
        description="Write PNGs of one trajectory folder: every Nth RGB frame with its depth and gripper "
        "opening, the camera path in 3D with top and side views, and the action curves; --rerun also "
        "writes a Rerun recording file (open it with `rerun FILE.rrd`).",
    )
    p.add_argument("path", type=Path, metavar="PATH", help="a trajectory folder")
    p.add_argument("--out", type=Path, default=Path("."), metavar="DIR", help="folder for the PNGs (default: here)")
    p.add_argument(
        "--every", type=int, metavar="N", help=f"every Nth frame on the sheet (default: about {SHEET_FRAMES} frames)"
    )
    p.add_argument("--rerun", type=Path, metavar="FILE.rrd", help="also write a Rerun recording (needs rerun-sdk)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if not (args.path / layout.LABELS).is_file():
        print(f"stick-data view: {args.path}: not a trajectory folder (no {layout.LABELS})", file=sys.stderr)
        return 2
    if args.every is not None and args.every < 1:
        print("stick-data view: --every must be >= 1", file=sys.stderr)
        return 2
    try:
        written = view(args.path, args.out, args.every, args.rerun)
    except (OSError, ValueError) as e:
        print(f"stick-data view: {e}", file=sys.stderr)
        return 2
    for p in written:
        print(p)
    return 0
