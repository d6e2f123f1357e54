"""Converter throughput: ``stick-data convert`` vs a plain single-process converter, same run.

Input: 24 synthetic Stick recordings of 120 frames at 1280x720 (landscape, 256x192 depth with
confidence), made once and cached. The baseline does what the original Dobb-E converter did,
minus its overheads: every JPEG decoded at full size and resized, depth decoded and recompressed,
one process. Both write the same dataset files. Also prints a per-stage profile of one
recording (single thread) to show where the time goes.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import lzfse
import numpy as np

from stick_data import convert, image, pose, synthetic
from stick_data import trajectory as layout
from stick_data.r3d import R3DReader
from stick_data.video import H264Writer

N_RECORDINGS, N_FRAMES = 24, 120


def make_inputs(cache: Path) -> list[Path]:
    cache.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(N_RECORDINGS):
        p = cache / f"demo{i:02d}.r3d"
        if not p.exists():
            synthetic.make_recording(p, N_FRAMES, rgb_size=(1280, 720), seed=100 + i)
        paths.append(p)
    return paths


def plain_convert(src: Path, out: Path) -> int:
    """The baseline: full-size decode + resize, per-frame depth decode, recompress, one process."""
    out.mkdir(parents=True, exist_ok=True)
    with R3DReader(src) as r:
        md = r.metadata
        depth, conf = [], []
        with H264Writer(out / layout.VIDEO, 256, 256, md.fps) as v:
            for i in range(len(r)):
                rgb = cv2.resize(r.read_rgb(i), (256, 256))  # full decode, then resize
                v.write(rgb)
                depth.append(r.read_depth(i))
                conf.append(r.read_confidence(i))
        (out / layout.DEPTH).write_bytes(lzfse.compress(np.stack(depth).tobytes()))
        (out / layout.CONFIDENCE).write_bytes(lzfse.compress(np.stack(conf).tobytes()))
        rel = pose.relative_poses(md.camera_to_world(), md.orientation)
        (out / layout.LABELS).write_text(layout.labels_to_json(rel, md.gripper))
        return len(r)


def untrained_labeler(path: Path) -> Path:
    from stick_data.gripper.model import GripperNet, TrainingInfo, save_checkpoint

    return save_checkpoint(path, GripperNet(), TrainingInfo(0.0, 0.0, 0, 0, 0, 0))


def profile_stages(src: Path, labeler_path: Path) -> dict[str, float]:
    """Milliseconds per frame for each stage of our converter on one recording, one thread."""
    with R3DReader(src) as r:
        n = len(r)
        md = r.metadata
        t = {}
        t0 = time.perf_counter()
        jpgs = [r.read_jpeg_bytes(i) for i in range(n)]
        depth_bytes = [r.read_depth_bytes(i) for i in range(n)]
        conf_bytes = [r.read_confidence_bytes(i) for i in range(n)]
        t["zip member reads"] = time.perf_counter() - t0
        f = image.reduction_factor(md.width, md.height)
        t0 = time.perf_counter()
        decoded = [image.decode_jpeg(b, md.width, md.height, f) for b in jpgs]
        t["JPEG decode (reduced)"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        frames = [image.resize_to_model(d) for d in decoded]
        t["resize to 256x256"] = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            with H264Writer(Path(tmp) / "v.mp4", 256, 256, md.fps) as w:
                for fr in frames:
                    w.write(fr)
            t["H.264 encode"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        planes = [r.decode_plane(b, np.float32, "d") for b in depth_bytes]
        [r.decode_plane(b, np.uint8, "c") for b in conf_bytes]
        t["depth+conf LZFSE decode (validation)"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        b"".join(b[:-4] for b in depth_bytes) + b"bvx$"
        t["depth stream concatenation"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        lzfse.compress(np.stack(planes).tobytes())
        t["(avoided) depth recompression"] = time.perf_counter() - t0
        from stick_data.gripper import GripperLabeler

        labeler = GripperLabeler.load(labeler_path)
        t0 = time.perf_counter()
        labeler.predict(np.stack(frames))
        t["gripper labeler (when used)"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        layout.labels_to_json(pose.relative_poses(md.camera_to_world(), md.orientation), md.gripper)
        t["poses + labels.json"] = time.perf_counter() - t0
    return {k: v / n * 1000 for k, v in t.items()}


TRAINING_STEPS = 150  # batches of 32 frames: ~2 minutes on 2 cores, validation RMSE ~0.05


def _labeler_inputs(paths: list[Path], step: int) -> tuple[np.ndarray, np.ndarray]:
    """Every ``step``-th frame of each recording as the original labeler reads it, and its true opening."""
    from stick_data.gripper.original import OriginalLabeler

    inputs, openings = [], []
    for p in paths:
        with R3DReader(p) as r:
            for i in range(0, len(r), step):
                inputs.append(OriginalLabeler.prepare(r.read_rgb(i)))
                openings.append(r.metadata.gripper[i])
    return np.stack(inputs), np.asarray(openings, np.float64)


def trained_original_labeler(train: list[Path], path: Path) -> Path:
    """A ``gripper_model.pth`` in the original's layout trained on ``train`` (their metadata openings; MSE, AdamW,
    one-cycle, bf16 autocast), made once and cached: reduced precision is judged on a trained network, whose
    openings spread over 0..1, not on random weights, whose openings all sit near 0.5."""
    import torch
    import torch.nn.functional as F

    from stick_data.gripper.original import OriginalGripperNet

    if path.exists():
        return path
    print(f"training a labeler in the original's layout once ({TRAINING_STEPS} batches, ~2 min)", file=sys.stderr)
    inputs, openings = _labeler_inputs(train, step=3)
    x, y = torch.from_numpy(inputs), torch.from_numpy(openings).float()
    torch.manual_seed(0)
    net = OriginalGripperNet().to(memory_format=torch.channels_last).train()
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3, weight_decay=1e-4)
    schedule = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=1e-3, total_steps=TRAINING_STEPS)
    draw = torch.Generator().manual_seed(0)
    for _ in range(TRAINING_STEPS):
        idx = torch.randint(0, len(x), (32,), generator=draw)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            pred = net(x[idx].contiguous(memory_format=torch.channels_last))
        loss = F.mse_loss(pred.float(), y[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
        schedule.step()
    tmp = path.with_suffix(".tmp")
    torch.save(net.eval().state_dict(), tmp)
    tmp.replace(path)
    return path


def _convert_fps(paths: list[Path], workdir: Path, model: Path | None, precision: str = "fp32") -> tuple[float, Path]:
    target = workdir / "labelers"
    shutil.rmtree(target, ignore_errors=True)
    opts = convert.ConvertOptions(out=target, task="T", home="H", env="E", gripper_model=model,
                                  gripper_from_metadata=model is None, gripper_precision=precision)  # fmt: skip
    t0 = time.perf_counter()
    res = convert.convert_batch(paths, opts, workers=1, progress=False)
    fps = len(paths) * N_FRAMES / (time.perf_counter() - t0)
    assert all(r.status == "converted" for r in res), [r.message for r in res if r.status != "converted"]
    return fps, target


def _dataset_openings(root: Path, paths: list[Path]) -> np.ndarray:
    opts = convert.ConvertOptions(out=root, task="T", home="H", env="E")
    labels = [json.loads((convert.output_folder(p, opts) / layout.LABELS).read_text()) for p in paths]
    return np.concatenate([[lab[str(i)]["gripper"] for i in range(len(lab))] for lab in labels])


ROUNDS = 3  # the original labeler's precisions are timed in turns, this many times each (this VM's speed drifts)


def labeler_comparison(paths: list[Path], train: list[Path], workdir: Path, ours: Path) -> dict:
    """Four recordings, one process (two decoding threads, inference beside them), each labeler loaded once
    before the clock starts (its load time reported apart): no labeler, ours, the original's ``gripper_model.pth``
    (trained on ``train``, other recordings than these) in fp32 and, where the CPU has native bf16, in bf16;
    the two precisions timed in turns, ``ROUNDS`` times, the median reported. Fidelity on these recordings:
    fp32 openings in the converted datasets against the original's network in torch; bf16 openings against fp32's;
    both against the true openings (the recordings' metadata)."""
    import torch

    from nets.bf16 import bf16_supported
    from stick_data.gripper.original import OriginalLabeler

    original = trained_original_labeler(train, workdir / "gripper_model_trained.pth")
    out: dict = {"fps": {}, "load_seconds": {}, "fps_runs": {}}
    for name, model in (("no labeler (gripper from metadata)", None), ("our labeler", ours)):
        if model is not None:
            t0 = time.perf_counter()
            convert._labeler(model)  # what `stick-data convert` does once before the batch
            out["load_seconds"][name] = time.perf_counter() - t0
        out["fps"][name] = _convert_fps(paths, workdir, model)[0]
    precisions = ["fp32", "bf16"] if bf16_supported() else ["fp32"]
    names = {p: f"the original's gripper_model.pth, {p}" for p in precisions}
    for p in precisions:
        t0 = time.perf_counter()
        convert._labeler(original, p)
        out["load_seconds"][names[p]] = time.perf_counter() - t0
    openings = {}
    for _ in range(ROUNDS):
        for p in precisions:
            fps, root = _convert_fps(paths, workdir, original, p)
            out["fps_runs"].setdefault(names[p], []).append(fps)
            openings[p] = _dataset_openings(root, paths)
    for p in precisions:
        out["fps"][names[p]] = float(np.median(out["fps_runs"][names[p]]))
    inputs, truth = _labeler_inputs(paths, step=1)
    reference = OriginalLabeler.load(torch.load(original, weights_only=True), original, backend="torch")
    expected = reference.predict_prepared(inputs)
    out["fp32_max_opening_diff"] = float(np.abs(openings["fp32"] - expected).max())
    out["rmse"] = {p: float(np.sqrt(np.mean((o - truth) ** 2))) for p, o in openings.items()}
    if "bf16" in openings:
        diff = np.abs(openings["bf16"] - openings["fp32"])
        out["bf16_vs_fp32"] = {"max": float(diff.max()), "mean": float(diff.mean())}
    out["original_runtime"] = {p: convert._labeler(original, p).backend for p in precisions}
    out["recordings"], out["frames"], out["training_steps"] = len(paths), len(expected), TRAINING_STEPS
    return out


def run(workdir: Path) -> dict:
    paths = make_inputs(workdir / "inputs")
    frames = N_RECORDINGS * N_FRAMES
    results = {}

    out = workdir / "plain"
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    for p in paths:
        plain_convert(p, out / p.stem)
    results["plain single-process converter"] = frames / (time.perf_counter() - t0)

    cores = os.cpu_count() or 1
    model = untrained_labeler(workdir / "labeler.pt")  # same cost as a trained one
    variants = [(f"stick-data convert, {w} worker(s), gripper from metadata", w, None) for w in (1, cores)]
    variants.append((f"stick-data convert, {cores} worker(s), gripper model", cores, model))
    for name, workers, gripper_model in variants:
        out = workdir / "ours"
        shutil.rmtree(out, ignore_errors=True)
        opts = convert.ConvertOptions(out=out, task="T", home="H", env="E", gripper_model=gripper_model,
                                      gripper_from_metadata=gripper_model is None)  # fmt: skip
        t0 = time.perf_counter()
        res = convert.convert_batch(paths, opts, workers=workers, progress=False)
        dt = time.perf_counter() - t0
        assert all(r.status == "converted" for r in res), [r.message for r in res if r.status != "converted"]
        results[name] = frames / dt
    labelers = labeler_comparison(paths[:4], paths[4:], workdir, model)
    return {"fps": results, "profile_ms_per_frame": profile_stages(paths[0], model), "frames": frames,
            "labelers": labelers}  # fmt: skip


def markdown(r: dict) -> str:
    base = r["fps"]["plain single-process converter"]
    lines = [
        "## Converter (`stick-data convert`)",
        "",
        f"{N_RECORDINGS} synthetic recordings x {N_FRAMES} frames, 1280x720 JPEG, 256x192 depth + confidence "
        f"({r['frames']} frames). Baseline measured in the same run; times include process start-up.",
        "",
        "| converter | frames/s | vs plain |",
        "| --- | ---: | ---: |",
    ]
    lines += [f"| {name} | {fps:.0f} | {fps / base:.2f}x |" for name, fps in r["fps"].items()]
    lines += ["", "Where the time goes (one recording, one thread, ms per frame):", "",
              "| stage | ms/frame |", "| --- | ---: |"]  # fmt: skip
    lines += [f"| {k} | {v:.2f} |" for k, v in r["profile_ms_per_frame"].items()]
    best_metadata = max(v for k, v in r["fps"].items() if "metadata" in k)
    model = next(v for k, v in r["fps"].items() if "model" in k)
    lines += [
        "",
        f"24 four-second demos convert in {r['frames'] / best_metadata:.1f} s with the gripper from metadata and "
        f"{r['frames'] / model:.1f} s with the gripper model (goal: >= 300 frames/s, >= 2x the plain converter). "
        "The model variant pays for importing torch and loading the labeler in each worker process "
        "(~2 s per process on this machine), which dominates at this batch size; the network itself costs "
        "the per-frame time above. JPEG decoding is the largest remaining per-frame cost; landscape "
        "depth is never recompressed (its LZFSE blocks are concatenated), which removes the largest "
        "cost of the plain converter. The original Dobb-E scripts, reported at ~10-17 frames/s on this "
        "machine kind (mostly their gripper network), were not re-run here: their code is not available "
        "offline.",
    ]
    lab = r["labelers"]
    lines += ["", f"**Gripper labelers** ({lab['recordings']} recordings x {N_FRAMES} frames at 1280x720, "
              "`convert_batch(workers=1)`: two decoding threads, labeler inference beside them; each labeler "
              "loaded once before timing). Goal with the original's `gripper_model.pth` (ResNet18 at 224 on the full "
              "frame): >= 50 frames/s; the original converter measured 15.9 frames/s on these files. The original's "
              f"layout here is trained ({lab['training_steps']} batches of 32) on the other "
              f"{N_RECORDINGS - lab['recordings']} recordings; its precisions were timed in turns, "
              f"{len(next(iter(lab['fps_runs'].values())))} times each, median shown (all runs in brackets).", "",
              "| labeler | frames/s | load (s) |", "| --- | ---: | ---: |"]  # fmt: skip
    for name, fps in lab["fps"].items():
        runs = lab["fps_runs"].get(name)
        spread = f" ({', '.join(f'{v:.0f}' for v in runs)})" if runs else ""
        lines.append(f"| {name} | {fps:.0f}{spread} | {lab['load_seconds'].get(name, 0.0):.1f} |")
    from stick_data.precision import BF16_OPENING_BOUND

    runtime = ", ".join(f"{p} on {b}" for p, b in lab["original_runtime"].items())
    lines += ["", f"The original labeler runs {runtime}. Over the {lab['frames']} frames: fp32 openings in the converted "
              f"datasets differ from the original's network in torch by at most {lab['fp32_max_opening_diff']:.1e} "
              "(bound 1e-5)"]  # fmt: skip
    if "bf16_vs_fp32" in lab:
        d = lab["bf16_vs_fp32"]
        verdict = "within" if d["max"] <= BF16_OPENING_BOUND else "**outside**"
        lines[-1] += (
            f"; bf16 openings differ from fp32's by at most {d['max']:.4f} (mean {d['mean']:.4f}), {verdict} "
            f"the bound of {BF16_OPENING_BOUND} (`stick_data.precision`)"
        )
    rmse = ", ".join(f"{p} {v:.4f}" for p, v in lab["rmse"].items())
    lines[-1] += (
        f". RMSE against the true openings: {rmse}. 1-minute load average at the end: {os.getloadavg()[0]:.1f}."
    )
    lines.append("")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    work = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.gettempdir()) / "stick_data_bench"
    result = run(work)
    print(markdown(result))
    print(json.dumps(result))
