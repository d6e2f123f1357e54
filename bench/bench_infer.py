"""Policy inference latency at batch 1 on 2 CPU threads: eager fp32 torch (the baseline, same run) against
channels_last, int8 quantization (dynamic on the FC layers; static FX on the encoder), ONNX Runtime, ONNX
Runtime with the image preprocessing fused into the graph, ONNX Runtime int8 static quantization (the
``onnx-int8`` backend, ``policy.quantize``) and the traced bfloat16 graph (the ``torch-bf16`` backend).

Each row times the robot's whole step from a 640x480 uint8 camera frame and a 192x256 depth map to the
normalized 7-D action: ``policy.preprocess`` (or the fused graph) + network. Random-weight networks (latency
does not depend on the weights); the action difference is the max over the test frames of |variant - eager
fp32| in normalized action units (1 = one standard deviation of the training actions). The int8 error that
matters is measured on trained checkpoints over their validation split (``policy-quantize``, both precisions): those named in
``DOBBE_BENCH_TRAINED`` (``CKPT[=DATA_ROOT],...``), else those of ``TRAINED`` that exist: the ``make demo``
policy and a ResNet34 RGB-D 224 trained on the demo's dataset (the command is beside ``TRAINED``).

    .venv/bin/python bench/run_all.py --only infer
"""

from __future__ import annotations

import io
import os
import statistics
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from policy.preprocess import PreprocessConfig, normalize_channels, preprocess_depth, preprocess_rgb, to_unit_float
from policy.runtime import ONNX_OPSET, PRECISION_BOUND, build_model, export_onnx

THREADS = 2
INT8_ROW = "ONNX Runtime int8 static (`onnx-int8` backend)"
BF16_ROW = "torch bf16, traced and frozen (`torch-bf16` backend)"
CALLS, WARMUP = 40, 5
GOAL_RATIO, GOAL_HZ = 0.6, 30.0
MODELS = {  # name -> (model config, image size)
    "ResNet34 RGB-D 224": ({"encoder": "resnet34", "use_depth": True}, 224),
    "cpu config: small CNN RGB-D 96": ({"encoder": "small_cnn", "use_depth": True}, 96),
}

Act = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (rgb (256, 256, 3) uint8, depth (192, 256)) -> (7,)


def test_frames(n: int = 8, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Smooth random scenes (blocks of colour) at the camera frame size, depth with a few invalid pixels."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        rgb = np.kron(rng.integers(0, 256, (12, 16, 3), dtype=np.uint8), np.ones((40, 40, 1), np.uint8))
        depth = rng.uniform(0.3, 3.0, (192, 256)).astype(np.float32)
        depth[:8, :16] = np.nan
        out.append((rgb, depth))
    return out


class Fused(torch.nn.Module):
    """``policy.preprocess``'s image tensor steps (uint8 HWC -> float CHW, ImageNet normalization) and the
    network in one module, so one exported graph takes the uint8 model-size frame. The depth medians stay in
    torch: ONNX has no median operator (``aten::median`` does not export)."""

    def __init__(self, model: torch.nn.Module, pre: PreprocessConfig) -> None:
        super().__init__()
        self.model, self.pre = model, pre

    def forward(self, frames: torch.Tensor, depth16: torch.Tensor) -> torch.Tensor:
        return self.model(normalize_channels(to_unit_float(frames), self.pre), depth16)


def _onnx_session(module: torch.nn.Module, args: tuple, names: list[str]):
    """An ONNX Runtime session on ``THREADS`` threads. Callers export a copy: a failed export can leave the
    module it was given changed (seen here: eager outputs moved after the failed fused export)."""
    import onnxruntime as ort

    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(module, args, buf, input_names=names, output_names=["action"], opset_version=ONNX_OPSET,
                          dynamo=False)  # fmt: skip
    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = THREADS, 1
    return ort.InferenceSession(buf.getvalue(), options, providers=["CPUExecutionProvider"])


def variants(cfg: dict, size: int, frames: list) -> dict[str, Act]:
    """Every way of running one network; a variant that fails to build is reported by its error."""
    pre = PreprocessConfig(image_size=size, use_depth=True)
    torch.manual_seed(0)
    eager = build_model("bc", cfg).eval()

    def torch_act(model: torch.nn.Module, channels_last: bool = False) -> Act:
        @torch.inference_mode()
        def act(rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
            image = preprocess_rgb(rgb, pre)
            if channels_last:
                image = image.contiguous(memory_format=torch.channels_last)
            return model(image, preprocess_depth(depth))[0].numpy()

        return act

    def channels_last() -> Act:
        model = build_model("bc", cfg).eval()
        model.load_state_dict(eager.state_dict())
        return torch_act(model.to(memory_format=torch.channels_last), channels_last=True)

    def dynamic_int8() -> Act:
        from torch.ao.quantization import quantize_dynamic

        return torch_act(quantize_dynamic(_copy(eager, cfg), {torch.nn.Linear}, dtype=torch.qint8))

    def static_int8() -> Act:
        from torch.ao.quantization import get_default_qconfig_mapping
        from torch.ao.quantization.quantize_fx import convert_fx, prepare_fx

        model = _copy(eager, cfg)
        example = (preprocess_rgb(frames[0][0], pre),)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prepared = prepare_fx(model.encoder, get_default_qconfig_mapping("x86"), example)
            with torch.inference_mode():
                for rgb, _ in frames:  # calibration
                    prepared(preprocess_rgb(rgb, pre))
            model.encoder = convert_fx(prepared)
        return torch_act(model)

    def onnx() -> Act:
        session = _onnx_session(_copy(eager, cfg), (preprocess_rgb(frames[0][0], pre), preprocess_depth(frames[0][1])),
                                ["image", "depth16"])  # fmt: skip

        def act(rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
            feed = {"image": preprocess_rgb(rgb, pre).numpy(), "depth16": preprocess_depth(depth).numpy()}
            return session.run(None, feed)[0][0]

        return act

    def onnx_fused() -> Act:
        rgb0 = torch.from_numpy(_model_frame(frames[0][0], size))[None]
        session = _onnx_session(Fused(_copy(eager, cfg), pre), (rgb0, preprocess_depth(frames[0][1])),
                                ["frame", "depth16"])  # fmt: skip

        def act(rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
            feed = {"frame": _model_frame(rgb, size)[None], "depth16": preprocess_depth(depth).numpy()}
            return session.run(None, feed)[0][0]

        return act

    def onnx_int8() -> Act:
        import tempfile
        from pathlib import Path

        from policy.quantize import _quantize
        from policy.runtime import OnnxModel

        with tempfile.TemporaryDirectory() as tmp:
            fp32 = export_onnx(_copy(eager, cfg), size, True, Path(tmp) / "fp32.onnx")
            calibration = [{"image": preprocess_rgb(r, pre).numpy(), "depth16": preprocess_depth(d).numpy()}
                           for r, d in frames]  # fmt: skip
            _quantize(fp32, Path(tmp) / "int8.onnx", calibration)
            model = OnnxModel(Path(tmp) / "int8.onnx", threads=THREADS)

        def act(rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
            return model(preprocess_rgb(rgb, pre), preprocess_depth(depth))[0].numpy()

        return act

    def bf16() -> Act:
        from policy.runtime import Bf16Model

        model = Bf16Model(_copy(eager, cfg), size, True)

        def act(rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
            return model(preprocess_rgb(rgb, pre), preprocess_depth(depth))[0].numpy()

        return act

    out: dict[str, Act | str] = {"eager fp32 (baseline)": torch_act(eager)}
    for name, make in (("channels_last fp32", channels_last), ("int8 dynamic (FC layers)", dynamic_int8),
                       ("int8 static FX (encoder)", static_int8),
                       ("ONNX Runtime fp32 (`onnx` backend)", onnx),
                       ("ONNX Runtime fp32, image preprocessing fused", onnx_fused),
                       (INT8_ROW, onnx_int8), (BF16_ROW, bf16)):  # fmt: skip
        try:
            out[name] = make()
        except Exception as e:  # noqa: BLE001 - a build that lacks a backend is a result, not a crash
            out[name] = f"not available: {type(e).__name__}: {str(e).splitlines()[0][:120]}"
    return out


def _copy(model: torch.nn.Module, cfg: dict) -> torch.nn.Module:
    twin = build_model("bc", cfg).eval()
    twin.load_state_dict(model.state_dict())
    return twin


def _model_frame(rgb: np.ndarray, size: int) -> np.ndarray:
    """Steps 1-2 of ``policy.preprocess`` (uint8 resize to the model size), which stay on the CPU in numpy."""
    from policy.preprocess import model_frames

    return model_frames(rgb, size)[0].numpy()


def time_round_robin(acts: dict[str, Act], frames: list) -> dict[str, list[float]]:
    """Seconds per call of each variant, timed in turns (one timed call of every variant per round), so that
    load from other processes on a shared machine falls on all variants alike. Each timed call follows an
    untimed one of the same variant: ONNX Runtime's threads spin-wait after a run, and would slow whichever
    variant is called next (a robot runs one backend and never sees that)."""
    times: dict[str, list[float]] = {name: [] for name in acts}
    for i in range(WARMUP + CALLS):
        for name, act in acts.items():
            act(*frames[i % len(frames)])
            t0 = time.perf_counter()
            act(*frames[i % len(frames)])
            if i >= WARMUP:
                times[name].append(time.perf_counter() - t0)
    return times


def run() -> dict:
    torch.set_num_threads(THREADS)
    frames = test_frames()
    results = {}
    for name, (cfg, size) in MODELS.items():
        built = variants(cfg, size, frames)
        acts = {k: v for k, v in built.items() if not isinstance(v, str)}
        pre = PreprocessConfig(image_size=size)
        acts["(preprocessing alone)"] = lambda rgb, depth, pre=pre: (preprocess_rgb(rgb, pre), preprocess_depth(depth))
        reference = [acts["eager fp32 (baseline)"](*f) for f in frames]
        times = time_round_robin(acts, frames)
        rows = []
        for variant, act in built.items():
            if isinstance(act, str):
                rows.append({"variant": variant, "error": act})
                continue
            ms = np.array(times[variant]) * 1e3
            diff = max(float(np.abs(act(*f) - r).max()) for f, r in zip(frames, reference, strict=True))
            rows.append({"variant": variant, "median_ms": float(np.median(ms)), "p90_ms": float(np.percentile(ms, 90)),
                         "max_diff": diff})  # fmt: skip
        results[name] = {"rows": rows, "preprocess_ms": 1e3 * statistics.median(times["(preprocessing alone)"]),
                         "action_scale": float(np.abs(reference).max())}  # fmt: skip
    return {"latency": results, "trained": trained_precision_errors()}


# The default trained checkpoints. runs/r34 is ResNet34 RGB-D at 224 from scratch on the demo's dataset,
# bf16 autocast (about 20 minutes on 2 AMX cores):
#   policy-train --config-name cpu data.root=runs/demo/dataset out_dir=runs/r34/policy model.encoder=resnet34 \
#     preprocess.image_size=224 train.cpu_bf16=true train.lr=3e-4 train.epochs=8
TRAINED = ("runs/demo/policy/best.pt", "runs/r34/policy/best.pt")


def trained_checkpoints() -> list[tuple[Path, str | None]]:
    spec = os.environ.get("DOBBE_BENCH_TRAINED")
    if spec:
        return [(Path(c), r or None) for c, _, r in (item.partition("=") for item in spec.split(",") if item)]
    root = Path(__file__).resolve().parent.parent
    return [(root / c, None) for c in TRAINED if (root / c).is_file()]


def trained_precision_errors() -> list[dict]:
    """``policy-quantize`` on each trained checkpoint at each reduced precision: the error over its validation
    split and both graphs' batch-1 latency."""
    from policy.quantize import PRECISIONS, quantize_checkpoint
    from policy.runtime import load

    rows = []
    for ckpt, root in trained_checkpoints():
        try:
            cfg = load(ckpt).config
        except ValueError as e:
            rows.append({"checkpoint": str(ckpt), "error": str(e)})
            continue
        size = cfg.get("preprocess", {}).get("image_size", "?")
        model = f"{cfg['model']['encoder']} {'RGB-D' if cfg['model']['use_depth'] else 'RGB'} {size}"
        for precision in PRECISIONS:
            try:
                rows.append({**quantize_checkpoint(ckpt, root, precision=precision), "model": model})
            except ValueError as e:
                rows.append({"checkpoint": str(ckpt), "error": str(e)})
    return rows


def markdown(r: dict) -> str:
    load = os.getloadavg()[0]
    lines = [
        "## Policy inference latency (`policy.runtime`)",
        "",
        f"Batch 1, {THREADS} CPU threads, {CALLS} calls after {WARMUP} warm-up calls, the variants timed in turns; each call is the robot's step "
        "from a 640x480 uint8 camera frame and a 192x256 depth map to the normalized action (preprocessing included). "
        "Baseline (eager fp32 torch) measured in the same run. Action difference: max |variant - eager fp32| in "
        f"normalized units (1 = one action std), random weights. Goal: <= {GOAL_RATIO}x eager and >= {GOAL_HZ:.0f} Hz. "
        f"1-minute load average when the timing ended: {load:.1f} (numbers with the load above 1 are slowed by other work).",
    ]
    for name, res in r["latency"].items():
        base = next(row["median_ms"] for row in res["rows"] if "baseline" in row["variant"])
        lines += ["", f"**{name}** (preprocessing alone: {res['preprocess_ms']:.1f} ms; largest eager output "
                  f"{res['action_scale']:.2g})", "",
                  "| variant | median ms | p90 ms | Hz | vs eager | max action diff | goal |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | --- |"]  # fmt: skip
        for row in res["rows"]:
            if "error" in row:
                lines.append(f"| {row['variant']} | - | - | - | - | - | {row['error']} |")
                continue
            ratio, hz = row["median_ms"] / base, 1e3 / row["median_ms"]
            goal = "met" if ratio <= GOAL_RATIO and hz >= GOAL_HZ else "-"
            lines.append(f"| {row['variant']} | {row['median_ms']:.1f} | {row['p90_ms']:.1f} | {hz:.0f} | "
                         f"{ratio:.2f}x | {row['max_diff']:.1e} | {goal} |")  # fmt: skip
    lines += ["", "`policy.load(path, backend=\"onnx\")` is the fp32 ONNX Runtime path (preprocessing in torch, as in "
              "training; tested equal to torch within 1e-4 of the action scale); `backend=\"onnx-int8\"` runs the graph "
              "`policy-quantize` made, `backend=\"torch-bf16\"` the traced bf16 graph, and `backend=\"auto\"` picks "
              "the fastest of those whose measured error on the checkpoint's validation split is within "
              f"{PRECISION_BOUND} (action std units) and that `policy-quantize` timed faster than fp32 ONNX, else fp32 "
              "ONNX, else torch.", ""]  # fmt: skip
    lines += ["**Reduced precision vs fp32 on trained checkpoints** (`policy-quantize`, whole validation split; per "
              "axis max / mean |reduced - fp32| in action std units; batch-1 graph latency timed in turns)", ""]  # fmt: skip
    if not r["trained"]:
        lines += ["No trained checkpoint found: run `make demo` (or set `DOBBE_BENCH_TRAINED=CKPT[=DATA_ROOT]`).", ""]
    for t in r["trained"]:
        if "error" in t:
            lines += [f"- {t['checkpoint']}: {t['error']}"]
            continue
        axes = list(t["max_normalized"])
        tag = t["precision"]
        calibration = f", {t['calibration_frames']} calibration frames" if "calibration_frames" in t else ""
        lines += [f"{t['model']}, **{tag}**: {t['samples']} validation samples{calibration}; gripper command "
                  f"agreement {t['gripper_command_agreement']:.1%}; within the auto bound: {t['within_bound']}; "
                  f"batch 1 {tag} {t[f'{tag}_ms']:.1f} ms vs fp32 ONNX {t['fp32_ms']:.1f} ms", "",
                  "| | " + " | ".join(axes) + " |", "| --- |" + " ---: |" * len(axes),
                  "| max | " + " | ".join(f"{t['max_normalized'][a]:.3f}" for a in axes) + " |",
                  "| mean | " + " | ".join(f"{t['mean_normalized'][a]:.4f}" for a in axes) + " |", ""]  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown(run()))
    sys.exit(0)
