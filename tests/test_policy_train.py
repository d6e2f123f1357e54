"""policy-train / policy.load / policy-eval on a small simulated dataset: learning happens (well
below predicting the mean), checkpoints reload to identical actions, VINN fits, eval writes its
report, and the Hydra command line works."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import policy
from nets.bf16 import bf16_supported
from policy import checkpoint, train
from sim.cli import RecordJob, record
from stick_data.convert import ConvertOptions, convert_batch

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "finetune"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("policy")
    jobs = [
        RecordJob("drawer_open", 0, i, (5, 5), base / "rec", (160, 120), "landscape", False, False) for i in range(6)
    ]
    results = record(jobs, workers=2, progress=False)
    assert all(r.success for r in results)
    files = sorted((base / "rec").glob("*.r3d"))
    for val, chunk in ((False, files[:5]), (True, files[5:])):
        opts = ConvertOptions(out=base / "ds", task="Drawer_Opening", home="Sim", env="Env1", val=val,
                              gripper_from_metadata=True)  # fmt: skip
        assert all(r.status == "converted" for r in convert_batch(chunk, opts, workers=1, progress=False))
    return base / "ds"


def config(root: Path, out: Path, **over) -> dict:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(CONFIG), version_base=None):
        cfg = compose(config_name="cpu", overrides=[f"data.root={root}", f"out_dir={out}", "train.epochs=4",
                                                    *[f"{k}={v}" for k, v in over.items()]])  # fmt: skip
    return OmegaConf.to_container(cfg, resolve=True)


@pytest.fixture(scope="module")
def trained(dataset, tmp_path_factory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("run")
    return train.run(config(dataset, out)), out


def test_training_learns_well_below_predicting_the_mean(trained):
    summary, out = trained
    assert summary["train_samples"] > 400 and summary["val_samples"] > 50
    assert summary["best_val_loss"] < 0.6 * summary["predict_the_mean_val_loss"], summary
    losses = [h["train_loss"] for h in summary["history"]]
    assert losses[-1] < losses[0]
    assert (out / "best.pt").is_file() and (out / "last.pt").is_file()
    last = checkpoint.read(out / "last.pt")
    assert last["epoch"] == 3 and last["axis_change"] == "landscape"  # truly the last epoch
    assert last["preprocess"]["mode"] == "squash" and last["method"] == "bc"  # every checkpoint names its view
    assert last["config"]["method"] == {"name": "bc"}


def test_checkpoint_reloads_to_identical_actions(trained, dataset):
    _, out = trained
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (3, 256, 256, 3), dtype=np.uint8)
    depth = rng.uniform(0.2, 2.0, (3, 192, 256)).astype(np.float32)
    depth[0, :10] = np.nan
    a, b = policy.load(out / "best.pt"), policy.load(out / "best.pt")
    np.testing.assert_array_equal(a.act_batch(rgb, depth), b.act_batch(rgb, depth))
    single = a.act(rgb[0], depth[0])
    assert single.shape == (7,) and np.isfinite(single).all()
    np.testing.assert_allclose(single, a.act_batch(rgb, depth)[0], rtol=1e-5, atol=1e-6)
    big = a.act(np.repeat(np.repeat(rgb[0], 2, axis=0), 2, axis=1), depth[0])  # any input size
    assert big.shape == (7,)


def test_resume_continues_from_the_last_epoch(trained, dataset, tmp_path):
    _, out = trained
    cfg = config(dataset, tmp_path, **{"train.epochs": 5, "train.resume": str(out / "last.pt")})
    summary = train.run(cfg)
    assert [h["epoch"] for h in summary["history"]] == list(range(1, 6))
    assert checkpoint.read(tmp_path / "last.pt")["epoch"] == 4


# Without AVX512-BF16 or AMX, oneDNN emulates bf16 and 3 epochs take ~4 minutes on 2 cores: there the test
# runs with the slow ones (make test-slow), on CPUs with native bf16 in make test.
_BF16_PACE = (lambda f: f) if bf16_supported() else pytest.mark.slow


@_BF16_PACE
def test_cpu_bf16_autocast_trains_too(dataset, tmp_path):
    summary = train.run(config(dataset, tmp_path, **{"train.epochs": 3, "train.cpu_bf16": True}))
    assert summary["best_val_loss"] < 0.8 * summary["predict_the_mean_val_loss"], summary
    weights = checkpoint.read(tmp_path / "best.pt")["model"]
    assert all(w.dtype != torch.bfloat16 for w in weights.values())  # autocast: the weights stay float32


def test_a_frozen_encoder_reaches_the_head_unchanged(trained, dataset, tmp_path):
    """``train.encoder_lr_scale=0`` with an encoder file: every encoder tensor (weights and batch-norm
    statistics) leaves training as it came, while the head still learns below predicting the mean."""
    _, out = trained
    model = checkpoint.read(out / "best.pt")["model"]
    encoder = {k.removeprefix("encoder."): v for k, v in model.items() if k.startswith("encoder.")}
    torch.save({"model": encoder}, tmp_path / "encoder.pt")
    summary = train.run(config(dataset, tmp_path / "run", **{"train.epochs": 2, "train.encoder_lr_scale": 0,
                                                              "model.encoder_weights": str(tmp_path / "encoder.pt")}))  # fmt: skip
    assert summary["best_val_loss"] < 0.8 * summary["predict_the_mean_val_loss"], summary
    after = checkpoint.read(tmp_path / "run" / "last.pt")["model"]
    for key, value in encoder.items():
        torch.testing.assert_close(after[f"encoder.{key}"], value, rtol=0, atol=0, msg=key)
    assert not torch.equal(after["fc2.weight"], model["fc2.weight"])


def test_the_encoder_learns_at_its_own_share_of_the_rate():
    from policy.context import parameter_groups
    from policy.registry import kind_for

    model = kind_for("bc").build({"encoder": "small_cnn", "use_depth": True})
    encoder = {id(p) for p in model.encoder.parameters()}
    head, enc = parameter_groups(model, 1e-3, 0.1)
    assert enc["lr"] == pytest.approx(1e-4) and head["lr"] == 1e-3
    assert {id(p) for p in enc["params"]} == encoder and not encoder & {id(p) for p in head["params"]}
    (whole,) = parameter_groups(model, 1e-3, 1.0)  # at 1 one group: earlier checkpoints' optimizers still resume
    assert len(whole["params"]) == len(list(model.parameters()))
    with pytest.raises(ValueError, match="encoder_lr_scale"):
        parameter_groups(model, 1e-3, -0.5)


def test_vinn_fits_and_acts(dataset, tmp_path):
    summary = train.run(config(dataset, tmp_path, method="vinn", **{"train.epochs": 1, "method.k": 3}))
    assert summary["bank"] > 400
    p = policy.load(tmp_path / "best.pt")
    assert p.method == "vinn" and p.model.k == 3 and not p.preprocess.use_depth
    rgb = np.zeros((256, 256, 3), np.uint8)
    a = p.act(rgb, np.ones((192, 256), np.float32))
    assert a.shape == (7,) and np.isfinite(a).all()


def test_the_chunked_policy_trains_remembers_and_knows_when_it_is_done(dataset, tmp_path):
    """method=chunk with the another-day augmentation: it learns below predicting the mean, its checkpoint records
    the augmentation and a done threshold chosen on the validation demos, and loaded it acts step by step from a
    memory that reset() clears (the same frames give the same actions after a reset)."""
    cfg = config(dataset, tmp_path, method="chunk", augment="another_day",
                 **{"train.epochs": 2, "method.history": 2, "method.chunk": 3})  # fmt: skip
    summary = train.run(cfg)
    assert summary["best_val_loss"] < 0.8 * summary["predict_the_mean_val_loss"], summary
    best = checkpoint.read(tmp_path / "best.pt")
    assert best["method"] == "chunk" and best["augmentation"]["depth_far"] == 1.0
    assert 0.0 < best["done_threshold"] < 1.0 and best["done_validation"]["positives"] > 0
    assert best["done_validation"]["recall"] > 0.5, best["done_validation"]
    p = policy.load(tmp_path / "best.pt")
    assert p.done_threshold == pytest.approx(best["done_threshold"])
    rng = np.random.default_rng(1)
    frames = rng.integers(0, 256, (4, 256, 256, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 2.0, (4, 192, 256)).astype(np.float32)

    def episode():
        p.reset()
        steps = [(p.act(f, d), p.progress) for f, d in zip(frames, depth, strict=True)]
        return np.stack([a for a, _ in steps]), [q for _, q in steps]

    first, progress = episode()
    again, _ = episode()
    np.testing.assert_allclose(again, first, rtol=1e-5, atol=1e-6)
    assert all(0.0 <= q <= 1.0 for q in progress)
    # the first step has only itself to go on: what act_batch (each frame alone) gives for that frame
    np.testing.assert_allclose(first[0], p.act_batch(frames[:1], depth[:1])[0], rtol=1e-4, atol=1e-5)
    assert not np.allclose(first[3], p.act_batch(frames[3:], depth[3:])[0], atol=1e-6)  # later steps remember


def test_policy_eval_and_hydra_cli(trained, dataset, tmp_path):
    _, out = trained
    r = subprocess.run([sys.executable, "-m", "policy.evaluate", str(out / "best.pt"), f"out={tmp_path}"],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "eval.json").read_text())
    assert report["mean_mse_normalized"] < report["predict_the_mean_mse_normalized"]
    assert 0.5 <= report["gripper_accuracy"] <= 1.0
    assert (tmp_path / "actions.png").read_bytes()[:4] == b"\x89PNG"
    cli = subprocess.run([sys.executable, "-m", "policy.train", "--config-name", "cpu", f"data.root={dataset}",
                          f"out_dir={tmp_path / 'cli'}", "train.epochs=1", "model.encoder=small_cnn"],
                         capture_output=True, text=True)  # fmt: skip
    assert cli.returncode == 0, cli.stderr[-2000:]
    assert (tmp_path / "cli" / "last.pt").is_file() and (tmp_path / "cli" / ".hydra" / "config.yaml").is_file()
    assert json.loads(cli.stdout.strip().splitlines()[-1])["epochs"] == 1


def test_int8_backend_is_offered_with_its_measured_error(trained, dataset):
    from policy.quantize import quantize_checkpoint
    from policy.runtime import GRIPPER_AGREEMENT_BOUND, PRECISION_BOUND, int8_paths

    _, out = trained
    report = quantize_checkpoint(out / "best.pt")
    assert report["samples"] > 50 and set(report["max_normalized"]) == {"x", "y", "z", "rx", "ry", "rz", "gripper"}
    assert all(report["mean_normalized"][a] <= report["max_normalized"][a] for a in report["max_normalized"])
    assert 0.5 <= report["gripper_command_agreement"] <= 1.0, report
    # a one-epoch network may or may not quantize within the bound; the report must judge it by the bound
    errors_within = all(max(report[k].values()) <= PRECISION_BOUND[k] for k in PRECISION_BOUND)
    agrees = report["gripper_command_agreement"] >= GRIPPER_AGREEMENT_BOUND
    assert report["within_bound"] == (errors_within and agrees), report
    _, report_path = int8_paths(out / "best.pt")
    assert report["int8_ms"] > 0 and report["fp32_ms"] > 0
    in_bound = {"max_normalized": dict.fromkeys(report["max_normalized"], 0.01),
                "mean_normalized": dict.fromkeys(report["mean_normalized"], 0.001),
                "gripper_command_agreement": 1.0, "within_bound": True}  # fmt: skip
    faster = {**report, **in_bound, "int8_ms": 1.0, "fp32_ms": 2.0}
    report_path.write_text(json.dumps(faster))
    fp32, int8 = policy.load(out / "best.pt", backend="onnx"), policy.load(out / "best.pt", backend="auto")
    assert int8.backend == "onnx-int8"
    rng = np.random.default_rng(4)
    rgb = rng.integers(0, 256, (4, 256, 256, 3), dtype=np.uint8)
    depth = rng.uniform(0.2, 2.0, (4, 192, 256)).astype(np.float32)
    diff = np.abs(fp32.stats.normalize(int8.act_batch(rgb, depth)) - fp32.stats.normalize(fp32.act_batch(rgb, depth)))
    assert 0 < diff.max() < 5 * PRECISION_BOUND["max_normalized"]  # quantized, and close (even off the training frames)
    slower = {**faster, "int8_ms": 3.0}
    report_path.write_text(json.dumps(slower))
    assert policy.load(out / "best.pt", backend="auto").backend == "onnx"  # slower here: not chosen
    worse = {**faster, "max_normalized": {**report["max_normalized"], "x": 1.0}}
    report_path.write_text(json.dumps(worse))
    assert policy.load(out / "best.pt", backend="auto").backend == "onnx"  # out of bound: not chosen
    report_path.unlink()
    with pytest.raises(ValueError, match="run `policy-quantize"):
        policy.load(out / "best.pt", backend="onnx-int8")


def test_bf16_backend_error_is_measured_on_the_validation_split(trained):
    from policy.quantize import quantize_checkpoint
    from policy.runtime import GRIPPER_AGREEMENT_BOUND, PRECISION_BOUND, precision_report

    _, out = trained
    report = quantize_checkpoint(out / "best.pt", precision="bf16")
    assert report["precision"] == "bf16" and report["samples"] > 50
    assert 0 < max(report["max_normalized"].values()) <= PRECISION_BOUND["max_normalized"], report  # close, not exact
    assert max(report["mean_normalized"].values()) <= PRECISION_BOUND["mean_normalized"], report
    # the verdict follows from the numbers; a 4-epoch policy may hold a sample's gripper near its threshold, where
    # bf16 can flip the command, and then auto keeps fp32
    agreement = report["gripper_command_agreement"]
    assert report["within_bound"] == (agreement >= GRIPPER_AGREEMENT_BOUND) and agreement >= 0.95, report
    assert report["bf16_ms"] > 0 and report["fp32_ms"] > 0
    assert precision_report(out / "best.pt", "bf16") == json.loads(json.dumps(report))
