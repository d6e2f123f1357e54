"""Training-loader throughput: ``policy.data.StickDataset`` (decode once, memory-mapped) vs per-sample
random access into the mp4 (the usual LeRobot-style loader), same run, same DataLoader settings.

Input: 8 synthetic recordings x 120 frames converted by ``stick-data convert`` (made once and kept).
Both loaders return the same samples (checked): uint8 256x256 RGB, float32 depth, normalized
action. The baseline opens the video, seeks to the keyframe before the frame and decodes up to it
for every sample (PyAV); it gets its depth and actions from memory, so it pays for video only.
Random order, batch 32, 0 and 2 DataLoader workers (worker start-up included, as in training).

    .venv/bin/python bench/bench_loader.py
"""

from __future__ import annotations

import multiprocessing
import shutil
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import av
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from policy.data import DataConfig, StickDataset, discover
from stick_data import convert, synthetic
from stick_data.trajectory import find_trajectories
from stick_data.video import read_video

N_RECORDINGS, N_FRAMES, BATCH = 8, 120, 32
WORKERS = (0, 2)
BASELINE_BATCHES = 6  # the baseline is slow: time a few random batches, not an epoch


def make_dataset(workdir: Path) -> Path:
    root = workdir / "root"
    if len(find_trajectories(root)) == N_RECORDINGS:
        return root
    paths = []
    for i in range(N_RECORDINGS):
        p = workdir / "rec" / f"demo{i:02d}.r3d"
        if not p.exists():
            synthetic.make_recording(p, N_FRAMES, rgb_size=(640, 360), seed=200 + i)
        paths.append(p)
    opts = convert.ConvertOptions(out=root, task="Drawer_Opening", home="Home1", env="Env1", gripper_from_metadata=True)
    results = convert.convert_batch(paths, opts, progress=False)
    assert all(r.status == "converted" for r in results), [r.message for r in results if r.status != "converted"]
    return root


def decode_frame(path: Path, index: int) -> np.ndarray:
    """Random access into an mp4: seek to the keyframe at or before ``index``, decode forward to it.

    RGB conversion on one thread: swscale's automatic thread pool, once used in a process, makes
    PyAV hang in the DataLoader workers that process forks.
    """
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        target = (s.start_time or 0) + round(index / float(s.average_rate) / float(s.time_base))
        c.seek(target, stream=s, backward=True)
        for frame in c.decode(s):
            if frame.pts >= target:
                return frame.to_ndarray(format="rgb24", threads=1)
    raise IndexError(f"{path}: no frame {index}")


class SeekDecodeDataset(Dataset):
    """The baseline: same samples as ``StickDataset``, the RGB frame decoded per sample."""

    def __init__(self, reference: StickDataset):
        self.ref = reference
        self.videos = [t.video_path() for t in reference.trajectories]
        self.depth = [t.depth() for t in reference.trajectories]

    def __len__(self) -> int:
        return len(self.ref)

    def __getitem__(self, i: int) -> dict:
        j, f = (int(v) for v in self.ref.index[i])
        raw = self.ref.actions_raw[i]
        return {
            "rgb": torch.from_numpy(decode_frame(self.videos[j], f)),
            "depth": torch.from_numpy(self.depth[j][f].copy()),
            "action": torch.from_numpy(self.ref.stats.normalize(raw).astype(np.float32)),
            "action_raw": torch.from_numpy(raw.copy()),
            "trajectory": j,
            "frame": f,
        }


def samples_per_s(dataset: Dataset, workers: int, max_batches: int | None = None) -> float:
    generator = torch.Generator().manual_seed(0)
    t0 = time.perf_counter()
    loader = DataLoader(dataset, batch_size=BATCH, shuffle=True, num_workers=workers, generator=generator)
    n = 0
    for b, batch in enumerate(loader):
        n += len(batch["rgb"])
        if max_batches is not None and b + 1 >= max_batches:
            break
    return n / (time.perf_counter() - t0)


def check_same_samples(ours: StickDataset, baseline: SeekDecodeDataset) -> None:
    frames = read_video(ours.trajectories[0].video_path())
    for i in (0, 17, 45, len(ours.samples_of(0)) - 1):
        assert torch.equal(ours[i]["rgb"], torch.from_numpy(frames[i])), f"cache frame {i} differs"
        assert torch.equal(baseline[i]["rgb"], ours[i]["rgb"]), f"seek-decoded frame {i} differs"


def build_cache(root: Path) -> tuple[float, float]:
    """Seconds to build the cache from scratch, and to reopen it; checks both loaders' frames."""
    for t in find_trajectories(root):
        shutil.rmtree(t.folder / ".cache", ignore_errors=True)
    cfg = DataConfig(root=str(root))
    trajectories = [t for t, _ in discover(cfg)]
    t0 = time.perf_counter()
    ours = StickDataset(trajectories, cfg)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    StickDataset(trajectories, cfg)
    reopen_s = time.perf_counter() - t0
    check_same_samples(ours, SeekDecodeDataset(ours))
    return build_s, reopen_s


def run(workdir: Path) -> dict:
    root = make_dataset(Path(workdir))
    # In a helper process: stick_data.video decodes with swscale threads, which would leave this
    # process unable to decode in forked workers (the baseline's workers).
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as helper:
        build_s, reopen_s = helper.submit(build_cache, root).result()
    cfg = DataConfig(root=str(root))
    ours = StickDataset([t for t, _ in discover(cfg)], cfg)
    baseline = SeekDecodeDataset(ours)
    rows = []
    for w in WORKERS:
        rows.append({"loader": "per-sample seek + decode (PyAV)", "workers": w,
                     "samples_per_s": samples_per_s(baseline, w, BASELINE_BATCHES)})  # fmt: skip
        rows.append({"loader": "StickDataset (decoded once, memmap)", "workers": w,
                     "samples_per_s": samples_per_s(ours, w)})  # fmt: skip
    frames = N_RECORDINGS * N_FRAMES
    return {"samples": len(ours), "frames": frames, "cache_build_s": build_s, "cache_reopen_s": reopen_s, "rows": rows}


def markdown(r: dict) -> str:
    base = {row["workers"]: row["samples_per_s"] for row in r["rows"] if row["loader"].startswith("per-sample")}
    lines = [
        "## Training loader (`policy.data`)",
        "",
        f"{N_RECORDINGS} converted recordings x {N_FRAMES} frames ({r['samples']} samples, k = 8), random order, "
        f"batch {BATCH}; each row is a DataLoader epoch including worker start-up (the baseline: "
        f"{BASELINE_BATCHES} batches). Baseline measured in the same run.",
        "",
        "| loader | workers | samples/s | vs baseline |",
        "| --- | ---: | ---: | ---: |",
    ]
    for row in r["rows"]:
        ratio = row["samples_per_s"] / base[row["workers"]]
        lines.append(f"| {row['loader']} | {row['workers']} | {row['samples_per_s']:.0f} | {ratio:.1f}x |")
    lines += [
        "",
        f"One-time cost: decoding the {r['frames']} frames and depth into the cache took {r['cache_build_s']:.2f} s "
        f"({r['frames'] / r['cache_build_s']:.0f} frames/s); reopening the cached dataset {r['cache_reopen_s']:.2f} s.",
        "",
    ]
    return "\n".join(lines)


def main() -> int:
    print(markdown(run(Path(tempfile.gettempdir()) / "dobbe_bench" / "loader")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
