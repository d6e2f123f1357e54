"""``stick-data convert``: ``.r3d`` recordings -> HoNY trajectory folders, atomically and in parallel.

Per recording: RGB decoded at reduced size in the JPEG decoder and squashed to 256x256, encoded
as H.264; depth and confidence stacked into single LZFSE streams (when the source frames need
no change, their LZFSE blocks are concatenated as they are, which is byte-exact and skips
recompression); relative poses and gripper openings into ``labels.json``; the metadata copied.
Everything is built in a hidden temporary folder and renamed into place with ``completed.txt``
already inside, so a folder that looks complete is complete. Bad input fails one recording with
a one-line reason, never the batch.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import os
import shutil
import sys
import time
import uuid
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from . import __version__, image, pose
from . import trajectory as layout
from .atomic import replace_folder
from .precision import BF16_OPENING_BOUND, LABELER_PRECISIONS
from .progress import progress_bar
from .quarantine import is_quarantined, quarantine_folder
from .r3d import FrameError, R3DError, R3DReader
from .video import H264Writer, VideoSettings

_LZFSE_END = b"bvx$"


@dataclass(frozen=True)
class ConvertOptions:
    out: Path
    task: str
    home: str
    env: str
    val: bool = False
    gripper_model: Path | None = None
    gripper_from_metadata: bool = False
    gripper_filter: int | None = None  # temporal median window for model predictions (1 = off; None: the labeler's)
    gripper_precision: str = "fp32"  # the original labeler's arithmetic (precision.LABELER_PRECISIONS)
    overwrite: bool = False
    max_bad_frames: float = 0.05  # fraction of repaired RGB (or blank depth) frames tolerated
    video: VideoSettings = field(default_factory=VideoSettings)
    threads: int = 1  # decoding threads inside one recording

    def gripper_source(self) -> str:
        return "metadata" if self.gripper_from_metadata else f"model:{self.gripper_model}"


@dataclass
class ConversionResult:
    source: str
    status: str  # "converted" | "skipped" | "failed"
    output: str | None = None
    frames: int = 0
    message: str = ""
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0


class ConversionError(ValueError):
    """Bad input that fails one recording."""


# ---------------------------------------------------------------- frames


@dataclass
class _Frame:
    rgb: np.ndarray | None  # 256x256 RGB, None if the JPEG was bad
    depth: np.ndarray | None  # landscape depth, None if missing/corrupt
    depth_bytes: bytes | None  # the source LZFSE stream (for byte-exact pass-through)
    conf: np.ndarray | None
    conf_bytes: bytes | None
    rgb_error: str | None = None
    depth_error: str | None = None
    label_input: np.ndarray | None = None  # what the gripper labeler reads of this frame (labeler.prepare)


def _read_frame(reader: R3DReader, i: int, labeler=None) -> _Frame:
    f = _Frame(None, None, None, None, None)
    try:
        if labeler is not None and labeler.reads_full_frame:  # one full decode serves both
            full = reader.read_rgb(i)
            f.rgb, f.label_input = image.resize_to_model(full), labeler.prepare(full)
        else:
            f.rgb = image.resize_to_model(reader.read_rgb(i, image.MODEL_FRAME_SIZE))
            f.label_input = f.rgb
    except FrameError as e:
        f.rgb_error = str(e)
    try:
        f.depth_bytes = reader.read_depth_bytes(i)
        f.depth = reader.decode_plane(f.depth_bytes, np.float32, f"rgbd/{i}.depth")
    except FrameError as e:
        f.depth, f.depth_bytes, f.depth_error = None, None, str(e)
    if reader.has_confidence:
        try:
            f.conf_bytes = reader.read_confidence_bytes(i)
            f.conf = reader.decode_plane(f.conf_bytes, np.uint8, f"rgbd/{i}.conf")
        except FrameError:
            f.conf, f.conf_bytes = None, None
    return f


def _frames(reader: R3DReader, threads: int, labeler=None) -> Iterator[_Frame]:
    """Frames in order; with threads > 1 decoding runs ahead in a pool (cv2 and lzfse release
    the GIL) while the caller encodes video."""
    n = len(reader)
    if threads <= 1:
        for i in range(n):
            yield _read_frame(reader, i, labeler)
        return
    lookahead = threads * 4
    with ThreadPoolExecutor(threads) as pool:
        pending = [pool.submit(_read_frame, reader, i, labeler) for i in range(min(n, lookahead))]
        for i in range(n):
            frame = pending[i].result()
            pending[i] = None  # free memory as we go
            if i + lookahead < n:
                pending.append(pool.submit(_read_frame, reader, i + lookahead, labeler))
            yield frame


class _PlaneStack:
    """Collects per-frame depth (or confidence) planes into one LZFSE stream.

    Source LZFSE streams are kept as they are while every frame is usable unchanged; the first
    frame that needs a change (orientation, resampling, a blank for a bad frame) switches to
    decoded arrays, compressed once at the end.
    """

    def __init__(self, dtype: type, blank: float, passthrough: bool):
        self.dtype, self.blank = dtype, blank
        self.streams: list[bytes] | None = [] if passthrough else None
        self.planes: list[np.ndarray] = []

    def add(self, plane: np.ndarray | None, stream: bytes | None) -> None:
        if plane is None:
            plane = np.full(layout.DEPTH_SHAPE, self.blank, self.dtype)
            stream = None
        elif plane.shape != layout.DEPTH_SHAPE:
            plane = cv2.resize(plane, layout.DEPTH_SHAPE[::-1], interpolation=cv2.INTER_NEAREST)
            stream = None
        if self.streams is not None and (stream is None or not stream.endswith(_LZFSE_END)):
            self.streams = None  # fall back: rebuild from planes
        if self.streams is not None:
            self.streams.append(stream[: -len(_LZFSE_END)])
        self.planes.append(plane)

    def write(self, path: Path) -> None:
        if self.streams is not None:
            path.write_bytes(b"".join(self.streams) + _LZFSE_END)
        else:
            layout.write_planes(path, np.stack(self.planes).astype(self.dtype, copy=False))


# ---------------------------------------------------------------- one recording

_labelers: dict[str, object] = {}


def _labeler(path: Path, precision: str = "fp32"):
    """Our labeler or the original Dobb-E ``gripper_model.pth`` (``gripper.load_labeler`` tells them apart)."""
    from .gripper import load_labeler  # torch is imported only when a model is used

    key = f"{path}|{precision}"
    if key not in _labelers:
        if multiprocessing.parent_process() is not None:  # a pool worker: one core each
            import torch

            torch.set_num_threads(1)
        _labelers[key] = load_labeler(path, precision=precision)
    return _labelers[key]


def output_folder(src: Path, options: ConvertOptions) -> Path:
    key = layout.TrajectoryKey(options.task, options.home, options.env, src.stem, options.val)
    return key.folder(options.out)


def _source_id(src: Path) -> dict:
    st = src.stat()
    return {"source": str(src.resolve()), "source_size": st.st_size, "source_mtime_ns": st.st_mtime_ns}


def _is_up_to_date(final: Path, src: Path) -> bool:
    if not (final / layout.COMPLETED).is_file():
        return False
    info = layout.Trajectory(final).conversion_info()
    # Folders written by other tools carry no source record: trust their completed marker.
    now = _source_id(src)
    return all(info.get(key, now[key]) == now[key] for key in ("source_size", "source_mtime_ns"))


def _remove_stale_temporaries(final: Path) -> None:
    for stale in final.parent.glob(f".{final.name}.tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)


def convert_recording(src: str | os.PathLike, options: ConvertOptions) -> ConversionResult:
    """Convert one ``.r3d``; never raises for bad input (the result says what went wrong)."""
    src = Path(src)
    t0 = time.perf_counter()
    result = ConversionResult(source=str(src), status="failed")
    try:
        if not src.is_file():
            raise ConversionError("file not found")
        final = output_folder(src, options)
        result.output = str(final)
        if is_quarantined(options.out, final):  # set aside by `stick-data check --quarantine`: stays out
            result.status = "skipped"
            result.message = f"quarantined ({quarantine_folder(options.out, final)}; move it back to use it)"
            return result
        if not options.overwrite and _is_up_to_date(final, src):
            result.status, result.message = "skipped", "already converted"
            result.frames = len(layout.Trajectory(final).labels()[1])
            return result
        final.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale_temporaries(final)
        tmp = final.parent / f".{final.name}.tmp-{uuid.uuid4().hex[:8]}"
        tmp.mkdir()
        try:
            result.frames, result.warnings = _build(src, tmp, options)
            replace_folder(tmp, final)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        result.status = "converted"
    except (R3DError, ConversionError, FrameError) as e:
        result.message = e.problem if isinstance(e, R3DError) else str(e)
    except Exception as e:  # a bug or an unforeseen damage: still only this recording fails
        result.message = f"unexpected {type(e).__name__}: {e}"
    finally:
        result.seconds = time.perf_counter() - t0
    return result


def _build(src: Path, out: Path, options: ConvertOptions) -> tuple[int, list[str]]:
    warnings: list[str] = []
    with R3DReader(src) as reader:
        md = reader.metadata
        n = md.num_frames
        if options.gripper_from_metadata and md.gripper is None:
            raise ConversionError("no 'gripper' metadata key (use --gripper-model to label frames)")
        labeler = None if options.gripper_from_metadata else _labeler(options.gripper_model, options.gripper_precision)
        exact_depth = md.depth_shape == layout.DEPTH_SHAPE and not md.portrait
        if md.depth_shape != layout.DEPTH_SHAPE:
            warnings.append(f"depth resampled from {md.depth_shape[1]}x{md.depth_shape[0]} to 256x192 (nearest)")
        depth = _PlaneStack(np.float32, np.nan, passthrough=exact_depth)
        conf = _PlaneStack(np.uint8, 0, passthrough=exact_depth) if reader.has_confidence else None

        bad_rgb: list[int] = []
        bad_depth: list[int] = []
        predictions: list = []  # futures of per-batch openings
        batch: list[np.ndarray] = []
        with H264Writer(out / layout.VIDEO, image.MODEL_FRAME_SIZE, image.MODEL_FRAME_SIZE, md.fps,
                        options.video) as video, ThreadPoolExecutor(1) as inference:  # fmt: skip

            def emit(frame: _Frame) -> None:
                video.write(frame.rgb)
                if labeler is not None:
                    batch.append(frame.label_input)
                    # inferred beside decoding (ONNX Runtime and torch free the GIL)
                    if len(batch) == labeler.batch_size:
                        predictions.append(inference.submit(labeler.predict_prepared, np.stack(batch)))
                        batch.clear()

            previous, leading = None, 0  # leading: bad frames before the first good one
            for i, frame in enumerate(_frames(reader, options.threads, labeler)):
                if frame.depth is None:
                    bad_depth.append(i)
                depth.add(frame.depth, frame.depth_bytes)
                if conf is not None:
                    conf.add(frame.conf, frame.conf_bytes)
                if frame.rgb is None:
                    bad_rgb.append(i)
                    if previous is None:
                        leading += 1
                        continue
                else:
                    previous = frame
                for _ in range(leading + 1):  # a bad first frame takes the first good one
                    emit(previous)
                leading = 0
            if previous is None:
                raise ConversionError(f"no decodable RGB frame among {n}")
            limit = options.max_bad_frames * n
            if len(bad_rgb) > limit:
                raise ConversionError(
                    f"{len(bad_rgb)}/{n} RGB frames missing or corrupt (limit {options.max_bad_frames:.0%})"
                )
            if len(bad_depth) > limit:
                raise ConversionError(
                    f"{len(bad_depth)}/{n} depth frames missing or corrupt (limit {options.max_bad_frames:.0%})"
                )
            if labeler is not None and batch:
                predictions.append(inference.submit(labeler.predict_prepared, np.stack(batch)))

        if bad_rgb:
            warnings.append(f"{len(bad_rgb)} bad RGB frame(s) repeated from a neighbour: {_ranges(bad_rgb)}")
        if bad_depth:
            warnings.append(f"{len(bad_depth)} bad depth frame(s) stored as invalid (NaN): {_ranges(bad_depth)}")
        if labeler is not None:
            from .gripper import median_filter

            window = options.gripper_filter or labeler.default_filter
            gripper = median_filter(np.concatenate([p.result() for p in predictions]), window)
        else:
            gripper = md.gripper
        rel = pose.relative_poses(md.camera_to_world(), md.orientation)

        depth.write(out / layout.DEPTH)
        if conf is not None:
            conf.write(out / layout.CONFIDENCE)
        (out / layout.LABELS).write_text(layout.labels_to_json(rel, gripper))
        (out / layout.METADATA).write_text(json.dumps(md.raw))
        info = {
            "converter": f"stick_data {__version__}",
            **_source_id(src),
            "frames": n,
            "orientation": md.orientation,
            "axis_change": md.orientation,  # which P the labels used (robot side needs it)
            "fps": md.fps,
            "gripper_source": options.gripper_source(),
            "gripper_model_format": labeler.format if labeler is not None else None,  # ours or the original's file
            "gripper_precision": labeler.precision if labeler is not None else None,
            "bad_rgb_frames": bad_rgb,
            "bad_depth_frames": bad_depth,
            "warnings": warnings,
        }
        (out / layout.COMPLETED).write_text(json.dumps(info, indent=1) + "\n")  # written last
    return n, warnings


def _ranges(indices: Sequence[int]) -> str:
    """``[1, 2, 3, 7]`` -> ``"1-3, 7"`` for short, readable messages."""
    parts, start = [], None
    for a, b in zip(indices, list(indices[1:]) + [None], strict=True):
        start = a if start is None else start
        if b != a + 1:
            parts.append(f"{start}-{a}" if start != a else f"{a}")
            start = None
    return ", ".join(parts[:8]) + (" ..." if len(parts) > 8 else "")


# ---------------------------------------------------------------- batches


def collect_inputs(inputs: Sequence[str | os.PathLike]) -> list[Path]:
    """``.r3d`` files and folders (searched recursively), de-duplicated, in a stable order.
    Paths that do not exist are kept so that they are reported as failed."""
    found: list[Path] = []
    for item in map(Path, inputs):
        found.extend(sorted(item.rglob("*.r3d")) if item.is_dir() else [item])
    seen, unique = set(), []
    for p in found:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def select_shard(paths: Sequence[Path], shard: tuple[int, int] | None) -> list[Path]:
    """Shard ``I/N`` (0 <= I < N) takes every N-th input of the sorted list, starting at I:
    machines given the same inputs split them with no coordination."""
    if shard is None:
        return list(paths)
    i, n = shard
    return [p for j, p in enumerate(sorted(paths, key=str)) if j % n == i]


def _worker_init() -> None:
    cv2.setNumThreads(1)  # parallelism comes from the processes


def convert_batch(paths: Sequence[Path], options: ConvertOptions, workers: int = 0,
                  progress: bool = True) -> list[ConversionResult]:  # fmt: skip
    """Convert many recordings, in parallel over recordings and, when there are fewer recordings
    than cores, inside them. Results keep the input order."""
    cores = os.cpu_count() or 1
    workers = max(1, min(workers or cores, len(paths) or 1))
    options = dataclasses.replace(options, threads=max(1, cores // workers))
    duplicate = _duplicate_outputs(paths, options)
    results: dict[int, ConversionResult] = {
        j: ConversionResult(str(paths[j]), "failed", message=msg) for j, msg in duplicate.items()
    }
    todo = [(j, p) for j, p in enumerate(paths) if j not in results]
    bar = progress_bar(total=len(todo), unit="rec", desc="convert", disable=not progress, file=sys.stderr)
    try:
        if workers == 1:
            for j, p in todo:
                results[j] = convert_recording(p, options)
                _report(bar, results[j])
        else:
            unfinished = _run_pool(todo, options, workers, results, bar)
            for j, p in unfinished:  # a worker died: isolate the culprit, one process each
                left = _run_pool([(j, p)], options, 1, results, bar)
                if left:
                    results[j] = ConversionResult(str(p), "failed", message="worker process crashed")
                    _report(bar, results[j])
    finally:
        bar.close()
    return [results[j] for j in range(len(paths))]


def _run_pool(todo: list[tuple[int, Path]], options: ConvertOptions, workers: int,
              results: dict[int, ConversionResult], bar: tqdm) -> list[tuple[int, Path]]:  # fmt: skip
    """Run jobs in a spawn-context process pool; returns the jobs a crashed worker left undone."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init) as pool:
        futures = {pool.submit(convert_recording, p, options): (j, p) for j, p in todo}
        unfinished = []
        for fut in as_completed(futures):
            j, p = futures[fut]
            try:
                results[j] = fut.result()
            except BrokenProcessPool:
                unfinished.append((j, p))
                continue
            _report(bar, results[j])
    return sorted(unfinished)


def _duplicate_outputs(paths: Sequence[Path], options: ConvertOptions) -> dict[int, str]:
    """Two inputs with the same file name would write the same trajectory folder."""
    first: dict[Path, Path] = {}
    dup = {}
    for j, p in enumerate(paths):
        out = output_folder(p, options)
        if out in first:
            dup[j] = f"same output folder as {first[out]} (rename one of the files)"
        else:
            first[out] = p
    return dup


def _report(bar: tqdm, r: ConversionResult) -> None:
    bar.update(1)
    if r.status == "failed":
        bar.write(f"FAILED {r.source}: {r.message}", file=sys.stderr)
    for w in r.warnings:
        bar.write(f"warning {r.source}: {w}", file=sys.stderr)


def summarize(results: Sequence[ConversionResult], seconds: float) -> str:
    counts = {s: sum(r.status == s for r in results) for s in ("converted", "skipped", "failed")}
    frames = sum(r.frames for r in results if r.status == "converted")
    rate = f", {frames / seconds:.0f} frames/s" if seconds > 0 and frames else ""
    lines = [f"{counts['converted']} converted, {counts['skipped']} skipped, {counts['failed']} failed "
             f"({frames} frames in {seconds:.1f} s{rate})"]  # fmt: skip
    lines += [f"  failed  {r.source}: {r.message}" for r in results if r.status == "failed"]
    return "\n".join(lines)


# ---------------------------------------------------------------- CLI


def _shard(text: str) -> tuple[int, int]:
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"shard must look like I/N, got {text!r}") from None
    if n < 1 or not 0 <= i < n:
        raise argparse.ArgumentTypeError(f"shard I/N needs 0 <= I < N, got {text!r}")
    return i, n


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert",
        help="convert .r3d recordings into HoNY trajectory folders",
        description="Convert Record3D .r3d recordings into ROOT/TASK/HOME/ENV[_val]/<file stem>/. "
        "Resumable: completed trajectories are skipped, partial ones redone. Exit code 0 only if "
        "no recording failed.",
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT", help=".r3d files or folders searched recursively")
    p.add_argument("--out", required=True, type=Path, metavar="ROOT", help="dataset root")
    p.add_argument("--task", required=True, help="task folder name, e.g. Drawer_Opening")
    p.add_argument("--home", required=True, help="home folder name, e.g. Home1")
    p.add_argument("--env", required=True, help="environment folder name, e.g. Env1")
    p.add_argument("--val", action="store_true", help="write into ENV_val (the validation split)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--gripper-model", type=Path, metavar="PATH",
                   help="gripper labeler that reads the opening from each frame: ours (`stick-data gripper train`) "
                        "or the original Dobb-E gripper_model.pth")  # fmt: skip
    g.add_argument("--gripper-from-metadata", action="store_true",
                   help="take the opening from the recording's 'gripper' metadata key (simulated Stick)")  # fmt: skip
    p.add_argument("--gripper-filter", type=int, default=None, metavar="N",
                   help="temporal median window over model predictions, odd (1 = off; default: 5 for our "
                        "labeler, 1 for the original Dobb-E gripper_model.pth, which labels every frame alone)")  # fmt: skip
    p.add_argument("--gripper-precision", choices=LABELER_PRECISIONS, default="fp32",
                   help="arithmetic of the original Dobb-E gripper_model.pth: fp32 (default) gives the original's "
                        "openings; bf16 runs 2-3x faster on CPUs with AMX or AVX512-BF16, its openings within "
                        f"{BF16_OPENING_BOUND} of fp32's")  # fmt: skip
    p.add_argument("--workers", type=int, default=0, metavar="N", help="parallel processes (default: one per core)")
    p.add_argument("--shard", type=_shard, metavar="I/N",
                   help="convert only shard I of N (0-based) of the sorted inputs, e.g. $SLURM_ARRAY_TASK_ID/16")  # fmt: skip
    p.add_argument("--overwrite", action="store_true", help="redo trajectories that are already complete")
    p.add_argument("--max-bad-frames", type=float, default=0.05, metavar="F",
                   help="reject a recording when more than this fraction of its RGB or depth frames are missing or corrupt (default 0.05); fewer are repaired and reported")  # fmt: skip
    p.add_argument("--crf", type=int, default=VideoSettings.crf, help="H.264 quality, lower is better (default 30)")
    p.add_argument("--preset", default=VideoSettings.preset, help="x264 preset (default veryfast)")
    p.add_argument("--json", action="store_true", help="print one JSON result per recording on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if not args.gripper_from_metadata and args.gripper_model is None:
        print("stick-data convert: say where gripper openings come from: --gripper-model PATH "
              "(train one with `stick-data gripper train`) or --gripper-from-metadata", file=sys.stderr)  # fmt: skip
        return 2
    if args.gripper_filter is not None and (args.gripper_filter < 1 or args.gripper_filter % 2 == 0):
        print("stick-data convert: --gripper-filter must be an odd number >= 1", file=sys.stderr)
        return 2
    if args.gripper_model is not None:
        try:
            _labeler(args.gripper_model, args.gripper_precision)  # fail fast, once, before the batch
        except ValueError as e:
            print(f"stick-data convert: {e}", file=sys.stderr)
            return 2
    options = ConvertOptions(
        out=args.out, task=args.task, home=args.home, env=args.env, val=args.val,
        gripper_model=args.gripper_model, gripper_from_metadata=args.gripper_from_metadata,
        gripper_filter=args.gripper_filter, gripper_precision=args.gripper_precision, overwrite=args.overwrite,
        max_bad_frames=args.max_bad_frames, video=VideoSettings(crf=args.crf, preset=args.preset, gop=VideoSettings.gop),
    )  # fmt: skip
    paths = select_shard(collect_inputs(args.inputs), args.shard)
    if not paths:
        print(
            "stick-data convert: no .r3d files in the inputs" + (" for this shard" if args.shard else ""),
            file=sys.stderr,
        )
        return 0 if args.shard else 2
    t0 = time.perf_counter()
    results = convert_batch(paths, options, workers=args.workers, progress=not args.quiet)
    if args.json:
        for r in results:
            print(json.dumps(asdict(r)))
    print(summarize(results, time.perf_counter() - t0), file=sys.stderr if args.json else sys.stdout)
    return 1 if any(r.status == "failed" for r in results) else 0
