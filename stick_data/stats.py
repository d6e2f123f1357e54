"""``stick-data stats``: how much data there is, and what its actions look like.

Counts (trajectories, frames, hours) per task / home / environment / split tell whether a task
has enough demonstrations; the k-step action statistics (formats.md section 3) are the numbers
the policy normalises with, printed beside the original Dobb-E ones so that a unit or axis
mistake (centimetres, a wrong axis change) shows up before training. The plot shows the camera
paths and the action histograms.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import pose
from . import trajectory as layout
from .contract import ACTION_AXES as AXES
from .measures import trajectory_fps
from .progress import progress_bar

# Normalisation statistics of the original Dobb-E for the six pose axes (formats.md section 3);
# the documented fallback when no training data statistics exist.
DOBBE_ACTION_MEAN = np.array([7.295e-5, 5.2102e-3, 9.5942e-4, -1.997e-4, -1.5271e-3, 3.3574e-4])
DOBBE_ACTION_STD = np.array([0.0144, 0.0221, 0.0110, 0.0158, 0.0465, 0.0253])
SECONDS_PER_HOUR = 3600.0


@dataclass
class GroupStats:
    """One ``<Task>/<Home>/<Env>[_val]`` folder."""

    task: str
    home: str
    env: str
    val: bool
    trajectories: int = 0
    frames: int = 0
    hours: float = 0.0


@dataclass
class ActionStats:
    """Per-axis statistics over every k-step action (population std, like a normaliser uses)."""

    count: int
    mean: np.ndarray  # (7,) in AXES order
    std: np.ndarray
    min: np.ndarray
    max: np.ndarray

    @classmethod
    def of(cls, actions: np.ndarray) -> ActionStats | None:
        if len(actions) == 0:
            return None
        return cls(len(actions), actions.mean(0), actions.std(0), actions.min(0), actions.max(0))

    def to_json(self) -> dict:
        return {"count": self.count, "axes": list(AXES)} | {
            name: getattr(self, name).tolist() for name in ("mean", "std", "min", "max")
        }


@dataclass
class DatasetStats:
    root: str
    k: int
    groups: list[GroupStats]
    actions: ActionStats | None  # None when no trajectory is longer than k frames
    skipped: list[str]  # "folder: reason" for completed trajectories whose labels are unreadable
    paths: list[np.ndarray] = field(repr=False)  # per trajectory (N, 3) relative translations
    action_samples: np.ndarray = field(repr=False)  # (M, 7) every action, for the histograms

    @property
    def trajectories(self) -> int:
        return sum(g.trajectories for g in self.groups)

    @property
    def frames(self) -> int:
        return sum(g.frames for g in self.groups)

    @property
    def hours(self) -> float:
        return sum(g.hours for g in self.groups)

    def to_json(self) -> dict:
        return {
            "root": self.root,
            "k": self.k,
            "trajectories": self.trajectories,
            "frames": self.frames,
            "hours": self.hours,
            "groups": [asdict(g) for g in self.groups],
            "actions": None if self.actions is None else self.actions.to_json(),
            "dobbe_reference": {
                "mean": DOBBE_ACTION_MEAN.tolist(),
                "std": DOBBE_ACTION_STD.tolist(),
            },
            "skipped": self.skipped,
        }


def compute_stats(root: str | Path, k: int = 8, progress: bool = False) -> DatasetStats:
    """Statistics over the completed trajectories under ``root``; labels are parsed once each."""
    groups: dict[tuple[str, str, str, bool], GroupStats] = {}
    skipped: list[str] = []
    paths: list[np.ndarray] = []
    actions: list[np.ndarray] = [np.zeros((0, len(AXES)))]
    found = layout.find_trajectories(root)
    for t in progress_bar(found, unit="traj", desc="stats", disable=not progress, file=sys.stderr):
        try:
            key = t.key(root)
            rel, gripper = t.labels()
        except (OSError, ValueError) as e:
            skipped.append(f"{t.folder}: {e}")
            continue
        g = groups.setdefault((key.task, key.home, key.env, key.val), GroupStats(key.task, key.home, key.env, key.val))
        g.trajectories += 1
        g.frames += len(rel)
        g.hours += len(rel) / trajectory_fps(t) / SECONDS_PER_HOUR
        paths.append(rel[:, :3, 3])
        actions.append(pose.relative_actions(rel, gripper, k))
    samples = np.concatenate(actions)
    ordered = [groups[key] for key in sorted(groups)]
    return DatasetStats(str(root), k, ordered, ActionStats.of(samples), skipped, paths, samples)


# ---------------------------------------------------------------- text


def _table(header: list[str], rows: list[list[str]], text_columns: int) -> str:
    """Columns padded to their widest cell; the first ``text_columns`` left-aligned, numbers right."""
    cells = [header] + rows
    widths = [max(len(row[c]) for row in cells) for c in range(len(header))]

    def line(row: list[str]) -> str:
        return "  ".join(
            cell.ljust(w) if c < text_columns else cell.rjust(w)
            for c, (cell, w) in enumerate(zip(row, widths, strict=True))
        ).rstrip()

    return "\n".join(line(row) for row in cells)


def format_counts(stats: DatasetStats) -> str:
    rows = [[g.task, g.home, g.env, "val" if g.val else "train", str(g.trajectories), str(g.frames), f"{g.hours:.3f}"]
            for g in stats.groups]  # fmt: skip
    rows.append(["total", "", "", "", str(stats.trajectories), str(stats.frames), f"{stats.hours:.3f}"])
    return _table(["task", "home", "env", "split", "trajectories", "frames", "hours"], rows, text_columns=4)


def format_actions(stats: DatasetStats) -> str:
    a = stats.actions
    if a is None:
        return f"no {stats.k}-step actions: every trajectory has at most {stats.k} frames"
    rows = []
    for i, name in enumerate(AXES):
        ref = (
            [f"{DOBBE_ACTION_MEAN[i]:.4g}", f"{DOBBE_ACTION_STD[i]:.4g}"] if i < len(DOBBE_ACTION_MEAN) else ["-", "-"]
        )
        rows.append([name] + [f"{v[i]:.4g}" for v in (a.mean, a.std, a.min, a.max)] + ref)
    header = ["axis", "mean", "std", "min", "max", "Dobb-E mean", "Dobb-E std"]
    title = f"{stats.k}-step actions ({a.count}); translations in metres, rotations as axis-angle radians"
    return title + "\n" + _table(header, rows, text_columns=1)


# ---------------------------------------------------------------- plot


def plot_stats(stats: DatasetStats, path: str | Path) -> Path:
    """Camera paths (top-down x-y, side y-z, relative to each first frame) and action histograms."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # matplotlib only when plotting
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    fig = Figure(figsize=(16, 11), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(3, 4)
    views = [(grid[0, :2], (0, 1), "top-down"), (grid[0, 2:], (1, 2), "side")]
    for cell, (u, v), title in views:
        ax = fig.add_subplot(cell)
        lines = [p[:, [u, v]] for p in stats.paths]
        colors = [f"C{i % 10}" for i in range(len(lines))]
        ax.add_collection(LineCollection(lines, colors=colors, linewidths=0.8, alpha=0.7))
        ax.plot(0, 0, "k+")  # every path starts at its first frame
        ax.autoscale_view()
        ax.set_aspect("equal", adjustable="datalim")
        ax.set(title=f"camera paths, {title}", xlabel=f"{AXES[u]} (m)", ylabel=f"{AXES[v]} (m)")
    for i, name in enumerate(AXES):
        ax = fig.add_subplot(grid[1 + i // 4, i % 4])
        if len(stats.action_samples):
            ax.hist(stats.action_samples[:, i], bins=60)
            ax.axvline(stats.actions.mean[i], color="k", linewidth=0.8)
        ax.set(
            title=f"action {name}",
            xlabel="rad" if name.startswith("r") else ("opening" if name == "gripper" else "m"),
        )
    fig.suptitle(f"{stats.root}: {stats.trajectories} trajectories, {stats.frames} frames, "
                 f"{stats.hours:.3g} h, k = {stats.k}")  # fmt: skip
    path = Path(path)
    fig.savefig(path)
    return path


# ---------------------------------------------------------------- CLI


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "stats",
        help="dataset counts, action statistics and a plot",
        description="Per task/home/env (and val split): trajectories, frames, hours. Statistics of "
        "every k-step relative action (x, y, z, rx, ry, rz, gripper) beside the original Dobb-E "
        "normalisation, and a PNG of camera paths and action histograms.",
    )
    p.add_argument("root", type=Path, metavar="ROOT", help="dataset root")
    p.add_argument("--k", type=_positive_int, default=8, help="frames spanned by one action (default 8)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--plot", type=Path, metavar="PNG", help="where to write the plot (default ROOT/stats.png)")
    g.add_argument("--no-plot", action="store_true", help="do not write a plot")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    root = Path(args.root)
    if not root.is_dir():
        print(f"stick-data stats: {root}: not a directory", file=sys.stderr)
        return 2
    stats = compute_stats(root, args.k, progress=True)
    for reason in stats.skipped:
        print(f"stick-data stats: skipped {reason}", file=sys.stderr)
    if stats.trajectories == 0:
        print(f"stick-data stats: no completed trajectories under {root}", file=sys.stderr)
        return 1
    plot = None if args.no_plot else plot_stats(stats, args.plot or root / "stats.png")
    if args.json:
        print(json.dumps(stats.to_json() | {"plot": None if plot is None else str(plot)}))
    else:
        print(format_counts(stats) + "\n\n" + format_actions(stats))
        if plot is not None:
            print(f"\nplot: {plot}")
    return 0
