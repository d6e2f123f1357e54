"""The networks: ``nets.resnet``'s torchvision key layout, ``policy.encoders``' shapes, the Dobb-E head layout
(``policy.policies.bc``), weight loading (``policy.loading``), VINN (``policy.policies.vinn``)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from torch import nn

from nets.resnet import ResNetEncoder, resnet18, resnet34
from policy.encoders import SmallCNN, build_encoder
from policy.loading import LoadReport, load_encoder_weights
from policy.policies.bc import BCPolicy
from policy.policies.vinn import VINN

# torchvision.models.resnet18().state_dict() keys, in order.
TORCHVISION_RESNET18_KEYS = [
    "conv1.weight",
    "bn1.weight", "bn1.bias", "bn1.running_mean", "bn1.running_var", "bn1.num_batches_tracked",
    "layer1.0.conv1.weight",
    "layer1.0.bn1.weight", "layer1.0.bn1.bias", "layer1.0.bn1.running_mean", "layer1.0.bn1.running_var",
    "layer1.0.bn1.num_batches_tracked",
    "layer1.0.conv2.weight",
    "layer1.0.bn2.weight", "layer1.0.bn2.bias", "layer1.0.bn2.running_mean", "layer1.0.bn2.running_var",
    "layer1.0.bn2.num_batches_tracked",
    "layer1.1.conv1.weight",
    "layer1.1.bn1.weight", "layer1.1.bn1.bias", "layer1.1.bn1.running_mean", "layer1.1.bn1.running_var",
    "layer1.1.bn1.num_batches_tracked",
    "layer1.1.conv2.weight",
    "layer1.1.bn2.weight", "layer1.1.bn2.bias", "layer1.1.bn2.running_mean", "layer1.1.bn2.running_var",
    "layer1.1.bn2.num_batches_tracked",
    "layer2.0.conv1.weight",
    "layer2.0.bn1.weight", "layer2.0.bn1.bias", "layer2.0.bn1.running_mean", "layer2.0.bn1.running_var",
    "layer2.0.bn1.num_batches_tracked",
    "layer2.0.conv2.weight",
    "layer2.0.bn2.weight", "layer2.0.bn2.bias", "layer2.0.bn2.running_mean", "layer2.0.bn2.running_var",
    "layer2.0.bn2.num_batches_tracked",
    "layer2.0.downsample.0.weight",
    "layer2.0.downsample.1.weight", "layer2.0.downsample.1.bias", "layer2.0.downsample.1.running_mean",
    "layer2.0.downsample.1.running_var", "layer2.0.downsample.1.num_batches_tracked",
    "layer2.1.conv1.weight",
    "layer2.1.bn1.weight", "layer2.1.bn1.bias", "layer2.1.bn1.running_mean", "layer2.1.bn1.running_var",
    "layer2.1.bn1.num_batches_tracked",
    "layer2.1.conv2.weight",
    "layer2.1.bn2.weight", "layer2.1.bn2.bias", "layer2.1.bn2.running_mean", "layer2.1.bn2.running_var",
    "layer2.1.bn2.num_batches_tracked",
    "layer3.0.conv1.weight",
    "layer3.0.bn1.weight", "layer3.0.bn1.bias", "layer3.0.bn1.running_mean", "layer3.0.bn1.running_var",
    "layer3.0.bn1.num_batches_tracked",
    "layer3.0.conv2.weight",
    "layer3.0.bn2.weight", "layer3.0.bn2.bias", "layer3.0.bn2.running_mean", "layer3.0.bn2.running_var",
    "layer3.0.bn2.num_batches_tracked",
    "layer3.0.downsample.0.weight",
    "layer3.0.downsample.1.weight", "layer3.0.downsample.1.bias", "layer3.0.downsample.1.running_mean",
    "layer3.0.downsample.1.running_var", "layer3.0.downsample.1.num_batches_tracked",
    "layer3.1.conv1.weight",
    "layer3.1.bn1.weight", "layer3.1.bn1.bias", "layer3.1.bn1.running_mean", "layer3.1.bn1.running_var",
    "layer3.1.bn1.num_batches_tracked",
    "layer3.1.conv2.weight",
    "layer3.1.bn2.weight", "layer3.1.bn2.bias", "layer3.1.bn2.running_mean", "layer3.1.bn2.running_var",
    "layer3.1.bn2.num_batches_tracked",
    "layer4.0.conv1.weight",
    "layer4.0.bn1.weight", "layer4.0.bn1.bias", "layer4.0.bn1.running_mean", "layer4.0.bn1.running_var",
    "layer4.0.bn1.num_batches_tracked",
    "layer4.0.conv2.weight",
    "layer4.0.bn2.weight", "layer4.0.bn2.bias", "layer4.0.bn2.running_mean", "layer4.0.bn2.running_var",
    "layer4.0.bn2.num_batches_tracked",
    "layer4.0.downsample.0.weight",
    "layer4.0.downsample.1.weight", "layer4.0.downsample.1.bias", "layer4.0.downsample.1.running_mean",
    "layer4.0.downsample.1.running_var", "layer4.0.downsample.1.num_batches_tracked",
    "layer4.1.conv1.weight",
    "layer4.1.bn1.weight", "layer4.1.bn1.bias", "layer4.1.bn1.running_mean", "layer4.1.bn1.running_var",
    "layer4.1.bn1.num_batches_tracked",
    "layer4.1.conv2.weight",
    "layer4.1.bn2.weight", "layer4.1.bn2.bias", "layer4.1.bn2.running_mean", "layer4.1.bn2.running_var",
    "layer4.1.bn2.num_batches_tracked",
    "fc.weight", "fc.bias",
]  # fmt: skip
HEAD_KEYS = {"fc1.weight", "fc1.bias", "fc2.weight", "fc2.bias", "act_mean", "act_std"}


def n_params(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())


def randomized(module: nn.Module, seed: int = 0) -> nn.Module:
    """Non-trivial BatchNorm statistics too, so "identical outputs" actually tests the buffers."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, t in module.state_dict().items():
            if name.endswith("running_var"):
                t.copy_(torch.rand(t.shape, generator=g) + 0.5)
            elif name.endswith("running_mean") or name.endswith("bn1.bias"):
                t.copy_(torch.randn(t.shape, generator=g) * 0.1)
    return module.eval()


@pytest.fixture(scope="module")
def r18_encoder() -> ResNetEncoder:
    torch.manual_seed(0)
    return randomized(ResNetEncoder("resnet18"))


@pytest.fixture(scope="module")
def images() -> torch.Tensor:
    return torch.randn(2, 3, 64, 64, generator=torch.Generator().manual_seed(1))


# ---------------------------------------------------------------- ResNet layout


def test_resnet18_has_torchvision_keys_and_param_count():
    model = resnet18()
    assert list(model.state_dict()) == TORCHVISION_RESNET18_KEYS
    assert n_params(model) == 11_689_512
    assert model.state_dict()["conv1.weight"].shape == (64, 3, 7, 7)
    assert model.state_dict()["layer4.0.downsample.0.weight"].shape == (512, 256, 1, 1)
    assert model.state_dict()["fc.weight"].shape == (1000, 512)


def test_resnet34_blocks_and_param_count():
    keys = list(resnet34().state_dict())
    for layer, blocks in zip(range(1, 5), (3, 4, 6, 3), strict=True):
        assert f"layer{layer}.{blocks - 1}.conv2.weight" in keys
        assert f"layer{layer}.{blocks}.conv1.weight" not in keys
    assert n_params(resnet34()) == 21_797_672


def test_resnet_encoder_uses_hpr_key_layout():
    enc = ResNetEncoder("resnet18")
    assert list(enc.state_dict()) == ["model." + k for k in TORCHVISION_RESNET18_KEYS if not k.startswith("fc.")]
    assert isinstance(enc.model.fc, nn.Identity)
    assert n_params(ResNetEncoder("resnet34")) == 21_797_672 - (512 * 1000 + 1000)


@pytest.mark.parametrize("name", ["resnet18", "resnet34", "small_cnn"])
@pytest.mark.parametrize("size", [224, 128])
def test_encoders_output_512(name, size):
    enc = build_encoder(name).eval()
    assert enc.out_dim == 512
    with torch.no_grad():
        assert enc(torch.randn(2, 3, size, size)).shape == (2, 512)


def test_small_cnn_is_small_and_handles_96px():
    cnn = SmallCNN().eval()
    assert 1_000_000 <= n_params(cnn) <= 2_000_000
    with torch.no_grad():
        assert cnn(torch.randn(1, 3, 96, 96)).shape == (1, 512)


def test_build_encoder_rejects_unknown_name():
    with pytest.raises(ValueError, match="resnet50"):
        build_encoder("resnet50")


# ---------------------------------------------------------------- BC head


def test_bc_policy_keys_follow_original_dobbe_layout():
    policy = BCPolicy(ResNetEncoder("resnet18"))
    expected = {"encoder.model." + k for k in TORCHVISION_RESNET18_KEYS if not k.startswith("fc.")} | HEAD_KEYS
    assert set(policy.state_dict()) == expected
    assert policy.fc1.weight.shape == (512, 1024) and policy.fc2.weight.shape == (7, 512)
    assert policy.act_mean.shape == policy.act_std.shape == (7,)
    assert BCPolicy(ResNetEncoder("resnet18"), use_depth=False).fc1.weight.shape == (512, 512)


def test_bc_policy_forward_with_and_without_depth(r18_encoder, images):
    depth = torch.rand(2, 16)
    with_depth = BCPolicy(r18_encoder).eval()
    no_depth = BCPolicy(SmallCNN(), use_depth=False).eval()
    with torch.no_grad():
        out = with_depth(images, depth)
        assert out.shape == (2, 7)
        assert not torch.allclose(out, with_depth(images, depth + 1.0)), "depth must reach the output"
        assert no_depth(images).shape == (2, 7)
        assert torch.equal(no_depth(images), no_depth(images, depth))
    with pytest.raises(ValueError, match="depth16"):
        with_depth(images)
    with pytest.raises(ValueError, match="depth16"):
        with_depth(images, torch.rand(2, 8))


def test_action_stats_round_trip_and_validation():
    policy = BCPolicy(SmallCNN(), use_depth=False)
    mean, std = torch.linspace(-1, 1, 7), torch.linspace(0.01, 0.5, 7)
    policy.set_action_stats(mean, std)
    a = torch.randn(4, 7)
    assert torch.allclose(policy.normalize(policy.denormalize(a)), a, atol=1e-6)
    assert torch.allclose(policy.denormalize(torch.zeros(1, 7))[0], mean)
    policy.set_action_stats(SimpleNamespace(mean=np.zeros(7), std=np.full(7, 2.0)))  # e.g. policy.data.ActionStats
    assert torch.equal(policy.act_std, torch.full((7,), 2.0))
    with pytest.raises(ValueError, match="std > 0"):
        policy.set_action_stats(mean, torch.zeros(7))
    with pytest.raises(ValueError, match="7 values"):
        policy.set_action_stats(mean[:6], std[:6])


# ---------------------------------------------------------------- encoder weight loading


def test_hpr_file_round_trip(tmp_path, r18_encoder, images):
    path = tmp_path / "hpr.pt"
    torch.save({"model": r18_encoder.state_dict()}, path)
    fresh = ResNetEncoder("resnet18").eval()
    report = load_encoder_weights(fresh, path)
    assert isinstance(report, LoadReport) and report.ok
    assert report.missing == [] and report.unexpected == [] and report.ignored == []
    assert report.loaded == list(fresh.state_dict()) and report.prefixes == ["model."]
    assert str(path) in str(report) and "Missing (0)" in str(report)
    with torch.no_grad():
        assert torch.equal(fresh(images), r18_encoder(images))


@pytest.mark.parametrize(
    ("wrap", "prefix"),
    [
        (lambda sd: {"model": {"encoder." + k: v for k, v in sd.items()}}, "encoder."),
        (lambda sd: {"model": {"module.encoder.model." + k: v for k, v in sd.items()}}, "module.encoder.model."),
        (lambda sd: {"state_dict": {"module." + k: v for k, v in sd.items()}}, "module."),
        (lambda sd: dict(sd), None),
    ],
    ids=["encoder.", "module.encoder.model.", "state_dict+module.", "bare"],
)
def test_prefixed_variants_load_fully(r18_encoder, images, wrap, prefix):
    bare = {k.removeprefix("model."): v for k, v in r18_encoder.state_dict().items()}
    fresh = ResNetEncoder("resnet18").eval()
    report = load_encoder_weights(fresh, wrap(bare))
    assert report.ok and len(report.loaded) == len(bare)
    assert report.prefixes == ([prefix] if prefix else [])
    with torch.no_grad():
        assert torch.equal(fresh(images), r18_encoder(images))


def test_classifier_fc_is_ignored_by_encoder_but_loaded_into_full_resnet(tmp_path):
    torchvision_like = resnet18().state_dict()
    path = tmp_path / "imagenet.pt"
    torch.save(torchvision_like, path)
    report = load_encoder_weights(ResNetEncoder("resnet18"), path)
    assert report.ok and report.ignored == ["fc.weight", "fc.bias"] and report.unexpected == []
    assert "Ignored classifier keys (2): fc.weight, fc.bias" in str(report)
    full = resnet18()
    assert load_encoder_weights(full, path).ignored == []
    assert torch.equal(full.fc.weight, torchvision_like["fc.weight"])


def test_depth_mismatch_reports_missing_and_unexpected_by_name():
    r34 = ResNetEncoder("resnet34").state_dict()
    into18 = load_encoder_weights(ResNetEncoder("resnet18"), {"model": r34})
    assert into18.missing == [] and "model.layer3.5.conv1.weight" in into18.unexpected
    into34 = load_encoder_weights(ResNetEncoder("resnet34"), {"model": ResNetEncoder("resnet18").state_dict()})
    assert "model.layer3.5.conv1.weight" in into34.missing and into34.unexpected == []
    assert not into34.ok and "layer1.2.conv1.weight" in str(into34)


def test_bad_files_raise_value_error_naming_the_file(tmp_path, r18_encoder):
    wrong_shape = dict(r18_encoder.state_dict())
    wrong_shape["model.conv1.weight"] = torch.zeros(64, 4, 7, 7)
    cases = {
        "shape.pt": ({"model": wrong_shape}, r"model\.conv1\.weight \(64, 4, 7, 7\)"),
        "unrelated.pt": ({"model": {"head.weight": torch.zeros(3), "head.bias": torch.zeros(3)}}, "no key matches"),
        "small_cnn.pt": ({"model": SmallCNN().state_dict()}, "no key matches"),
    }
    for name, (payload, message) in cases.items():
        torch.save(payload, tmp_path / name)
        with pytest.raises(ValueError, match=message) as err:
            load_encoder_weights(ResNetEncoder("resnet18"), tmp_path / name)
        assert name in str(err.value)
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint")
    for trust in (False, True):
        with pytest.raises(ValueError, match="garbage.pt: not a readable torch checkpoint"):
            load_encoder_weights(ResNetEncoder("resnet18"), tmp_path / "garbage.pt", trust=trust)


# Original Dobb-E policy checkpoints: tests/test_policy_original.py (the original's own file layout).


# ---------------------------------------------------------------- VINN


def _bank(n: int = 20, seed: int = 3) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(n, 512, generator=g) * 0.05, torch.randn(n, 7, generator=g)


def test_vinn_k1_returns_the_neighbours_own_action():
    emb, act = _bank()
    vinn = VINN(SmallCNN(), k=1).fit(emb, act)
    assert torch.equal(vinn.predict(emb), act)


def test_vinn_k5_is_softmax_weighted_mean():
    emb, act = _bank()
    vinn = VINN(SmallCNN(), k=5).fit(emb, act)
    query = torch.randn(3, 512, generator=torch.Generator().manual_seed(4)) * 0.05
    e, a, q = emb.double().numpy(), act.double().numpy(), query.double().numpy()
    expected = []
    for row in q:
        d = np.sqrt(((e - row) ** 2).sum(axis=1))
        nearest = np.argsort(d, kind="stable")[:5]
        w = np.exp(-d[nearest]) / np.exp(-d[nearest]).sum()
        expected.append((w[:, None] * a[nearest]).sum(axis=0))
    got = vinn.predict(query)
    np.testing.assert_allclose(got.numpy(), np.array(expected), rtol=1e-5, atol=1e-6)
    assert torch.equal(got, vinn.predict(query)), "deterministic"


def test_vinn_bank_saves_in_state_dict_and_fits_from_a_loader():
    torch.manual_seed(5)
    images = torch.randn(6, 3, 32, 32)
    actions = torch.randn(6, 7)
    encoder = randomized(SmallCNN()).train()
    loader = [{"image": images[:4], "action": actions[:4]}, {"image": images[4:], "action": actions[4:]}]
    vinn = VINN(encoder, k=3).fit(loader)
    assert vinn.bank_embeddings.shape == (6, 512) and torch.equal(vinn.bank_actions, actions)
    assert encoder.training, "embed() restores the caller's mode"
    with torch.no_grad():
        torch.testing.assert_close(vinn.bank_embeddings, encoder.eval()(images))  # BN running stats were used
    by_tuple = VINN(encoder, k=3).fit([(images, torch.zeros(6, 16), actions)])
    assert torch.equal(by_tuple.bank_embeddings, vinn.bank_embeddings)

    vinn.set_action_stats(torch.zeros(7), torch.full((7,), 0.1))
    restored = VINN(SmallCNN(), k=3)
    restored.load_state_dict(vinn.state_dict())
    assert torch.equal(restored.bank_embeddings, vinn.bank_embeddings)
    assert torch.equal(restored(images), vinn(images)) and torch.equal(restored.act_std, vinn.act_std)
    with pytest.raises(RuntimeError, match="empty"):
        VINN(SmallCNN()).predict(torch.zeros(1, 512))
