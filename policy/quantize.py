"""``policy-quantize CKPT [data.root=ROOT] [--precision int8|bf16]``: a reduced-precision backend of a trained
checkpoint, with its error measured.

``int8`` (the ``onnx-int8`` backend): ONNX Runtime static quantization (QDQ, per-channel int8 weights, uint8 activations, MinMax calibration) of the
convolutions of the checkpoint's exported graph; the depth branch and the FC head stay float32. Calibration
uses frames of the training split through the policy's own preprocessing; the error is then measured on the
whole validation split against the float32 graph: per axis, the largest and the mean |int8 - fp32| in action
standard deviations (normalized units) and in metres / radians, and how often the binarized gripper command
agrees; and both graphs' batch-1 latency, timed in turns. The result, ``<checkpoint>.<hash>.int8.onnx`` and
its report ``.int8.json``, sits beside the checkpoint; ``policy.load(backend="onnx-int8")`` runs it.

``bf16`` (the ``torch-bf16`` backend, ``runtime.Bf16Model``): the network traced in bfloat16; nothing is
calibrated or stored but the report ``.bf16.json``, measured the same way against the float32 graph.

``backend="auto"`` chooses a reduced precision only when its report says it is within ``PRECISION_BOUND``, its
gripper commands agree with fp32's on at least ``GRIPPER_AGREEMENT_BOUND`` of the samples, and it is faster than
fp32 ONNX. Timings are of the machine that ran ``policy-quantize``: run it on the robot's computer.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from stick_data.atomic import write_bytes_atomic
from stick_data.contract import ACTION_AXES, GRIPPER_INDEX

from .data import DataConfig, load_splits
from .preprocess import preprocess_depth, preprocess_rgb
from .runtime import (
    GRIPPER_AGREEMENT_BOUND,
    PRECISION_BOUND,
    OnnxModel,
    Policy,
    int8_paths,
    load,
    report_path,
    within_bound,
)

CALIBRATION_FRAMES = 64  # spread evenly over the training split
TIMING_CALLS = 30
BATCH = 32


def _feeds(p: Policy, rgb: np.ndarray, depth: np.ndarray | None) -> dict[str, np.ndarray]:
    feed = {"image": preprocess_rgb(rgb, p.preprocess).numpy()}
    if p.preprocess.use_depth:
        feed["depth16"] = preprocess_depth(depth).numpy()
    return feed


def _samples(dataset, indices) -> tuple[np.ndarray, np.ndarray]:
    items = [dataset[int(i)] for i in indices]
    return np.stack([it["rgb"].numpy() for it in items]), np.stack([it["depth"].numpy() for it in items])


def _splits(p: Policy, root: str | None):
    d = p.config["data"]
    cfg = DataConfig(root=root or d["root"], task=p.config.get("task"), k=int(d["k"]), val_fraction=float(d["val_fraction"]),
                     seed=int(d["seed"]), cache_dir=d.get("cache_dir"), use_depth=p.preprocess.use_depth,
                     image_size=p.preprocess.cache_size)  # fmt: skip
    train, val, _ = load_splits(cfg)
    if val is None or len(val) == 0:
        raise ValueError("no validation samples to measure the int8 error on (add <Env>_val folders)")
    return train, val


def _quantize(fp32: Path, out: Path, calibration: list[dict[str, np.ndarray]]) -> None:
    from onnxruntime.quantization import (
        CalibrationDataReader,
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quantize_static,
    )
    from onnxruntime.quantization.shape_inference import quant_pre_process

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self.batches = iter(calibration)

        def get_next(self):
            return next(self.batches, None)

    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prepared = Path(tmp) / "prepared.onnx"
        quant_pre_process(str(fp32), str(prepared))  # shape inference + graph folding, as ORT recommends
        staged = Path(tmp) / "int8.onnx"
        quantize_static(str(prepared), str(staged), Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
                        activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, op_types_to_quantize=["Conv"],
                        calibrate_method=CalibrationMethod.MinMax)  # fmt: skip
        write_bytes_atomic(out, staged.read_bytes())


def _latency(fp32: OnnxModel, reduced, tag: str, feed: dict[str, np.ndarray], calls: int = TIMING_CALLS) -> dict:
    """Median ms per batch-1 call of each graph, timed in turns (load from other processes hits both alike):
    ``auto`` takes a reduced precision only where it is also the faster one (for small networks the
    quantize/dequantize steps can cost more than they save; bf16 without native kernels is emulated)."""
    tensors = [torch.from_numpy(feed[k][:1]) for k in ("image", "depth16") if k in feed]
    times: dict[str, list[float]] = {"fp32_ms": [], f"{tag}_ms": []}
    for i in range(calls + 3):
        for name, model in (("fp32_ms", fp32), (f"{tag}_ms", reduced)):
            model(*tensors)  # untimed: ONNX Runtime's threads spin-wait after a run and would slow the other's call
            t0 = time.perf_counter()
            model(*tensors)
            if i >= 3:  # warm-up calls
                times[name].append(1e3 * (time.perf_counter() - t0))
    return {name: float(np.median(v)) for name, v in times.items()}


def error_report(fp32: np.ndarray, reduced: np.ndarray, std: np.ndarray, gripper_agreement: float) -> dict:
    """Per-axis max/mean |reduced - fp32| of normalized (B, 7) outputs, in std units and de-normalized units,
    beside the share of samples whose binarized gripper command agrees; and whether that meets the bounds."""
    diff = np.abs(reduced - fp32)
    raw = diff * std
    report = {
        "samples": len(diff),
        "max_normalized": dict(zip(ACTION_AXES, diff.max(0).tolist(), strict=True)),
        "mean_normalized": dict(zip(ACTION_AXES, diff.mean(0).tolist(), strict=True)),
        "max_raw": dict(zip(ACTION_AXES, raw.max(0).tolist(), strict=True)),
        "mean_raw": dict(zip(ACTION_AXES, raw.mean(0).tolist(), strict=True)),
        "gripper_command_agreement": float(gripper_agreement),
        "bound": PRECISION_BOUND,
        "gripper_agreement_bound": GRIPPER_AGREEMENT_BOUND,
    }
    report["within_bound"] = within_bound(report)
    return report


def gripper_agreement(p: Policy, fp32: np.ndarray, reduced: np.ndarray) -> float:
    """The share of samples whose gripper command (closed below the checkpoint's threshold) is the same in both."""
    closed_fp32 = p.stats.denormalize(fp32)[:, GRIPPER_INDEX] < p.gripper_threshold
    closed_reduced = p.stats.denormalize(reduced)[:, GRIPPER_INDEX] < p.gripper_threshold
    return float(np.mean(closed_fp32 == closed_reduced))


def _int8(p: Policy, checkpoint: Path, train, calibration_frames: int) -> tuple[OnnxModel, dict]:
    picks = np.linspace(0, len(train) - 1, min(calibration_frames, len(train))).round().astype(int)
    calibration = []
    for start in range(0, len(picks), 8):
        rgb, depth = _samples(train, picks[start : start + 8])
        calibration.append(_feeds(p, rgb, depth))
    onnx_path, _ = int8_paths(checkpoint)
    _quantize(p.model.path, onnx_path, calibration)
    return OnnxModel(onnx_path), {"calibration_frames": len(picks), "onnx": onnx_path.name}


def _bf16(p: Policy, checkpoint: Path, train, calibration_frames: int):
    return load(checkpoint, backend="torch-bf16").model, {}


# runtime.REDUCED_PRECISION's tags -> (policy, checkpoint, train split, frames) -> (model, notes for the report)
PRECISIONS = {"int8": _int8, "bf16": _bf16}


def quantize_checkpoint(checkpoint: str | os.PathLike, root: str | None = None,
                        calibration_frames: int = CALIBRATION_FRAMES, precision: str = "int8") -> dict:  # fmt: skip
    """Build the ``precision`` backend of ``checkpoint`` (int8: its graph, beside it), measure it against fp32
    over the validation split and write the report beside the checkpoint; returns the report."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; expected one of {sorted(PRECISIONS)}")
    checkpoint = Path(checkpoint)
    p = load(checkpoint, backend="onnx")  # exports (or reuses) the float32 graph
    train, val = _splits(p, root)
    reduced, notes = PRECISIONS[precision](p, checkpoint, train, calibration_frames)
    out_fp32, out_reduced = [], []
    for start in range(0, len(val), BATCH):
        rgb, depth = _samples(val, range(start, min(start + BATCH, len(val))))
        feed = _feeds(p, rgb, depth)
        tensors = [torch.from_numpy(feed[k]) for k in ("image", "depth16") if k in feed]
        out_fp32.append(p.model(*tensors).numpy())
        out_reduced.append(reduced(*tensors).numpy())
    fp32, q = np.concatenate(out_fp32), np.concatenate(out_reduced)
    report = error_report(fp32, q, p.stats.std, gripper_agreement(p, fp32, q))
    report.update(_latency(p.model, reduced, precision, feed), precision=precision, checkpoint=str(checkpoint),
                  **notes)  # fmt: skip
    write_bytes_atomic(report_path(checkpoint, precision), (json.dumps(report, indent=1) + "\n").encode())
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="policy-quantize", description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("overrides", nargs="*", help="data.root=ROOT (default: the training root)")
    ap.add_argument("--calibration-frames", type=int, default=CALIBRATION_FRAMES, help="int8 only")
    ap.add_argument("--precision", choices=sorted(PRECISIONS), default="int8",
                    help="int8: the onnx-int8 backend; bf16: the torch-bf16 backend")  # fmt: skip
    args = ap.parse_args(argv)
    root = next((o.partition("=")[2] for o in args.overrides if o.startswith("data.root=")), None)
    tag = args.precision
    try:
        report = quantize_checkpoint(args.checkpoint, root, args.calibration_frames, precision=tag)
    except ValueError as e:
        print(f"policy-quantize: {args.checkpoint}: {e}", file=sys.stderr)
        return 2
    print(f"{report['samples']} validation samples, {tag} vs fp32 (action std units): "
          + ", ".join(f"{a} max {report['max_normalized'][a]:.3f} mean {report['mean_normalized'][a]:.3f}"
                      for a in ACTION_AXES))  # fmt: skip
    print(f"gripper command agreement {report['gripper_command_agreement']:.1%}; within the auto bound "
          f"{PRECISION_BOUND} and gripper agreement >= {GRIPPER_AGREEMENT_BOUND:.0%}: {report['within_bound']}; batch 1: {tag} {report[f'{tag}_ms']:.1f} ms, fp32 "
          f"{report['fp32_ms']:.1f} ms")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
