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
from policy.runtime import GRIPPER_AGREEMENT_BOUND, ONNX_TOLERANCE, build_model, onnx_cache_path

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
    report = {"max_normalized": close, "mean_normalized": close, "gripper_command_agreement": 1.0, "fp32_ms": 10.0}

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


def fabricate_bf16_report(path: Path, monkeypatch, **over) -> dict:
    """A ``policy-quantize --precision bf16`` report of ``path`` as if measured (close, faster, agreeing; a field
    given as None is left out), on a CPU taken to have native bf16."""
    import json

    from policy import runtime

    monkeypatch.setattr(runtime, "bf16_supported", lambda: True)
    close = {a: 0.01 for a in ("x", "y", "z", "rx", "ry", "rz", "gripper")}
    report = {"max_normalized": close, "mean_normalized": close, "gripper_command_agreement": 1.0, "fp32_ms": 10.0,
              "bf16_ms": 6.0, "samples": 400, "precision": "bf16", **over}  # fmt: skip
    report = {key: value for key, value in report.items() if value is not None}
    runtime.report_path(path, "bf16").write_text(json.dumps(report))
    return report


def test_auto_refuses_a_precision_whose_gripper_commands_disagree_too_often(tmp_path, monkeypatch):
    path = make_checkpoint(tmp_path / "best.pt")
    assert GRIPPER_AGREEMENT_BOUND == 0.99  # at most 1 validation sample in 100 may flip open / closed
    fabricate_bf16_report(path, monkeypatch, gripper_command_agreement=0.99)
    assert policy.load(path, backend="auto").backend == "torch-bf16"  # at the bound: taken
    fabricate_bf16_report(path, monkeypatch, gripper_command_agreement=0.985)  # 6 of 400 flipped
    assert policy.load(path, backend="auto").backend == "onnx"
    fabricate_bf16_report(path, monkeypatch, gripper_command_agreement=0.5)  # actions close, grasps not
    assert policy.load(path, backend="auto").backend == "onnx"
    fabricate_bf16_report(path, monkeypatch, gripper_command_agreement=None)  # never measured: not taken either
    assert policy.load(path, backend="auto").backend == "onnx"


def test_the_error_report_holds_the_gripper_agreement_against_its_bound():
    from policy.quantize import error_report

    rng = np.random.default_rng(0)
    fp32 = rng.normal(size=(200, 7))
    reduced = fp32 + 0.001
    assert error_report(fp32, reduced, STATS.std, 1.0)["within_bound"]
    low = error_report(fp32, reduced, STATS.std, 0.98)
    assert not low["within_bound"] and low["gripper_command_agreement"] == 0.98
    assert low["gripper_agreement_bound"] == GRIPPER_AGREEMENT_BOUND and max(low["max_normalized"].values()) < 0.01


def test_a_loaded_policy_says_which_backend_precision_and_checkpoint_compute_its_actions(tmp_path, monkeypatch):
    import hashlib

    path = make_checkpoint(tmp_path / "best.pt")
    sha256 = hashlib.sha256(path.read_bytes()).hexdigest()
    assert policy.load(path, backend="auto").provenance() == {
        "backend": "onnx", "precision": "fp32", "precision_report": None, "checkpoint_sha256": sha256}  # fmt: skip
    report = fabricate_bf16_report(path, monkeypatch)
    bf16 = policy.load(path, backend="auto").provenance()
    assert (bf16["backend"], bf16["precision"], bf16["checkpoint_sha256"]) == ("torch-bf16", "bf16", sha256)
    assert bf16["precision_report"] == report
    assert policy.load(path).provenance()["precision"] == "fp32"


def test_robot_server_run_writes_the_backend_it_used_into_run_json(tmp_path, monkeypatch):
    """One short episode on the simulated Stretch with ``auto`` taking a (fabricated) measured bf16."""
    import hashlib
    import io
    import json

    from robot_server.runner import run

    path = make_checkpoint(tmp_path / "best.pt")
    report = fabricate_bf16_report(path, monkeypatch)
    log_dir = tmp_path / "log"
    cfg = {"policy": str(path), "robot": "sim", "task": "drawer_open", "episodes": 1, "rgb_size": [160, 120],
           "safety": {"max_steps": 2}, "log_dir": str(log_dir), "policy_backend": "auto"}  # fmt: skip
    summary = run(cfg, stdin=io.StringIO(), stdout=io.StringIO())
    written = json.loads((log_dir / "run.json").read_text())
    assert written["task"] == "drawer_open" and written["robot"] == "sim" and written["checkpoint"] == str(path)
    assert written["policy"] == {"backend": "torch-bf16", "precision": "bf16", "precision_report": report,
                                 "checkpoint_sha256": hashlib.sha256(path.read_bytes()).hexdigest()}  # fmt: skip
    assert summary["policy"] == written["policy"] and summary["episodes"] == 1 and summary["steps"][0] <= 2
    assert json.loads((log_dir / "summary.json").read_text())["policy"]["backend"] == "torch-bf16"
