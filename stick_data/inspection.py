"""``stick-data inspect`` and ``stick-data check``: look at one recording, validate a dataset.

``inspect`` answers "what is in this file?" for a ``.r3d`` or a trajectory folder (sizes, timing,
how far the camera moved, how much of the depth is usable). ``check`` answers "can training
trust this dataset?": every trajectory is validated against the contract of formats.md
section 2 by small check functions that return problem strings, so a damaged folder is
reported with everything that is wrong with it, never with a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import pose
from . import trajectory as layout
from .measures import DEFAULT_FPS, side_record, trajectory_fps, valid_fraction
from .progress import progress_bar
from .r3d import FrameError, R3DError, R3DMetadata, R3DReader
from .suspects import find_suspects
from .video import VideoInfo, iter_video, probe_video

QUAT_TOLERANCE = 1e-3  # |norm - 1| allowed for label quaternions (writers round differently)
IDENTITY_TOLERANCE = 1e-6  # frame 0 must be the identity pose up to this
VIDEO_SIZE = (256, 256)
MAX_CONFIDENCE = 2  # Record3D confidence: 0 low, 1, 2 high
REQUIRED_FILES = (layout.VIDEO, layout.DEPTH, layout.LABELS, layout.COMPLETED)


def _describe(e: BaseException) -> str:
    """Exception text for a one-line message (lzfse raises ``lzfse.error`` with no text)."""
    return str(e) or f"{type(e).__module__}.{type(e).__name__}"


def _frames_note(bad: np.ndarray) -> str:
    """``"3 frame(s), first 7"`` for a boolean per-frame mask."""
    idx = np.flatnonzero(bad)
    return f"{len(idx)} frame(s), first {idx[0]}"


# ---------------------------------------------------------------- depth validity


@dataclass(frozen=True)
class DepthValidity:
    """Share of usable depth pixels (finite and > 0): holes and zeros do not help the policy."""

    overall: float
    worst: float
    worst_frame: int


def summarize_validity(fractions: Iterable[float]) -> DepthValidity:
    f = np.asarray(list(fractions), dtype=np.float64)
    worst = int(np.argmin(f))
    return DepthValidity(float(f.mean()), float(f[worst]), worst)


# ---------------------------------------------------------------- inspect


@dataclass
class Inspection:
    """What ``inspect`` reports; sizes are (width, height)."""

    path: str
    kind: str  # "r3d" or "trajectory"
    frames: int
    fps: float
    duration_s: float
    orientation: str | None  # None: a folder without metadata or conversion record
    rgb_stored: tuple[int, int] | None  # as the phone stored it
    rgb_landscape: tuple[int, int] | None  # after the orientation fix
    depth_stored: tuple[int, int] | None
    depth: tuple[int, int]  # after the orientation fix (r3d) / as stored (folder)
    path_length_m: float
    depth_validity: DepthValidity
    confidence: bool
    gripper_range: tuple[float, float] | None
    missing: dict[str, list[int]] | None = None  # r3d: absent members per kind
    bad_depth_frames: list[int] = field(default_factory=list)  # r3d: missing or corrupt
    video: VideoInfo | None = None  # folder
    conversion: dict | None = None  # folder: completed.txt


def _gripper_range(gripper: np.ndarray | None) -> tuple[float, float] | None:
    return None if gripper is None else (float(np.min(gripper)), float(np.max(gripper)))


def _source_sizes(md: R3DMetadata) -> dict:
    """The Inspection fields that come from Record3D metadata."""
    rows, cols = md.depth_shape
    return dict(
        fps=md.fps,
        duration_s=md.duration,
        orientation=md.orientation,
        rgb_stored=(md.width, md.height),
        rgb_landscape=md.rgb_size,
        depth_stored=(md.depth_width, md.depth_height),
        depth=(cols, rows),
    )


def inspect_r3d(path: Path) -> Inspection:
    """Scan a ``.r3d``: metadata, then every depth member (cheap next to JPEG decoding)."""
    with R3DReader(path) as reader:
        md = reader.metadata
        fractions, bad = [], []
        for i in range(len(reader)):
            try:
                fractions.append(valid_fraction(reader.read_depth(i)))
            except FrameError:
                fractions.append(0.0)
                bad.append(i)
        return Inspection(
            path=str(path),
            kind="r3d",
            frames=md.num_frames,
            path_length_m=pose.path_length(md.camera_to_world()),
            depth_validity=summarize_validity(fractions),
            confidence=reader.has_confidence,
            gripper_range=_gripper_range(md.gripper),
            missing=reader.missing,
            bad_depth_frames=bad,
            **_source_sizes(md),
        )


def inspect_trajectory(folder: Path) -> Inspection:
    """Inspect a converted folder; source sizes come from its metadata copy when it has one."""
    t = layout.Trajectory(folder)
    rel, gripper = t.labels()
    depth, problems = check_planes(folder / layout.DEPTH, np.float32)
    if problems:
        raise ValueError(f"{folder}: {problems[0]}")
    video = probe_video(t.video_path())
    info = side_record(t.conversion_info)
    raw = t.metadata()
    if raw is not None:
        source = _source_sizes(R3DMetadata.from_json(raw, folder / layout.METADATA))
    else:  # written by another tool: only what the folder itself says
        fps = trajectory_fps(t, video.fps or DEFAULT_FPS)
        source = dict(fps=fps, duration_s=len(rel) / fps, orientation=info.get("orientation"),
                      rgb_stored=None, rgb_landscape=None, depth_stored=None)  # fmt: skip
    source["depth"] = (depth.shape[2], depth.shape[1])
    return Inspection(
        path=str(folder),
        kind="trajectory",
        frames=len(rel),
        path_length_m=pose.path_length(rel),
        depth_validity=summarize_validity(valid_fraction(depth)),
        confidence=(folder / layout.CONFIDENCE).is_file(),
        gripper_range=_gripper_range(gripper),
        video=video,
        conversion=info,
        **source,
    )


def inspect_path(path: str | Path) -> Inspection:
    path = Path(path)
    if path.is_dir():
        if not (path / layout.LABELS).is_file():
            raise ValueError(f"{path}: not a trajectory folder (no {layout.LABELS})")
        return inspect_trajectory(path)
    return inspect_r3d(path)


def _size(s: tuple[int, int] | None) -> str:
    return "unknown" if s is None else f"{s[0]}x{s[1]}"


def format_inspection(r: Inspection) -> str:
    """Aligned ``label  value`` lines for people."""
    v = r.depth_validity
    rows = [
        ("path", r.path),
        ("kind", r.kind),
        ("frames", str(r.frames)),
        ("fps", f"{r.fps:g}"),
        ("duration", f"{r.duration_s:.2f} s"),
        ("orientation", r.orientation or "unknown"),
        ("rgb stored", _size(r.rgb_stored)),
        ("rgb landscape", _size(r.rgb_landscape)),
        ("depth stored", _size(r.depth_stored)),
        ("depth", _size(r.depth)),
        ("path length", f"{r.path_length_m:.3f} m"),
        ("depth valid", f"{v.overall:.1%} overall, worst {v.worst:.1%} (frame {v.worst_frame})"),
        ("confidence", "yes" if r.confidence else "no"),
        (
            "gripper",
            "unknown" if r.gripper_range is None else "{:.3f} .. {:.3f}".format(*r.gripper_range),
        ),
    ]
    if r.missing is not None:
        missing = [f"{kind} {len(idx)}" for kind, idx in r.missing.items() if idx]
        rows.append(("missing", ", ".join(missing) or "none"))
        rows.append(("bad depth frames", str(len(r.bad_depth_frames))))
    if r.video is not None:
        vi = r.video
        rows.append(("video", f"{vi.codec} {vi.width}x{vi.height}, {vi.frames} frames, {vi.fps:g} fps"))
    if r.conversion is not None:
        rows.append(("conversion", "" if r.conversion else "no record (completed.txt empty or absent)"))
        rows += [(f"  {k}", json.dumps(val) if not isinstance(val, str) else val) for k, val in r.conversion.items()]
    width = max(len(label) for label, _ in rows) + 2
    return "\n".join(f"{label:<{width}}{value}".rstrip() for label, value in rows)


def run_inspect(args: argparse.Namespace) -> int:
    try:
        result = inspect_path(args.path)
    except R3DError as e:
        print(f"stick-data inspect: {e.path}: {e.problem}", file=sys.stderr)
        return 2
    except Exception as e:  # lzfse, PyAV, json... all raise their own types: one line each
        text = _describe(e)
        where = "" if str(args.path) in text else f"{args.path}: "
        print(f"stick-data inspect: {where}{text}", file=sys.stderr)
        return 2
    print(json.dumps(asdict(result)) if args.json else format_inspection(result))
    return 0


# ---------------------------------------------------------------- check


def check_required_files(folder: Path) -> list[str]:
    problems = [f"missing {name}" for name in REQUIRED_FILES if not (folder / name).is_file()]
    if not (folder / layout.COMPLETED).is_file():
        problems[-1] += " (conversion unfinished: the folder is not a complete trajectory)"
    if (folder / layout.ABANDONED).exists():
        problems.append(f"marked abandoned ({layout.ABANDONED})")
    return problems


def check_video(path: Path, quick: bool = False) -> tuple[int | None, list[str]]:
    """Frame count and problems; ``quick`` only demuxes, otherwise every frame is decoded."""
    try:
        info = probe_video(path)
    except Exception as e:  # PyAV raises many types for garbage
        reason = getattr(e, "strerror", None) or _describe(e)  # PyAV's str() repeats the path
        return None, [f"{path.name}: not a readable video ({reason})"]
    problems = []
    if (info.width, info.height) != VIDEO_SIZE:
        problems.append(f"{path.name}: frames are {info.width}x{info.height}, expected {VIDEO_SIZE[0]}x{VIDEO_SIZE[1]}")
    if info.frames == 0:
        problems.append(f"{path.name}: no frames")
    if quick or info.frames == 0:
        return info.frames, problems
    try:
        decoded = sum(1 for _ in iter_video(path))
    except Exception as e:
        return info.frames, problems + [f"{path.name}: decoding failed ({_describe(e)})"]
    if decoded != info.frames:
        problems.append(f"{path.name}: {decoded} frames decode out of {info.frames} stored")
    return decoded, problems


def check_planes(path: Path, dtype: type) -> tuple[np.ndarray | None, list[str]]:
    """Decompress a stacked depth or confidence file to ``(N, 192, 256)``."""
    try:
        planes = layout.read_planes(path, dtype)
    except Exception as e:  # lzfse.error has no text; read_planes raises ValueError
        rows, cols = layout.DEPTH_SHAPE
        want = f"(N, {rows}, {cols}) {np.dtype(dtype).name}"
        return None, [f"{path.name}: does not decompress to {want} ({_describe(e)})"]
    return planes, [f"{path.name}: no frames"] if len(planes) == 0 else []


def check_confidence_values(conf: np.ndarray) -> list[str]:
    bad = (conf > MAX_CONFIDENCE).any(axis=(1, 2))
    return [f"{layout.CONFIDENCE}: values above {MAX_CONFIDENCE} in {_frames_note(bad)}"] if bad.any() else []


def check_label_values(rel: np.ndarray, quats: np.ndarray, gripper: np.ndarray) -> list[str]:
    """The per-frame label invariants: unit quaternions, identity frame 0, finite xyz, gripper in [0, 1]."""
    problems = []
    off = np.abs(np.linalg.norm(quats, axis=1) - 1) > QUAT_TOLERANCE
    if off.any():
        problems.append(f"{layout.LABELS}: non-unit quaternion in {_frames_note(off)}")
    if not np.allclose(rel[0], np.eye(4), atol=IDENTITY_TOLERANCE):
        problems.append(f"{layout.LABELS}: frame 0 is not the identity pose")
    bad_xyz = ~np.isfinite(rel[:, :3, 3]).all(axis=1)
    if bad_xyz.any():
        problems.append(f"{layout.LABELS}: non-finite xyz in {_frames_note(bad_xyz)}")
    bad_grip = ~((gripper >= 0) & (gripper <= 1))  # NaN fails both comparisons
    if bad_grip.any():
        problems.append(f"{layout.LABELS}: gripper outside [0, 1] in {_frames_note(bad_grip)}")
    return problems


def check_labels(path: Path) -> tuple[int | None, list[str]]:
    try:
        text = path.read_bytes()
        rel, gripper = layout.parse_labels(text, layout.LABELS)
    except (OSError, ValueError) as e:  # JSON errors are ValueErrors too
        msg = _describe(e)
        return None, [msg if msg.startswith(layout.LABELS) else f"{layout.LABELS}: {msg}"]
    data = json.loads(text)  # parse_labels normalises quaternions; their norms need the raw values
    quats = np.array([data[str(i)]["quats"] for i in range(len(rel))], dtype=np.float64)
    return len(rel), check_label_values(rel, quats, gripper)


def check_frame_counts(counts: dict[str, int | None]) -> list[str]:
    """Every source that could be read must hold the same number of frames."""
    known = {name: n for name, n in counts.items() if n is not None}
    if len(set(known.values())) <= 1:
        return []
    return ["frame counts disagree: " + ", ".join(f"{name} {n}" for name, n in known.items())]


@dataclass
class TrajectoryCheck:
    folder: str
    problems: list[str]  # the contract is broken: training cannot use the folder
    suspicions: list[str] = field(default_factory=list)  # readable, but the demo looks wrong (stick_data.suspects)

    @property
    def good(self) -> bool:
        return not self.problems


def check_trajectory(t: layout.Trajectory, quick: bool = False) -> TrajectoryCheck:
    """Run every check on one folder and collect all problems (files absent are reported once)."""
    folder = t.folder
    problems = check_required_files(folder)
    counts: dict[str, int | None] = {}
    if (folder / layout.VIDEO).is_file():
        counts["video"], found = check_video(folder / layout.VIDEO, quick)
        problems += found
    if (folder / layout.DEPTH).is_file():
        depth, found = check_planes(folder / layout.DEPTH, np.float32)
        counts["depth"] = None if depth is None else len(depth)
        problems += found
    if (folder / layout.CONFIDENCE).is_file():
        conf, found = check_planes(folder / layout.CONFIDENCE, np.uint8)
        counts["confidence"] = None if conf is None else len(conf)
        problems += found + ([] if conf is None else check_confidence_values(conf))
    if (folder / layout.LABELS).is_file():
        counts["labels"], found = check_labels(folder / layout.LABELS)
        problems += found
    recorded = side_record(t.conversion_info).get("frames")
    if isinstance(recorded, int) and not isinstance(recorded, bool):
        counts[layout.COMPLETED] = recorded
    problems += check_frame_counts(counts)
    return TrajectoryCheck(str(folder), problems)


@dataclass
class DatasetCheck:
    root: str
    trajectories: list[TrajectoryCheck]

    @property
    def bad(self) -> list[TrajectoryCheck]:
        return [t for t in self.trajectories if not t.good]

    @property
    def suspicious(self) -> list[TrajectoryCheck]:
        return [t for t in self.trajectories if t.good and t.suspicions]

    def summary(self) -> str:
        n, b, s = len(self.trajectories), len(self.bad), len(self.suspicious)
        return f"{n} trajectories: {n - b - s} good, {b} bad, {s} suspicious"


def check_dataset(root: str | Path, quick: bool = False, progress: bool = True, suspects: bool = True) -> DatasetCheck:
    """Check every trajectory under ``root``, finished or not (unfinished ones are bad); then look
    for suspicious demos among the good ones (``stick_data.suspects``)."""
    found = layout.find_trajectories(root, include_incomplete=True)
    bar = progress_bar(found, unit="traj", desc="check", disable=not progress, file=sys.stderr)
    checks = [check_trajectory(t, quick) for t in bar]
    if suspects:
        good = [layout.Trajectory(c.folder) for c in checks if c.good]
        reasons = find_suspects(good, Path(root), quick=quick, progress=progress)
        for c in checks:
            c.suspicions = reasons.get(Path(c.folder), [])
    return DatasetCheck(str(root), checks)


def quarantine_flagged(result: DatasetCheck) -> list[tuple[str, Path]]:
    """Move every suspicious demo, and every bad one that was completed, out of the dataset."""
    from .quarantine import quarantine

    moved = []
    for t in result.trajectories:
        complete = (Path(t.folder) / layout.COMPLETED).is_file()
        if t.suspicions or (t.problems and complete):
            moved.append((t.folder, quarantine(result.root, t.folder, t.problems + t.suspicions)))
    return moved


def run_check(args: argparse.Namespace) -> int:
    root = Path(args.root)
    if not root.is_dir():
        print(f"stick-data check: {root}: not a directory", file=sys.stderr)
        return 2
    result = check_dataset(root, quick=args.quick, suspects=not args.no_suspects)
    if not result.trajectories:
        print(f"stick-data check: no trajectories under {root} (expected <Task>/<Home>/<Env>/<recording>/)",
              file=sys.stderr)  # fmt: skip
        return 1
    if args.json:
        print(json.dumps({
            "root": result.root,
            "total": len(result.trajectories),
            "bad": [asdict(t) for t in result.bad],
            "suspicious": [asdict(t) for t in result.suspicious],
            "good": [t.folder for t in result.trajectories if t.good and not t.suspicions],
        }))  # fmt: skip
    else:
        for t in result.trajectories:
            name = Path(t.folder).relative_to(root)
            lines = [f"BAD {name}: {p}" for p in t.problems] + [f"SUSPECT {name}: {s}" for s in t.suspicions]
            for line in lines:
                print(line)
        print(result.summary())
    if args.quarantine:
        moved = quarantine_flagged(result)
        for folder, target in moved:
            print(
                f"quarantined {Path(folder).relative_to(root)} -> {target}",
                file=sys.stderr if args.json else sys.stdout,
            )
        print(
            f"{len(moved)} trajectories moved to {root / '.quarantine'}", file=sys.stderr if args.json else sys.stdout
        )
    failed = result.bad or (args.strict and result.suspicious)
    return 1 if failed else 0


# ---------------------------------------------------------------- CLI


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "inspect",
        help="describe one .r3d recording or trajectory folder",
        description="Sizes, fps, frame count, duration, orientation, camera path length, depth "
        "validity, confidence, gripper range; for a .r3d the missing members, for a trajectory "
        "folder the video and the conversion record. Exit code 2 for unreadable input.",
    )
    p.add_argument("path", type=Path, metavar="PATH", help="a .r3d file or a trajectory folder")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(handler=run_inspect)

    c = sub.add_parser(
        "check",
        help="validate every trajectory of a dataset",
        description="Validate every trajectory under ROOT (files present, video decodable at "
        "256x256, depth/confidence shapes, labels, frame counts agree) and flag suspicious demos "
        "(pose jumps, a gripper that never closes on a grasping task, too short or long, depth mostly "
        "invalid, frozen video, a start far from the others). Lists every problem (BAD) and suspicion "
        "(SUSPECT). Exit code 0 if at least one trajectory was found and none is bad (with --strict: "
        "and none is suspicious).",
    )
    c.add_argument("root", type=Path, metavar="ROOT", help="dataset root (<Task>/<Home>/<Env>/<recording>/)")
    c.add_argument("--quick", action="store_true", help="only demux the videos instead of decoding every frame")
    c.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    c.add_argument("--no-suspects", action="store_true", help="only check the files, not whether the demos look right")
    c.add_argument("--strict", action="store_true", help="exit code 1 for suspicious demos too")
    c.add_argument("--quarantine", action="store_true",
                   help="move suspicious demos and broken complete ones to ROOT/.quarantine/ (never deleted; "
                        "`stick-data convert` does not bring them back)")  # fmt: skip
    c.set_defaults(handler=run_check)
