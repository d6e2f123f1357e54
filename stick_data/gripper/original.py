"""The original Dobb-E gripper labeler (``gripper_model.pth`` from imitation-in-homes), run as the original ran it.

Its network: torchvision ResNet18 under ``resnet18.*`` with ``fc`` replaced by the identity, then ``regressor``
= Dropout, Linear 512->256, ReLU, Dropout, Linear 256->128, ReLU, Linear 128->1, and a sigmoid; saved as a bare
state dict (told apart from ours by those keys). Its input is the full-resolution frame in the training
orientation (portrait frames turned clockwise, as the converter turns them) as RGB, ``transforms.Resize((224,
224))`` on the PIL image, ``ToTensor`` and ImageNet mean/std; one opening per frame, no filtering.

``pil_resize`` is Pillow's own bilinear resize (the original's bytes by construction, and 15x faster here than
re-stating its fixed-point arithmetic in torch). The resize and the normalization run per frame in the
converter's decoding threads; inference runs batched.

Two precisions. ``fp32`` gives the original's openings (within 1e-5 of its network in torch): ONNX Runtime when
it is installed (2x eager torch on 2 threads, its idle threads not spin-waiting so the decoders keep their
cores), torch otherwise. ``bf16`` runs the network in bfloat16 (``nets.bf16``; 2-3x faster than fp32 on a CPU
with AMX or AVX512-BF16, refused elsewhere, where it is emulated and slower): its openings differ from fp32's by
up to ``BF16_OPENING_BOUND`` (``stick_data.precision``).
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch
from PIL import Image
from torch import nn

from ..precision import LABELER_PRECISIONS

INPUT_SIZE = 224
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
FORMAT = "dobbe_original"  # how completed.txt names this labeler's file format


def is_original_state_dict(obj: object) -> bool:
    return (
        isinstance(obj, Mapping)
        and any(str(k).startswith("resnet18.") for k in obj)
        and any(str(k).startswith("regressor.") for k in obj)
    )


def pil_resize(rgb: np.ndarray, size: tuple[int, int] = (INPUT_SIZE, INPUT_SIZE)) -> np.ndarray:
    """``transforms.Resize(size)`` on the PIL image, as the original ran it: Pillow's own bilinear (antialiased)
    resampling, so the bytes are Pillow's by construction (torch's antialiased uint8 resize differs from it by one
    level in up to an eighth of the pixels). ``size`` is (height, width), as torchvision's ``Resize`` takes it."""
    out_h, out_w = size
    return np.asarray(Image.fromarray(np.ascontiguousarray(rgb)).resize((out_w, out_h), Image.BILINEAR))


_MEAN = np.array(IMAGENET_MEAN, np.float32).reshape(3, 1, 1)
_STD = np.array(IMAGENET_STD, np.float32).reshape(3, 1, 1)


def normalize_frame(frame: np.ndarray) -> np.ndarray:
    """(224, 224, 3) uint8 -> (3, 224, 224) float32: ``ToTensor`` then ImageNet ``Normalize``, in float32 as
    torchvision computes them (numpy, so the converter's decoding threads run it beside the network)."""
    x = np.ascontiguousarray(frame.transpose(2, 0, 1), dtype=np.float32)
    x /= np.float32(255.0)
    x -= _MEAN
    x /= _STD
    return x


# ---------------------------------------------------------------- the network


class OriginalGripperNet(nn.Module):
    """(B, 3, 224, 224) normalized frames -> (B,) opening in [0, 1]; module names as in the original file."""

    def __init__(self) -> None:
        super().__init__()
        from nets.resnet import resnet18  # the torchvision-layout ResNet, shared with the policy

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

    def __init__(self, net: nn.Module, threads: int, batch_size: int) -> None:
        import onnxruntime as ort

        buf = io.BytesIO()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notes
            torch.onnx.export(net, (torch.zeros(1, 3, INPUT_SIZE, INPUT_SIZE),), buf, input_names=["image"],
                              output_names=["opening"], dynamic_axes={"image": {0: "batch"}, "opening": {0: "batch"}},
                              opset_version=17, dynamo=False)  # fmt: skip
        options = ort.SessionOptions()
        options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
        # The converter decodes frames on the same cores while a batch is inferred: idle ORT threads that
        # spin-wait for work would take those cycles from the decoders.
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        self.session = ort.InferenceSession(buf.getvalue(), options, providers=["CPUExecutionProvider"])
        # one batch at load: the first run also allocates ORT's memory arena, a once-per-labeler cost
        self(torch.zeros(batch_size, 3, INPUT_SIZE, INPUT_SIZE))

    def __call__(self, x: torch.Tensor) -> np.ndarray:
        return self.session.run(None, {"image": x.numpy()})[0]


def _bf16_runner(net: nn.Module, threads: int, size: int):
    """The network in bfloat16 on batches of exactly ``size``, traced at load: a shorter batch (a recording's
    last) is padded, which costs less than tracing a graph for each length met."""
    from nets.bf16 import Bf16Graphs, bf16_supported

    if not bf16_supported():
        raise ValueError("gripper labeler precision bf16 needs a CPU with native bf16 (AMX or AVX512-BF16), which this "
                         "one lacks (bf16 would be emulated, slower than fp32): use fp32")  # fmt: skip
    graphs = Bf16Graphs(net)
    graphs(torch.zeros(size, 3, INPUT_SIZE, INPUT_SIZE))

    def run(x: torch.Tensor) -> np.ndarray:
        # OpenMP keeps a thread count per calling thread, and the converter infers on a thread of its own
        # (one per recording): set here, the count reaches the thread that runs the graph.
        torch.set_num_threads(threads)
        n = len(x)
        if n < size:
            x = torch.cat([x, x.new_zeros((size - n, *x.shape[1:]))])
        return graphs(x).numpy()[:n]

    return run


class OriginalLabeler:
    """The original labeler behind the converter's labeler interface: ``prepare`` runs per frame in the decoding
    threads (full frame -> normalized 224x224), ``predict_prepared`` per batch."""

    reads_full_frame = True
    format = FORMAT
    # Frames per inference batch. bf16 on AMX is fast enough that memory traffic rules: batches of 8 keep
    # the activations in cache and converted ~15 % faster than 32 beside the decoders; fp32 showed no difference.
    BATCH_SIZES = {"fp32": 32, "bf16": 8}
    default_filter = 1  # the original labels every frame on its own

    def __init__(self, net: OriginalGripperNet, backend: str = "auto", threads: int | None = None,
                 precision: str = "fp32") -> None:  # fmt: skip
        self.net = net
        self.precision = precision
        threads = threads or torch.get_num_threads()
        if precision not in LABELER_PRECISIONS:
            raise ValueError(
                f"gripper labeler precision {precision!r}: expected one of {', '.join(LABELER_PRECISIONS)}"
            )
        self.batch_size = self.BATCH_SIZES[precision]
        if precision == "bf16":
            self.backend, self._run = "torch-bf16", _bf16_runner(net, threads, self.batch_size)
            return
        if backend == "auto":
            import importlib.util

            backend = "onnx" if importlib.util.find_spec("onnxruntime") is not None else "torch"
        self.backend = backend
        self._run = _OnnxRunner(net, threads, self.batch_size) if backend == "onnx" else self._torch

    @classmethod
    def load(cls, state_dict: Mapping[str, torch.Tensor], source: str | os.PathLike, **kw) -> OriginalLabeler:
        """``ValueError`` naming ``source`` for a file not in the original's layout or a precision refused here."""
        net = load_original(state_dict, str(Path(source)))
        try:
            return cls(net, **kw)
        except ValueError as e:
            raise ValueError(f"{Path(source)}: {e}") from None

    @torch.inference_mode()
    def _torch(self, x: torch.Tensor) -> np.ndarray:
        return self.net(x).numpy()

    @staticmethod
    def prepare(full_rgb: np.ndarray) -> np.ndarray:
        """Full frame -> the network's (3, 224, 224) float32 input (resized and normalized in the decoding
        threads, so the inference thread only runs the network)."""
        return normalize_frame(pil_resize(full_rgb))

    def predict_prepared(self, inputs: np.ndarray) -> np.ndarray:
        """(B, 3, 224, 224) float32 from ``prepare`` -> (B,) float64 openings."""
        inputs = np.ascontiguousarray(inputs, dtype=np.float32)
        out = [np.asarray(self._run(torch.from_numpy(inputs[s : s + self.batch_size]))).reshape(-1)
               for s in range(0, len(inputs), self.batch_size)]  # fmt: skip
        return np.concatenate(out).astype(np.float64) if out else np.zeros(0)

    def predict(self, full_frames: np.ndarray) -> np.ndarray:
        """(B, H, W, 3) uint8 full-resolution landscape RGB -> (B,) openings."""
        return self.predict_prepared(np.stack([self.prepare(f) for f in full_frames]))
