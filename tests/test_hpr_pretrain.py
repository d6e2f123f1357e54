"""hpr_pretrain: per-sample two-view augmentation, MoCo v3 schedules, LARS, k-NN, exact resume, export into
``policy``, and a 2-process gloo run whose ranks keep identical weights. Tiny images and models: fast on CPU."""

from __future__ import annotations

import dataclasses
import math
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.multiprocessing as mp
from conftest import make, options

from hpr_pretrain import checkpoint, data
from hpr_pretrain.augment import TwoViewAugment
from hpr_pretrain.config import AugmentConfig, PretrainConfig
from hpr_pretrain.knn import knn_accuracy
from hpr_pretrain.model import MoCoV3, momentum_at
from hpr_pretrain.optim import LARS, lr_at, peak_lr
from hpr_pretrain.train import Pretrainer
from nets.resnet import ResNetEncoder
from policy.loading import load_encoder_weights
from stick_data import convert

FRAMES = 16
DEMOS = [("Drawer_Opening", 1), ("Drawer_Opening", 2), ("Door_Opening", 3), ("Door_Opening", 4)]


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Tiny models on a shared 2-core machine: one intra-op thread avoids OpenMP spin-waits (10-30x faster)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    """Two tasks x two synthetic demos of 16 frames, converted by stick_data.convert."""
    base = tmp_path_factory.mktemp("hpr_data")
    out = base / "root"
    for task, seed in DEMOS:
        rec = make(base / "rec" / f"demo{seed}.r3d", rgb_size=(320, 180), n_frames=FRAMES, seed=seed)
        res = convert.convert_recording(rec.path, options(out, task=task))
        assert res.status == "converted", res.message
    return out


def tiny(root: Path, out: Path, **top) -> PretrainConfig:
    """resnet18 at 32 px, 64-wide MLPs, batch 8 (3 steps per epoch on the 3 x 16 training frames)."""
    d = {"out_dir": str(out), "epochs": 2, "batch_size": 8, "image_size": 32, "device": "cpu",
         "data": {"roots": [str(root)], "cache_size": 32, "num_workers": 0, "holdout_fraction": 0.3},
         "model": {"arch": "resnet18", "mlp_hidden": 64, "dim": 32, "temperature": 0.5},
         "optim": {"base_lr": 2.0, "warmup_epochs": 0.5},
         "eval": {"max_bank": 48, "max_queries": 16, "k": 5}, "checkpoint": {"keep_every_epochs": 0}}  # fmt: skip
    for k, v in top.items():
        if isinstance(v, dict):
            d[k] = {**d.get(k, {}), **v}
        else:
            d[k] = v
    return PretrainConfig.from_dict(d)


# ---------------------------------------------------------------- augmentation


def test_two_views_differ_and_each_sample_draws_its_own():
    rng = np.random.default_rng(0)
    frame = torch.from_numpy(rng.integers(0, 256, (48, 48, 3), dtype=np.uint8))
    batch = frame.expand(8, -1, -1, -1).contiguous()  # eight copies of one frame
    aug = TwoViewAugment(AugmentConfig(), size=32, seed=0)
    v1, v2 = aug(batch)
    assert v1.shape == v2.shape == (8, 3, 32, 32) and v1.dtype == torch.float32
    assert all((v1[i] - v2[i]).abs().mean() > 0.05 for i in range(8)), "the two views of a sample must differ"
    pairs = [(i, j) for i in range(8) for j in range(i + 1, 8)]
    same = [(i, j) for i, j in pairs if torch.allclose(v1[i], v1[j])]
    assert not same, f"samples of one batch got the same augmentation: {same}"
    # reproducible from the module's generator, and the global RNG is left alone
    state = torch.get_rng_state()
    again = TwoViewAugment(AugmentConfig(), size=32, seed=0)(batch)
    assert torch.equal(again[0], v1) and torch.equal(again[1], v2)
    assert torch.equal(torch.get_rng_state(), state)


def test_view_recipe_matches_formats_section_5():
    aug = TwoViewAugment(AugmentConfig(), size=224)
    names1 = [type(m).__name__ for m in aug.view1]
    names2 = [type(m).__name__ for m in aug.view2]
    assert names1 == ["RandomResizedCrop", "ColorJitter", "RandomGrayscale", "RandomGaussianBlur"]
    assert names2 == names1 + ["RandomSolarize"]  # solarize on view 2 only; no flip anywhere
    assert aug.view1[3].p == 1.0 and aug.view2[3].p == 0.1 and aug.view2[4].p == 0.2
    assert aug.view1[1].p == 0.8 and aug.view1[2].p == 0.2
    assert tuple(aug.view1[0]._param_generator.scale) == pytest.approx((0.6, 1.0))


# ---------------------------------------------------------------- schedules, LARS, k-NN


def test_momentum_schedule_endpoints():
    assert momentum_at(0, 100, 0.99) == pytest.approx(0.99)
    assert momentum_at(100, 100, 0.99) == pytest.approx(1.0)
    assert momentum_at(50, 100, 0.99) == pytest.approx(0.995)
    values = [momentum_at(s, 100, 0.99) for s in range(101)]
    assert all(b >= a for a, b in zip(values, values[1:], strict=False))


def test_lr_scaling_warmup_and_cosine():
    cfg = PretrainConfig().optim
    assert peak_lr(cfg, 800) == pytest.approx(0.6 * 800 / 256)
    assert lr_at(0, 100, 10, 1.0) == pytest.approx(0.1)
    assert lr_at(9, 100, 10, 1.0) == pytest.approx(1.0)
    assert lr_at(55, 100, 10, 1.0) == pytest.approx(0.5)
    assert lr_at(100, 100, 10, 1.0) == pytest.approx(0.0, abs=1e-12)


def test_lars_trust_ratio_and_exclusions():
    torch.manual_seed(0)
    w = torch.nn.Parameter(torch.randn(8, 4))
    b = torch.nn.Parameter(torch.randn(8))
    w.grad, b.grad = torch.randn(8, 4) * 100, torch.randn(8)
    w0, b0, gb = w.detach().clone(), b.detach().clone(), b.grad.clone()
    opt = LARS([w, b], lr=0.5, weight_decay=1e-2, momentum=0.9, trust_coefficient=0.001)
    opt.step()
    # a matrix moves by lr * trust * |w| whatever the gradient's scale; a vector takes a plain SGD step (no wd)
    assert torch.linalg.vector_norm(w.detach() - w0) == pytest.approx(
        0.5 * 0.001 * float(torch.linalg.vector_norm(w0)), rel=1e-5
    )
    assert torch.allclose(b.detach(), b0 - 0.5 * gb)
    # and it minimizes: a least-squares problem converges
    torch.manual_seed(1)
    x, target = torch.randn(64, 4), torch.randn(64, 3)
    lin = torch.nn.Linear(4, 3)
    opt = LARS(lin.parameters(), lr=5.0, momentum=0.9, trust_coefficient=0.02)
    first = None
    for _ in range(300):
        loss = ((lin(x) - target) ** 2).mean()
        first = first if first is not None else loss.item()
        opt.zero_grad()
        loss.backward()
        opt.step()
    best = torch.linalg.lstsq(torch.cat([x, torch.ones(64, 1)], 1), target).solution
    optimum = ((torch.cat([x, torch.ones(64, 1)], 1) @ best - target) ** 2).mean().item()
    assert loss.item() < optimum + 0.05 * (first - optimum)


def test_knn_on_separable_and_random_data():
    g = torch.Generator().manual_seed(0)
    centres = torch.randn(3, 16, generator=g) * 5
    labels = torch.arange(3).repeat_interleave(40)
    feats = centres[labels] + torch.randn(120, 16, generator=g)
    q_labels = torch.arange(3).repeat_interleave(10)
    queries = centres[q_labels] + torch.randn(30, 16, generator=g)
    assert knn_accuracy(feats, labels, queries, q_labels, k=5) == 1.0
    noise_bank, noise_q = torch.randn(300, 16, generator=g), torch.randn(300, 16, generator=g)
    acc = knn_accuracy(noise_bank, torch.randint(0, 3, (300,), generator=g), noise_q,
                       torch.randint(0, 3, (300,), generator=g), k=5)  # fmt: skip
    assert 0.2 < acc < 0.47  # chance is 1/3


# ---------------------------------------------------------------- data


def test_global_batches_are_rank_independent_and_resumable():
    whole = list(data.GlobalBatchSampler(50, 8, seed=3))
    assert len(whole) == 48 and len(set(whole)) == 48  # 6 full batches, no repeats, remainder dropped
    r0, r1 = (list(data.GlobalBatchSampler(50, 8, rank=r, world=2, seed=3)) for r in (0, 1))
    for s in range(6):  # rank r takes the r-th half of each global batch
        assert r0[4 * s : 4 * s + 4] + r1[4 * s : 4 * s + 4] == whole[8 * s : 8 * s + 8]
    sampler = data.GlobalBatchSampler(50, 8, seed=3)
    sampler.set_epoch(0, skip_steps=4)
    assert list(sampler) == whole[32:] and len(sampler) == 16
    sampler.set_epoch(1)
    assert list(sampler) != whole


def test_split_holds_out_whole_trajectories_or_frame_tails(root):
    cfg = tiny(root, root.parent / "unused").data
    found = data.discover(cfg)
    keys = [k for _, k in found]
    s = data.split(keys, [FRAMES] * 4, cfg, "task", seed=0)
    assert s.label_kind == "task" and s.label_names == ["Door_Opening", "Drawer_Opening"]
    held = {q.source for q in s.queries}
    assert len(held) == 2 and {keys[j].task for j in held} == {"Door_Opening", "Drawer_Opening"}
    assert not held & {t.source for t in s.train}
    t = data.split(keys, [FRAMES] * 4, cfg, "trajectory")
    assert all(seg.stop == 11 for seg in t.train) and all((q.start, q.stop) == (11, 16) for q in t.queries)
    assert data.split(keys, [FRAMES] * 4, cfg, "auto").label_kind == "task"


def test_frames_come_from_the_decoded_video(root, tmp_path):
    from stick_data.video import read_video

    cfg = dataclasses.replace(tiny(root, tmp_path).data, cache_size=256)
    found = data.discover(cfg)
    store = data.FrameStore([t for t, _ in found], [k for _, k in found], cfg)
    ds = data.FrameDataset(store, [data.Segment(1, 0, FRAMES)])
    video = read_video(found[1][0].video_path())
    assert len(ds) == FRAMES and store.lengths() == [FRAMES] * 4
    assert torch.equal(ds[5][0], torch.from_numpy(video[5]))


# ---------------------------------------------------------------- training, resume, export


def test_resume_continues_the_loss_curve_exactly(root, tmp_path):
    straight = Pretrainer(tiny(root, tmp_path / "a"))
    s = straight.fit()
    assert s["steps"] == 2 * straight.steps_per_epoch == 8 and s["epochs"] == 2  # 32 training frames / batch 8
    first = Pretrainer(tiny(root, tmp_path / "b", max_steps=straight.steps_per_epoch))
    first.fit()
    assert first.step == straight.steps_per_epoch
    resumed = Pretrainer(tiny(root, tmp_path / "b", resume="auto"))
    assert resumed.step == straight.steps_per_epoch
    resumed.fit()
    assert len(straight.history.step_losses) == 8 and all(math.isfinite(v) for v in straight.history.step_losses)
    assert resumed.history.step_losses == straight.history.step_losses  # bit for bit
    a, b = straight.model.state_dict(), resumed.model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert [r["knn"] for r in resumed.history.epochs] == [r["knn"] for r in straight.history.epochs]


def test_mid_epoch_checkpoint_resumes_inside_the_epoch(root, tmp_path):
    straight = Pretrainer(tiny(root, tmp_path / "a", epochs=1))
    straight.fit()
    Pretrainer(tiny(root, tmp_path / "b", epochs=1, max_steps=3, checkpoint={"every_steps": 2})).fit()
    state = checkpoint.read(tmp_path / "b" / checkpoint.LAST)
    assert state["step"] == 3 and state["epoch"] == 0
    resumed = Pretrainer(tiny(root, tmp_path / "b", epochs=1, resume=str(tmp_path / "b" / checkpoint.LAST)))
    resumed.fit()
    assert resumed.history.step_losses == straight.history.step_losses


def test_checkpoint_and_export_load_weights_only_and_into_policy(root, tmp_path):
    trainer = Pretrainer(tiny(root, tmp_path, epochs=1))
    init = {k: v.clone() for k, v in trainer.model.backbone.state_dict().items()}
    summary = trainer.fit()
    assert summary["knn_label"] == "task" and 0.0 <= summary["knn"] <= 1.0
    last = torch.load(tmp_path / checkpoint.LAST, weights_only=True)
    assert {"model", "momentum_model", "optimizer", "step", "rng", "history", "schedule"} <= set(last)
    assert all(k.startswith("momentum.") for k in last["momentum_model"])
    exported = torch.load(tmp_path / checkpoint.ENCODER, weights_only=True)
    keys = set(exported["model"])
    assert "model.conv1.weight" in keys and not any(k.startswith("model.fc") for k in keys)
    assert exported["info"]["arch"] == "resnet18"
    encoder = ResNetEncoder("resnet18")
    report = load_encoder_weights(encoder, tmp_path / checkpoint.ENCODER)
    assert report.ok and not report.missing and len(report.loaded) == len(encoder.state_dict())
    trained = trainer.model.backbone.state_dict()
    assert all(torch.equal(encoder.state_dict()[k], trained[k]) for k in trained)
    assert any(not torch.equal(init[k], trained[k]) for k in trained), "training must move the backbone"
    # the momentum encoder trails the online one, and the export CLI writes the same tensors from last.pt
    online, mom = trainer.model.online.state_dict(), trainer.model.momentum.state_dict()
    assert any(not torch.equal(online[k], mom[k]) for k in online if online[k].is_floating_point())
    assert checkpoint.main([str(tmp_path / checkpoint.LAST), str(tmp_path / "again.pt")]) == 0
    again = torch.load(tmp_path / "again.pt", weights_only=True)["model"]
    assert all(torch.equal(again[k], exported["model"][k]) for k in keys)


def test_the_encoder_file_names_the_homes_it_was_pretrained_in_or_says_nothing(tmp_path):
    """A zero-shot score must not count a home the encoder saw: the export carries its frames' provenance."""
    import json

    seen = tmp_path / "corpus"
    for task, home in (("drawer_open", 3), ("door_open", 0)):
        (seen / task / f"Home{home}").mkdir(parents=True)
        (seen / task / f"Home{home}" / "metadata.json").write_text(
            json.dumps({"simulator": {"task": task, "home": home}})
        )
    model = MoCoV3(PretrainConfig().model.__class__(arch="resnet18", mlp_hidden=16, dim=8))
    checkpoint.export_encoder(tmp_path / "e.pt", model, tiny(seen, tmp_path))
    info = torch.load(tmp_path / "e.pt", weights_only=True)["info"]
    assert info["provenance"]["sim_homes"] == [{"task": "door_open", "home": 0}, {"task": "drawer_open", "home": 3}]
    checkpoint.export_encoder(tmp_path / "gone.pt", model, tiny(tmp_path / "no_such_corpus", tmp_path))
    assert "provenance" not in torch.load(tmp_path / "gone.pt", weights_only=True)["info"]  # unknown, not "none"


def test_momentum_update_is_the_ema():
    model = MoCoV3(PretrainConfig().model.__class__(arch="resnet18", mlp_hidden=16, dim=8))
    p_online = next(model.online.parameters())
    p_mom = next(model.momentum.parameters())
    assert torch.equal(p_online, p_mom) and not p_mom.requires_grad
    with torch.no_grad():
        p_online.add_(1.0)
    expected = 0.9 * p_mom.detach() + 0.1 * p_online.detach()
    model.update_momentum(0.9)
    assert torch.allclose(p_mom, expected, atol=1e-6)


# ---------------------------------------------------------------- two processes (gloo)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rank_main(rank: int, world: int, port: int, cfg_dict: dict, out: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), WORLD_SIZE=str(world), RANK=str(rank),
                      LOCAL_RANK=str(rank))  # fmt: skip
    torch.set_num_threads(1)
    from hpr_pretrain import dist
    from hpr_pretrain.config import PretrainConfig
    from hpr_pretrain.train import Pretrainer

    trainer = Pretrainer(PretrainConfig.from_dict(cfg_dict))
    init = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    trainer.fit()
    torch.save({"init": init, "final": trainer.model.state_dict(), "losses": trainer.history.step_losses,
                "step": trainer.step}, Path(out) / f"rank{rank}.pt")  # fmt: skip
    dist.shutdown()


@pytest.mark.timeout(120)
def test_two_gloo_ranks_take_steps_and_keep_identical_weights(root, tmp_path):
    cfg = tiny(root, tmp_path, epochs=1, max_steps=3)
    mp.spawn(_rank_main, args=(2, _free_port(), cfg.to_dict(), str(tmp_path)), nprocs=2, join=True)
    r0, r1 = (torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in (0, 1))
    assert r0["step"] == r1["step"] == 3 and r0["losses"] == r1["losses"] and len(r0["losses"]) == 3
    assert all(torch.equal(r0["final"][k], r1["final"][k]) for k in r0["final"]), "ranks' weights diverged"
    moved = [k for k in r0["final"] if not torch.equal(r0["init"][k], r0["final"][k])]
    assert any(k.startswith("online.backbone.") for k in moved) and any(k.startswith("momentum.") for k in moved)
    assert (tmp_path / checkpoint.ENCODER).is_file()  # rank 0 exported


@pytest.mark.slow
def test_torchrun_cli_two_processes(root, tmp_path):
    """``torchrun --nproc-per-node 2 -m hpr_pretrain`` end to end (Hydra overrides, gloo, export)."""
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "-m", "hpr_pretrain",
           "--config-name", "cpu", f"data.roots=[{root}]", f"out_dir={tmp_path}", "epochs=1", "batch_size=8",
           "image_size=32", "data.cache_size=32", "model.mlp_hidden=64", "model.dim=32", "eval.max_bank=48"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
    assert '"ranks": 2' in done.stdout.splitlines()[-1]
    assert load_encoder_weights(ResNetEncoder("resnet18"), tmp_path / checkpoint.ENCODER).ok
