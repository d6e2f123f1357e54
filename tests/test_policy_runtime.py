"""``policy.load(path, backend="onnx")``: the ONNX Runtime fast path acts like the torch backend
(within ``ONNX_TOLERANCE`` of the action scale), exports once per checkpoint content, and keeps the
public API (``act``, ``act_batch``, ``gripper_closed``)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import torch

import policy
from policy import checkpoint
from policy.data import ActionStats
from policy.preprocess import PreprocessConfig
from policy.runtime import ONNX_TOLERANCE, build_model, onnx_cache_path

pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

STATS = ActionStats(mean=[0.01, -0.002, 0.03, 0.001, 0.0, -0.004, 0.6], std=[0.02, 0.01, 0.04, 0.05, 0.03, 0.06, 0.4])


def make_checkpoint(path: Path, use_depth: bool = True, seed: int = 0, image_size: int = 96) -> Path:
    """A small untrained BC checkpoint in the training format (random weights suffice to compare backends)."""
    torch.manual_seed(seed)
    model_cfg = {"encoder": "small_cnn", "use_depth": use_depth}
    model = build_model("bc", model_cfg)
    model.set_action_stats(STATS.mean, STATS.std)
    checkpoint.save(path, {
        "method": "bc", "model": model.state_dict(), "stats": STATS.to_dict(),
        "preprocess": asdict(PreprocessConfig(image_size=image_size, use_depth=use_depth)),
        "config": {"model": model_cfg}, "axis_change": "landscape", "gripper_threshold": 0.5,
    })  # fmt: skip
    return path


def frames(n: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Camera-sized RGB (640x480, smooth random scenes) and 256x192 depth with a few invalid pixels."""
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (n, 12, 16, 3), dtype=np.uint8)
    rgb = np.stack([np.kron(f, np.ones((40, 40, 1), np.uint8)) for f in small])
    depth = rng.uniform(0.3, 3.0, (n, 192, 256)).astype(np.float32)
    depth[:, :10, :20] = np.nan
    return rgb, depth


def normalized(actions: np.ndarray) -> np.ndarray:
    return (actions - STATS.mean) / STATS.std


@pytest.mark.parametrize("use_depth", [True, False])
def test_onnx_backend_acts_like_torch(tmp_path, use_depth):
    path = make_checkpoint(tmp_path / "best.pt", use_depth=use_depth)
    torch_policy, onnx_policy = policy.load(path), policy.load(path, backend="onnx")
    assert (torch_policy.backend, onnx_policy.backend) == ("torch", "onnx")
    rgb, depth = frames(5)
    d = depth if use_depth else None
    ref, fast = torch_policy.act_batch(rgb, d), onnx_policy.act_batch(rgb, d)
    assert fast.shape == (5, 7) and np.ptp(normalized(ref), axis=0).min() > 1e-3  # the outputs vary
    np.testing.assert_allclose(normalized(fast), normalized(ref), rtol=ONNX_TOLERANCE, atol=ONNX_TOLERANCE)
    one = onnx_policy.act(rgb[2], None if d is None else d[2])
    np.testing.assert_allclose(normalized(one), normalized(ref[2]), rtol=ONNX_TOLERANCE, atol=ONNX_TOLERANCE)
    assert onnx_policy.gripper_closed(one) == torch_policy.gripper_closed(ref[2])


def test_onnx_export_is_cached_per_checkpoint_content(tmp_path):
    path = make_checkpoint(tmp_path / "best.pt")
    policy.load(path, backend="onnx")
    exported = onnx_cache_path(path)
    assert exported.is_file() and exported.parent == tmp_path
    stamp = exported.stat().st_mtime_ns
    policy.load(path, backend="onnx")
    assert exported.stat().st_mtime_ns == stamp  # reused, not exported again
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary file left
    make_checkpoint(path, seed=5)  # new weights under the same name
    assert onnx_cache_path(path) != exported
    rgb, depth = frames(2)
    np.testing.assert_allclose(normalized(policy.load(path, backend="onnx").act_batch(rgb, depth)),
                               normalized(policy.load(path).act_batch(rgb, depth)),
                               rtol=ONNX_TOLERANCE, atol=ONNX_TOLERANCE)  # fmt: skip


def test_unknown_backend_is_refused(tmp_path):
    with pytest.raises(ValueError, match="backend"):
        policy.load(make_checkpoint(tmp_path / "best.pt"), backend="tensorrt")


def test_auto_backend_picks_onnx_for_bc_on_the_cpu(tmp_path):
    assert policy.load(make_checkpoint(tmp_path / "best.pt"), backend="auto").backend == "onnx"


@pytest.mark.parametrize("use_depth", [True, False])
def test_bf16_backend_rounds_but_stays_close_to_fp32(tmp_path, use_depth):
    path = make_checkpoint(tmp_path / "best.pt", use_depth=use_depth)
    fp32, bf16 = policy.load(path), policy.load(path, backend="torch-bf16")
    assert bf16.backend == "torch-bf16"
    rgb, depth = frames(5)
    d = depth if use_depth else None
    ref, low = normalized(fp32.act_batch(rgb, d)), normalized(bf16.act_batch(rgb, d))
    assert low.shape == (5, 7)
    spread = np.ptp(ref, axis=0).max()
    diff = np.abs(low - ref).max()
    assert 0 < diff < 0.05 * max(spread, 1.0)  # rounded (not the fp32 graph), yet close
    one = bf16.act(rgb[3], None if d is None else d[3])  # batch 1 through the same traced graph
    np.testing.assert_allclose(normalized(one), low[3], atol=1e-2 * max(spread, 1.0))


def test_auto_takes_the_fastest_reduced_precision_within_bound(tmp_path, monkeypatch):
    import json

    from policy import runtime

    path = make_checkpoint(tmp_path / "best.pt")
    policy.load(path, backend="onnx")
    monkeypatch.setattr(runtime, "bf16_supported", lambda: True)
    close = {a: 0.01 for a in ("x", "y", "z", "rx", "ry", "rz", "gripper")}
    report = {"max_normalized": close, "mean_normalized": close, "fp32_ms": 10.0}

    def write(tag: str, **over) -> None:
        runtime.report_path(path, tag).write_text(json.dumps({**report, **over}))

    assert policy.load(path, backend="auto").backend == "onnx"  # nothing measured yet
    write("bf16", bf16_ms=6.0)
    assert policy.load(path, backend="auto").backend == "torch-bf16"
    write("int8", int8_ms=4.0)  # a report without its graph does not count
    assert policy.load(path, backend="auto").backend == "torch-bf16"
    write("bf16", bf16_ms=12.0)  # slower than fp32 here
    assert policy.load(path, backend="auto").backend == "onnx"
    write("bf16", bf16_ms=6.0, max_normalized={**close, "rz": 0.5})  # out of bound
    assert policy.load(path, backend="auto").backend == "onnx"
    write("bf16", bf16_ms=6.0)
    monkeypatch.setattr(runtime, "bf16_supported", lambda: False)  # no native bf16 kernels on this CPU
    assert policy.load(path, backend="auto").backend == "onnx"
