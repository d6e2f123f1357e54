"""Independent re-statements of the original Dobb-E (imitation-in-homes) code paths, for fidelity tests.

Written from the original's description (../shared/reference/real-world-notes.md and the issue notes), in
float64 with ``torch.nn.functional`` on raw state-dict tensors and numpy, sharing no code with ``policy`` or
``stick_data``: a test that compares the two catches a mistake in either. Also writes files in the original's
on-disk layouts.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406])
IMAGENET_STD = np.array([0.229, 0.224, 0.225])
BLOCKS = {"resnet18": (2, 2, 2, 2), "resnet34": (3, 4, 6, 3)}


# ---------------------------------------------------------------- random weights in the torchvision layout


def resnet_state_dict(arch: str, prefix: str, gen: torch.Generator) -> dict[str, torch.Tensor]:
    """torchvision ResNet18/34 tensors (no ``fc``) with random weights and BatchNorm statistics, scaled so
    activations stay of order one through the network."""
    sd: dict[str, torch.Tensor] = {}

    def conv(name: str, cout: int, cin: int, k: int) -> None:
        sd[f"{prefix}{name}.weight"] = torch.randn(cout, cin, k, k, generator=gen) * (2.0 / (cin * k * k)) ** 0.5

    def bn(name: str, c: int, gain: float = 1.0) -> None:
        sd[f"{prefix}{name}.weight"] = gain * (0.8 + 0.4 * torch.rand(c, generator=gen))
        sd[f"{prefix}{name}.bias"] = 0.1 * torch.randn(c, generator=gen)
        sd[f"{prefix}{name}.running_mean"] = 0.1 * torch.randn(c, generator=gen)
        sd[f"{prefix}{name}.running_var"] = 0.5 + torch.rand(c, generator=gen)
        sd[f"{prefix}{name}.num_batches_tracked"] = torch.tensor(100)

    conv("conv1", 64, 3, 7)
    bn("bn1", 64)
    cin = 64
    for layer, (blocks, width) in enumerate(zip(BLOCKS[arch], (64, 128, 256, 512), strict=True), start=1):
        for b in range(blocks):
            name = f"layer{layer}.{b}"
            stride = 2 if layer > 1 and b == 0 else 1
            conv(f"{name}.conv1", width, cin, 3)
            bn(f"{name}.bn1", width)
            conv(f"{name}.conv2", width, width, 3)
            bn(f"{name}.bn2", width, gain=0.3)  # residual branches small: the sum stays bounded
            if stride != 1 or cin != width:
                conv(f"{name}.downsample.0", width, cin, 1)
                bn(f"{name}.downsample.1", width)
            cin = width
    return sd


# ---------------------------------------------------------------- forward passes (float64)


def _bn(x: torch.Tensor, sd: dict, name: str) -> torch.Tensor:
    w, b = sd[f"{name}.weight"].double(), sd[f"{name}.bias"].double()
    mean, var = sd[f"{name}.running_mean"].double(), sd[f"{name}.running_var"].double()
    return (x - mean[None, :, None, None]) / torch.sqrt(var[None, :, None, None] + 1e-5) * w[None, :, None, None] + b[
        None, :, None, None
    ]


def resnet_features(x: torch.Tensor, sd: dict, prefix: str, arch: str) -> torch.Tensor:
    """torchvision's ResNet forward up to the global average pool: (B, 3, H, W) -> (B, 512), float64."""
    sd = {k[len(prefix) :]: v for k, v in sd.items() if k.startswith(prefix)}
    x = x.double()
    x = F.relu(_bn(F.conv2d(x, sd["conv1.weight"].double(), stride=2, padding=3), sd, "bn1"))
    x = F.max_pool2d(x, 3, stride=2, padding=1)
    for layer, blocks in enumerate(BLOCKS[arch], start=1):
        for b in range(blocks):
            name = f"layer{layer}.{b}"
            stride = 2 if layer > 1 and b == 0 else 1
            out = F.relu(_bn(F.conv2d(x, sd[f"{name}.conv1.weight"].double(), stride=stride, padding=1), sd,
                             f"{name}.bn1"))  # fmt: skip
            out = _bn(F.conv2d(out, sd[f"{name}.conv2.weight"].double(), padding=1), sd, f"{name}.bn2")
            if f"{name}.downsample.0.weight" in sd:
                x = _bn(F.conv2d(x, sd[f"{name}.downsample.0.weight"].double(), stride=stride), sd,
                        f"{name}.downsample.1")  # fmt: skip
            x = F.relu(out + x)
    return x.mean(dim=(2, 3))


def linear(x: torch.Tensor, sd: dict, name: str) -> torch.Tensor:
    return x @ sd[f"{name}.weight"].double().T + sd[f"{name}.bias"].double()


# ---------------------------------------------------------------- the original policy


def robot_image(rgb: np.ndarray) -> torch.Tensor:
    """The original robot's image path: cv2 INTER_CUBIC to 256x256, centre 224 crop, /255, ImageNet."""
    square = cv2.resize(rgb, (256, 256), interpolation=cv2.INTER_CUBIC).astype(np.float64) / 255.0
    crop = square[16:240, 16:240]
    return torch.from_numpy(((crop - IMAGENET_MEAN) / IMAGENET_STD).transpose(2, 0, 1).copy())[None]


def depth_medians(depth: np.ndarray) -> np.ndarray:
    """NaN/inf/negative -> 0, 4x4 average pool (192x256 -> 48x64), the lower median of each 12x16 cell of a
    4x4 grid, row-major: (16,)."""
    d = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float64)
    pooled = d.reshape(48, 4, 64, 4).mean(axis=(1, 3))
    out = []
    for r in range(4):
        for c in range(4):
            cell = np.sort(pooled[12 * r : 12 * (r + 1), 16 * c : 16 * (c + 1)].ravel())
            out.append(cell[(cell.size - 1) // 2])  # torch.median: the lower of the two middle values
    return np.array(out)


def policy_action(sd: dict, rgb: np.ndarray, depth: np.ndarray, use_depth: bool) -> np.ndarray:
    """The original's de-normalized action for one camera frame: fc2(relu(fc1(cat))) * std + mean, where cat is
    [features, depth medians tiled 32 times] or, without depth, [features, features]."""
    features = resnet_features(robot_image(rgb), sd, "encoder.model.", "resnet34")
    if use_depth:
        second = torch.from_numpy(np.tile(depth_medians(depth), 32))[None]
    else:
        second = features
    hidden = F.relu(linear(torch.cat([features, second], dim=1), sd, "fc1"))
    out = linear(hidden, sd, "fc2")[0]
    return (out * sd["act_std"].double() + sd["act_mean"].double()).numpy()


def write_policy_checkpoint(path: Path, use_depth: bool, seed: int = 0) -> dict:
    """An original Dobb-E policy file: ``{"cfg": plain dict, "epoch", "model", "optimizer", "scheduler",
    "loss_fn"}``, ResNet34 under ``encoder.model.``, fc1 (512, 1024), fc2 (7, 512), act_mean/act_std (gripper
    mean 0, std 1). Returns the state dict."""
    gen = torch.Generator().manual_seed(seed)
    sd = resnet_state_dict("resnet34", "encoder.model.", gen)
    sd["fc1.weight"] = torch.randn(512, 1024, generator=gen) * (1 / 1024) ** 0.5
    sd["fc1.bias"] = 0.05 * torch.randn(512, generator=gen)
    sd["fc2.weight"] = torch.randn(7, 512, generator=gen) * (2 / 512) ** 0.5
    sd["fc2.bias"] = 0.05 * torch.randn(7, generator=gen)
    sd["act_mean"] = torch.cat([0.005 * torch.randn(6, generator=gen), torch.zeros(1)])
    sd["act_std"] = torch.cat([0.01 + 0.04 * torch.rand(6, generator=gen), torch.ones(1)])
    params = [torch.nn.Parameter(v.clone()) for k, v in sd.items() if k.endswith(("weight", "bias"))]
    optimizer = torch.optim.Adam(params, lr=3e-5, weight_decay=1.5e-6)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=50)
    cfg = {"use_depth": use_depth, "batch_size": 256, "image_size": 224, "model": {"_target_": "models.bc.DepthBC"},
           "encoder": {"_target_": "models.encoders.timm_encoders.TimmSSL", "model_name": "hf-hub:notmahi/dobb-e"}}  # fmt: skip
    torch.save({"cfg": cfg, "epoch": 49, "model": sd, "optimizer": optimizer.state_dict(),
                "scheduler": scheduler.state_dict(), "loss_fn": torch.nn.MSELoss().state_dict()}, path)  # fmt: skip
    return sd


# ---------------------------------------------------------------- the original gripper labeler


def write_gripper_model(path: Path, seed: int = 0) -> dict:
    """The original ``gripper_model.pth``: a bare state dict, ResNet18 under ``resnet18.`` (no ``fc``), then
    ``regressor.{1,4,6}`` (Linear 512->256, 256->128, 128->1 between Dropout/ReLU layers)."""
    gen = torch.Generator().manual_seed(seed)
    sd = resnet_state_dict("resnet18", "resnet18.", gen)
    for index, (cout, cin) in {1: (256, 512), 4: (128, 256), 6: (1, 128)}.items():
        sd[f"regressor.{index}.weight"] = torch.randn(cout, cin, generator=gen) * (2 / cin) ** 0.5
        sd[f"regressor.{index}.bias"] = 0.05 * torch.randn(cout, generator=gen)
    torch.save(sd, path)
    return sd


def gripper_opening(sd: dict, rgb: np.ndarray) -> float:
    """The original labeler on one full-resolution RGB frame: PIL ``Resize((224, 224))`` (bilinear), ToTensor,
    ImageNet mean/std, ResNet18 features, the regressor, sigmoid."""
    from PIL import Image

    small = np.asarray(Image.fromarray(rgb).resize((224, 224), Image.BILINEAR), dtype=np.float64) / 255.0
    x = torch.from_numpy(((small - IMAGENET_MEAN) / IMAGENET_STD).transpose(2, 0, 1).copy())[None]
    h = resnet_features(x, sd, "resnet18.", "resnet18")
    h = F.relu(linear(h, sd, "regressor.1"))
    h = F.relu(linear(h, sd, "regressor.4"))
    return float(torch.sigmoid(linear(h, sd, "regressor.6"))[0, 0])
