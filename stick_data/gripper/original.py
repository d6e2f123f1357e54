"""The original Dobb-E gripper labeler (``gripper_model.pth`` from imitation-in-homes), run as the original ran it.

Its network: torchvision ResNet18 under ``resnet18.*`` with ``fc`` replaced by the identity, then ``regressor``
= Dropout, Linear 512->256, ReLU, Dropout, Linear 256->128, ReLU, Linear 128->1, and a sigmoid; saved as a bare
state dict (told apart from ours by those keys). Its input is the full-resolution frame in the training
orientation (portrait frames turned clockwise, as the converter turns them) as RGB, ``transforms.Resize((224,
224))`` on the PIL image, ``ToTensor`` and ImageNet mean/std; one opening per frame, no filtering.

``pil_resize`` reproduces Pillow's bilinear (antialiased) resampling of 8-bit images exactly, integer
arithmetic included (Pillow's ``Resample.c``: separable triangle filter widened by the scale, coefficients
normalized then fixed-point with 22 fraction bits, a horizontal pass rounded to uint8, then a vertical pass);
torch's antialiased uint8 resize differs from it by one level in up to an eighth of the pixels. Inference runs
batched on ONNX Runtime (2x eager torch on 2 threads) when it is installed, torch otherwise.
"""

from __future__ import annotations

import io
import math
import os
import warnings
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from torch import nn

INPUT_SIZE = 224
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
FORMAT = "dobbe_original"  # how completed.txt names this labeler's file format
_PRECISION_BITS = 32 - 8 - 2  # Pillow's fixed-point fraction bits for 8-bit images


def is_original_state_dict(obj: object) -> bool:
    return (
        isinstance(obj, Mapping)
        and any(str(k).startswith("resnet18.") for k in obj)
        and any(str(k).startswith("regressor.") for k in obj)
    )


# ---------------------------------------------------------------- Pillow's bilinear resize, exactly


@lru_cache(maxsize=16)
def _coefficients(in_size: int, out_size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(source index (out, taps), int32 fixed-point weights (out, taps)) as Pillow's ``precompute_coeffs`` and
    ``normalize_coeffs_8bpc`` make them for the bilinear filter (support 1); unused taps weigh 0."""
    scale = in_size / out_size
    filterscale = max(scale, 1.0)
    inv_filterscale = 1.0 / filterscale
    support = 1.0 * filterscale
    taps = int(math.ceil(support)) * 2 + 1
    index = np.zeros((out_size, taps), np.int64)
    weights = np.zeros((out_size, taps), np.int32)
    for xx in range(out_size):
        center = (xx + 0.5) * scale
        xmin = max(int(center - support + 0.5), 0)  # C's (int) truncates toward zero, as int() does
        xmax = min(int(center + support + 0.5), in_size) - xmin
        w = [max(0.0, 1.0 - abs((x + xmin - center + 0.5) * inv_filterscale)) for x in range(xmax)]
        total = 0.0
        for v in w:  # summed in order, as the C loop does (numpy's pairwise sum rounds differently)
            total += v
        if total != 0.0:
            w = [v / total for v in w]
        weights[xx, :xmax] = [int(-0.5 + v * (1 << _PRECISION_BITS)) if v < 0 else int(0.5 + v * (1 << _PRECISION_BITS))
                              for v in w]  # fmt: skip
        index[xx] = np.minimum(xmin + np.arange(taps), in_size - 1)
    return torch.from_numpy(index), torch.from_numpy(weights)


def _resample_rows(img: torch.Tensor, out_size: int) -> torch.Tensor:
    """One Pillow pass along the first axis of a contiguous uint8 (N, M) tensor: taps summed in int32 from
    1 << 21 (rounding), shifted by 22 bits and clipped to uint8."""
    index, weights = _coefficients(img.shape[0], out_size)
    acc = torch.full((out_size, img.shape[1]), 1 << (_PRECISION_BITS - 1), dtype=torch.int32)
    for j in range(index.shape[1]):
        acc += img.index_select(0, index[:, j]).to(torch.int32) * weights[:, j, None]
    return (acc >> _PRECISION_BITS).clamp_(0, 255).to(torch.uint8)


def pil_resize(rgb: np.ndarray, size: tuple[int, int] = (INPUT_SIZE, INPUT_SIZE)) -> np.ndarray:
    """``PIL.Image.fromarray(rgb).resize((width, height), Image.BILINEAR)`` for uint8 (H, W, 3), same bytes.
    ``size`` is (height, width), as torchvision's ``Resize`` takes it. Pass order as Pillow >= 10 chooses it:
    vertical first only when the height shrinks by more than twice what the width does (older Pillow always
    went horizontal first; for landscape camera frames the two agree)."""
    out_h, out_w = size
    h, w, c = rgb.shape
    img = torch.from_numpy(np.ascontiguousarray(rgb))

    def horizontal(x: torch.Tensor) -> torch.Tensor:
        rows = x.shape[0]
        t = x.permute(1, 0, 2).reshape(x.shape[1], rows * c)  # columns first: every tap is a contiguous row
        return _resample_rows(t.contiguous(), out_w).reshape(out_w, rows, c).permute(1, 0, 2).contiguous()

    def vertical(x: torch.Tensor) -> torch.Tensor:
        return _resample_rows(x.reshape(x.shape[0], -1), out_h).reshape(out_h, x.shape[1], c)

    horizontal_first = not (h - out_h > 0 and h - out_h > (w - out_w) * 2)
    passes = [(w != out_w, horizontal), (h != out_h, vertical)]
    for needed, run in passes if horizontal_first else passes[::-1]:
        if needed:
            img = run(img)
    return img.numpy()


def normalize(frames: np.ndarray) -> torch.Tensor:
    """(B, 224, 224, 3) uint8 -> (B, 3, 224, 224) float32: ``ToTensor`` then ImageNet ``Normalize``."""
    x = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float().div_(255.0)
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    return ((x - mean) / std).contiguous()


# ---------------------------------------------------------------- the network


class OriginalGripperNet(nn.Module):
    """(B, 3, 224, 224) normalized frames -> (B,) opening in [0, 1]; module names as in the original file."""

    def __init__(self) -> None:
        super().__init__()
        from policy.models.resnet import resnet18  # the torchvision-layout ResNet, shared with the policy

        self.resnet18 = resnet18()
        self.resnet18.fc = nn.Identity()
        self.regressor = nn.Sequential(nn.Dropout(), nn.Linear(512, 256), nn.ReLU(), nn.Dropout(), nn.Linear(256, 128),
                                       nn.ReLU(), nn.Linear(128, 1))  # fmt: skip

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.regressor(self.resnet18(x))).squeeze(1)


def load_original(state_dict: Mapping[str, torch.Tensor], source: str) -> OriginalGripperNet:
    net = OriginalGripperNet()
    # the original module also held an unused ``avgpool`` attribute; it has no tensors
    try:
        net.load_state_dict(dict(state_dict), strict=True)
    except RuntimeError as e:
        raise ValueError(
            f"{source}: not the original Dobb-E gripper model layout ({' '.join(str(e).split())})"
        ) from None
    return net.eval()


class _OnnxRunner:
    """The network exported once (in memory) and run by ONNX Runtime on ``threads`` threads."""

    def __init__(self, net: nn.Module, threads: int) -> None:
        import onnxruntime as ort

        buf = io.BytesIO()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notes
            torch.onnx.export(net, (torch.zeros(1, 3, INPUT_SIZE, INPUT_SIZE),), buf, input_names=["image"],
                              output_names=["opening"], dynamic_axes={"image": {0: "batch"}, "opening": {0: "batch"}},
                              opset_version=17, dynamo=False)  # fmt: skip
        options = ort.SessionOptions()
        options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
        self.session = ort.InferenceSession(buf.getvalue(), options, providers=["CPUExecutionProvider"])

    def __call__(self, x: torch.Tensor) -> np.ndarray:
        return self.session.run(None, {"image": x.numpy()})[0]


class OriginalLabeler:
    """The original labeler behind the converter's labeler interface: ``prepare`` runs per frame in the decoding
    threads (full frame -> 224x224 uint8), ``predict_prepared`` per batch."""

    reads_full_frame = True
    format = FORMAT
    batch_size = 32
    default_filter = 1  # the original labels every frame on its own

    def __init__(self, net: OriginalGripperNet, backend: str = "auto", threads: int | None = None) -> None:
        self.net = net
        threads = threads or torch.get_num_threads()
        if backend == "auto":
            import importlib.util

            backend = "onnx" if importlib.util.find_spec("onnxruntime") is not None else "torch"
        self.backend = backend
        self._run = _OnnxRunner(net, threads) if backend == "onnx" else self._torch

    @classmethod
    def load(cls, state_dict: Mapping[str, torch.Tensor], source: str | os.PathLike, **kw) -> OriginalLabeler:
        return cls(load_original(state_dict, str(Path(source))), **kw)

    @torch.inference_mode()
    def _torch(self, x: torch.Tensor) -> np.ndarray:
        return self.net(x).numpy()

    def prepare(self, full_rgb: np.ndarray) -> np.ndarray:
        return pil_resize(full_rgb)

    def predict_prepared(self, inputs: np.ndarray) -> np.ndarray:
        """(B, 224, 224, 3) uint8 from ``prepare`` -> (B,) float64 openings."""
        out = [np.asarray(self._run(normalize(inputs[s : s + self.batch_size]))).reshape(-1)
               for s in range(0, len(inputs), self.batch_size)]  # fmt: skip
        return np.concatenate(out).astype(np.float64) if out else np.zeros(0)

    def predict(self, full_frames: np.ndarray) -> np.ndarray:
        """(B, H, W, 3) uint8 full-resolution landscape RGB -> (B,) openings."""
        return self.predict_prepared(np.stack([self.prepare(f) for f in full_frames]))
