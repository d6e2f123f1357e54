"""``policy.load(path)``: a trained checkpoint as an object that acts on raw camera frames,
through exactly the preprocessing used in training.

``policy.load(path, backend="onnx")`` runs the same network with ONNX Runtime (about 2x faster than
eager torch on 2 CPU threads, see ``bench/bench_infer.py``); preprocessing stays ``policy.preprocess``
in torch. The network is exported once per checkpoint content into ``<checkpoint>.<hash>.onnx``
beside it (atomically; a temporary folder if that one is read-only). Its actions equal the torch
backend's within ``ONNX_TOLERANCE`` (relative to the action scale, tested). Needs the ``onnx`` and
``onnxruntime`` packages.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from nets.bf16 import Bf16Graphs, bf16_supported
from stick_data.contract import DEPTH_FEATURES

from . import checkpoint
from .data import ActionStats
from .policies import PolicyKind, kind_for
from .preprocess import PreprocessConfig, preprocess_depth, preprocess_rgb
from .registry import Actor

BACKENDS = ("torch", "onnx", "onnx-int8", "torch-bf16", "auto")  # auto: the fastest that applies and is within bound
# The reduced-precision backends, each with the tag of the error report ``policy-quantize --precision TAG``
# writes beside the checkpoint: ``auto`` considers one only once that report exists.
REDUCED_PRECISION = {"onnx-int8": "int8", "torch-bf16": "bf16"}
PRECISION = {"torch": "fp32", "onnx": "fp32", **REDUCED_PRECISION}  # the arithmetic each concrete backend runs
ONNX_THREADS = 2  # the robot's CPU budget (intra-op threads)
ONNX_OPSET = 17
# |onnx - torch| <= ONNX_TOLERANCE * (1 + |action|) per normalized action value, i.e. about 1e-4 of the
# action scale (the per-axis std): float32 reassociation differences, no approximation.
ONNX_TOLERANCE = 1e-4
# ``auto`` runs a reduced-precision backend only when its report (``policy-quantize``) shows, over the validation split,
# every |int8 - fp32| below ``max_normalized`` and every axis's mean below ``mean_normalized``, in action
# standard deviations: a fifth of a std at worst, a fiftieth on average, well inside the spread of the
# training actions themselves.
PRECISION_BOUND = {"max_normalized": 0.2, "mean_normalized": 0.02}
# ... and only when its binarized gripper command (open / closed at the checkpoint's threshold) agrees with fp32's
# on at least this share of the validation samples: a flipped grasp decision is a different action however small
# the number behind it, so at most 1 sample in 100 may differ (trained checkpoints measured 99.8-100 %,
# docs/benchmarks.md).
GRIPPER_AGREEMENT_BOUND = 0.99


def build_model(method: str | dict, model_cfg: dict) -> torch.nn.Module:
    """The network a policy kind (its name or its config) builds for ``model_cfg``, untrained."""
    return kind_for(method).build(model_cfg)


@dataclass
class Policy:
    """Acts on one observation: ``act(rgb uint8 HxWx3 RGB, depth float32 HxW metres) -> (7,)``
    ``[dx, dy, dz, rx, ry, rz, gripper]`` in metres, axis-angle radians and 0..1 (de-normalized)."""

    kind: PolicyKind
    model: torch.nn.Module | OnnxModel
    stats: ActionStats
    preprocess: PreprocessConfig
    gripper_threshold: float
    axis_change: str  # "landscape" | "portrait": the P the training labels used
    config: dict
    device: torch.device
    backend: str = "torch"  # "onnx": ``model`` is an ``OnnxModel``
    checkpoint_sha256: str | None = None  # of the checkpoint file the weights came from
    precision_report: dict | None = None  # ``policy-quantize``'s measurement of this backend, when it has one
    done_threshold: float | None = None  # the done probability that ends an episode; None: the kind has no done head
    progress: float | None = field(default=None, init=False)  # the last ``act``'s done probability
    actor: Actor | None = field(default=None, init=False, repr=False)  # the kind's step-by-step memory

    def __post_init__(self) -> None:
        self.actor = self.kind.actor(self.model)

    @property
    def method(self) -> str:
        return self.kind.name

    def reset(self) -> None:
        """Forget the last episode (a history of frames, predicted chunks): the robot loop calls it per episode."""
        self.actor.reset()
        self.progress = None

    @torch.inference_mode()
    def act(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
        """The robot's step: this frame after the ones since ``reset`` (for kinds that remember), and ``progress``."""
        image, d16 = self._inputs(rgb[None], None if depth is None else depth[None])
        normalized, self.progress = self.actor.step(image, d16)
        return self.stats.denormalize(normalized.float().cpu().numpy().reshape(-1))

    @torch.inference_mode()
    def act_batch(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
        """Each frame on its own, as at an episode's first step: no memory is read or changed."""
        normalized = self.kind.act(self.model, *self._inputs(rgb, depth))
        return self.stats.denormalize(normalized.float().cpu().numpy())

    def _inputs(self, rgb: np.ndarray, depth: np.ndarray | None) -> tuple[torch.Tensor, torch.Tensor | None]:
        image = preprocess_rgb(rgb, self.preprocess).to(self.device)
        if not self.preprocess.use_depth:
            return image, None
        if depth is None:
            raise ValueError("this policy uses depth: pass the depth frame")
        return image, preprocess_depth(depth).to(self.device)

    def gripper_closed(self, action: np.ndarray) -> bool:
        """The binarized gripper command (open vs. close hard), at the per-task threshold."""
        return bool(action[6] < self.gripper_threshold)

    def provenance(self) -> dict:
        """What computes the actions: the backend, its arithmetic, its measured error against fp32 (None for
        fp32 itself, or a reduced precision never measured) and the checkpoint's SHA-256."""
        return {"backend": self.backend, "precision": PRECISION[self.backend],
                "precision_report": self.precision_report, "checkpoint_sha256": self.checkpoint_sha256}  # fmt: skip


class OnnxModel:
    """A BC network exported to ONNX and run by ONNX Runtime; called like the torch module it replaces:
    ``(image (B, 3, S, S)[, depth16 (B, 16)]) -> normalized actions (B, 7)`` as tensors."""

    def __init__(self, onnx_path: str | os.PathLike, threads: int = ONNX_THREADS) -> None:
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
        self.path = Path(onnx_path)
        self.session = ort.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        self.inputs = [i.name for i in self.session.get_inputs()]

    def __call__(self, *tensors: torch.Tensor | None) -> torch.Tensor:
        given = [t for t in tensors if t is not None]  # an RGB-only graph has no depth input
        feed = {name: t.detach().cpu().float().contiguous().numpy() for name, t in zip(self.inputs, given, strict=True)}
        return torch.from_numpy(self.session.run(None, feed)[0])


class Bf16Model:
    """A kind's exported network run in bfloat16 by torch (``nets.bf16.Bf16Graphs``). Called like the module it
    replaces; returns float32 normalized actions. Its actions differ from fp32: ``policy-quantize --precision
    bf16`` measures by how much on a checkpoint's validation split. The robot's input shape (batch 1) is traced
    up front."""

    def __init__(self, module: torch.nn.Module, image_size: int, use_depth: bool) -> None:
        self.graphs = Bf16Graphs(module)
        self(torch.zeros(1, 3, image_size, image_size), torch.zeros(1, DEPTH_FEATURES) if use_depth else None)

    def __call__(self, image: torch.Tensor, depth16: torch.Tensor | None = None) -> torch.Tensor:
        return self.graphs(image) if depth16 is None else self.graphs(image, depth16)


def export_onnx(model: torch.nn.Module, image_size: int, use_depth: bool, out: str | os.PathLike) -> Path:
    """Export a BC network (batch dimension dynamic) to ``out``, atomically (a temporary file renamed into place)."""
    out = Path(out)
    args = (torch.zeros(1, 3, image_size, image_size),) + ((torch.zeros(1, DEPTH_FEATURES),) if use_depth else ())
    names = ["image", "depth16"][: len(args)]
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    os.close(fd)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation and tracer notes
            torch.onnx.export(
                model.cpu().eval(),
                args,
                tmp,
                input_names=names,
                output_names=["action"],
                dynamic_axes={n: {0: "batch"} for n in [*names, "action"]},
                opset_version=ONNX_OPSET,
                dynamo=False,
            )  # dynamo=False: the dynamo exporter needs onnxscript, not installed
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


def checkpoint_sha256(checkpoint_path: str | os.PathLike) -> str:
    """The SHA-256 of the checkpoint file, in hex."""
    digest = hashlib.sha256()
    with open(checkpoint_path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def onnx_cache_path(checkpoint_path: str | os.PathLike, sha256: str | None = None) -> Path:
    """``<checkpoint>.<first 16 hex of its SHA-256>.onnx`` beside it: a changed checkpoint gets a new export.
    ``sha256``: the file's digest when the caller has it already."""
    path = Path(checkpoint_path)
    sha256 = sha256 or checkpoint_sha256(path)
    return path.with_name(f"{path.name}.{sha256[:16]}.onnx")


def _onnx_model(path: Path, model: torch.nn.Module, pre: PreprocessConfig, sha256: str) -> OnnxModel:
    target = onnx_cache_path(path, sha256)
    if not target.is_file():
        try:
            export_onnx(model, pre.image_size, pre.use_depth, target)
        except PermissionError:  # a read-only checkpoint folder: cache in the temporary folder instead
            cache = Path(tempfile.gettempdir()) / "dobbe-onnx-cache"
            cache.mkdir(exist_ok=True)
            target = cache / target.name
            if not target.is_file():
                export_onnx(model, pre.image_size, pre.use_depth, target)
    return OnnxModel(target)


def _report_of(stem: Path, tag: str) -> Path:
    return stem.with_name(f"{stem.name}.{tag}.json")


def report_path(checkpoint_path: str | os.PathLike, tag: str, sha256: str | None = None) -> Path:
    """``<checkpoint>.<hash>.<tag>.json``: the error report ``policy-quantize --precision TAG`` writes."""
    return _report_of(onnx_cache_path(checkpoint_path, sha256).with_suffix(""), tag)


def int8_paths(checkpoint_path: str | os.PathLike, sha256: str | None = None) -> tuple[Path, Path]:
    """(``<checkpoint>.<hash>.int8.onnx``, its error report ``.int8.json``), as ``policy-quantize`` writes them."""
    report = report_path(checkpoint_path, "int8", sha256)
    return report.with_suffix(".onnx"), report


def precision_reports(checkpoint_path: str | os.PathLike, sha256: str | None = None) -> dict[str, dict]:
    """The measured errors of this checkpoint content, by reduced-precision tag, for those ``policy-quantize``
    measured (``int8``: only while its graph exists too); the checkpoint is hashed once for all of them."""
    import json

    stem = onnx_cache_path(checkpoint_path, sha256).with_suffix("")
    reports = {}
    for tag in REDUCED_PRECISION.values():
        report = _report_of(stem, tag)
        if report.is_file() and (tag != "int8" or report.with_suffix(".onnx").is_file()):
            reports[tag] = json.loads(report.read_text())
    return reports


def precision_report(checkpoint_path: str | os.PathLike, tag: str) -> dict | None:
    """The measured error of this checkpoint content at one reduced precision, or None when never measured."""
    return precision_reports(checkpoint_path).get(tag)


def _onnx_installed() -> bool:
    import importlib.util

    return all(importlib.util.find_spec(m) is not None for m in ("onnx", "onnxruntime"))


def kind_of(payload: dict) -> PolicyKind:
    """The checkpoint's kind with its settings (``config["method"]``); older checkpoints name the kind only."""
    method = payload["config"].get("method")
    return kind_for(method if isinstance(method, dict) else payload["method"])


def _usable_here(backend: str) -> bool:
    return bf16_supported() if backend == "torch-bf16" else _onnx_installed()


def _fastest_backend(path: str | os.PathLike, exportable: bool, cpu: bool, sha256: str) -> str:
    """Of the reduced-precision backends whose report (``policy-quantize``) measured them within ``PRECISION_BOUND``
    and ``GRIPPER_AGREEMENT_BOUND`` and faster than fp32 ONNX, the fastest (ResNet34 RGB-D 224 on AMX cores: bf16
    about 2x, bench/bench_infer.py); else fp32 ONNX (about 2x eager torch); else torch."""
    if not (exportable and cpu):
        return "torch"
    timed, reports = [], precision_reports(path, sha256)
    for backend, tag in REDUCED_PRECISION.items():
        report = reports.get(tag)
        if report is None or not within_bound(report) or not _usable_here(backend):
            continue
        ms = report.get(f"{tag}_ms", float("inf"))
        if ms < report.get("fp32_ms", 0.0):
            timed.append((ms, backend))
    if timed:
        return min(timed)[1]
    return "onnx" if _onnx_installed() else "torch"


def within_bound(report: dict | None) -> bool:
    """Whether a ``policy-quantize`` report meets ``PRECISION_BOUND`` and ``GRIPPER_AGREEMENT_BOUND`` (checked now,
    whatever bound it was written with; a report without a gripper agreement does not)."""
    if report is None:
        return False
    return (max(report["max_normalized"].values()) <= PRECISION_BOUND["max_normalized"]
            and max(report["mean_normalized"].values()) <= PRECISION_BOUND["mean_normalized"]
            and report.get("gripper_command_agreement", 0.0) >= GRIPPER_AGREEMENT_BOUND)  # fmt: skip


def load(path: str | os.PathLike, device: str | torch.device = "cpu", backend: str = "torch") -> Policy:
    """A ``Policy`` from a checkpoint of ours or an original Dobb-E one (``checkpoint.read`` tells them apart).

    ``backend="onnx"`` runs the kind's exported graph with ONNX Runtime on the CPU, ``"onnx-int8"`` its int8
    graph from ``policy-quantize``, ``"torch-bf16"`` the graph in bfloat16 (``Bf16Model``); ``backend="auto"``
    picks the fastest of those that applies (an exported graph, the CPU; a reduced precision only when
    ``policy-quantize`` measured its error within ``PRECISION_BOUND``, its gripper commands within
    ``GRIPPER_AGREEMENT_BOUND`` and it faster than fp32 ONNX). ``Policy.provenance()`` says which it took."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
    sha256 = checkpoint_sha256(path)
    payload = checkpoint.read(path, map_location=device)
    kind = kind_of(payload)
    model = kind.restore(payload["config"]["model"], payload, str(path)).to(device).eval()
    exported = kind.export_module(model)
    if backend == "auto":
        backend = _fastest_backend(path, exported is not None, torch.device(device).type == "cpu", sha256)
    pre = PreprocessConfig.from_dict(payload["preprocess"])
    if backend != "torch" and exported is None:
        raise ValueError(f"{path}: the {backend} backend needs an exported graph; policy kind {kind.name!r} has none")
    if backend == "onnx":
        model, device = _onnx_model(Path(path), exported, pre, sha256), "cpu"
    elif backend == "onnx-int8":
        graph, report = int8_paths(path, sha256)
        if not (graph.is_file() and report.is_file()):
            raise ValueError(f"{path}: no int8 graph for this checkpoint: run `policy-quantize {path}` first")
        model, device = OnnxModel(graph), "cpu"
    elif backend == "torch-bf16":
        model, device = Bf16Model(exported, pre.image_size, pre.use_depth), "cpu"
    return Policy(
        kind=kind,
        model=model,
        stats=ActionStats.from_dict(payload["stats"]),
        preprocess=pre,
        gripper_threshold=float(payload["gripper_threshold"]),
        axis_change=payload["axis_change"],
        config=payload["config"],
        device=torch.device(device),
        backend=backend,
        checkpoint_sha256=sha256,
        precision_report=_measured(path, backend, sha256),
        done_threshold=None if payload.get("done_threshold") is None else float(payload["done_threshold"]),
    )


def _measured(path: str | os.PathLike, backend: str, sha256: str) -> dict | None:
    """``policy-quantize``'s report of a reduced-precision backend; None for fp32 or when never measured."""
    tag = REDUCED_PRECISION.get(backend)
    return None if tag is None else precision_reports(path, sha256).get(tag)
