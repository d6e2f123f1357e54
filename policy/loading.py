"""Load HPR encoder weights and original Dobb-E policy checkpoints, reporting every key that did not fit.

The published HPR file is ``{"model": {"model.conv1.weight", ...}}`` (torchvision ResNet keys behind a
``model.`` or ``encoder.`` prefix, no ``fc``); variants carry ``module.`` (DataParallel) or ``_orig_mod.``
(torch.compile) prefixes, are bare state dicts, or keep the ImageNet ``fc``. Keys are matched after stripping
those prefixes from both sides, so one loader serves ``ResNetEncoder``, a bare ResNet and our own exports.
"""

from __future__ import annotations

import pickle
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from os import PathLike
from typing import Any

import torch
from torch import nn

from nets.resnet import RESNET_LAYERS, ResNetEncoder

from .policies.bc.modeling import BCPolicy

__all__ = ["LoadReport", "dobbe_payload", "is_dobbe_checkpoint", "load_dobbe_policy", "load_encoder_weights",
           "read_checkpoint"]  # fmt: skip

_PREFIXES = ("module.", "_orig_mod.", "encoder.", "model.")
DOBBE_GRIPPER_THRESHOLD = 0.5  # the original file records none: half open, our default
DOBBE_K = 8  # frames per action the original trained on (formats.md section 3)
_SHOWN = 8  # key names listed per category in messages; the report fields hold all of them

Source = str | PathLike[str] | Mapping[str, Any]


@dataclass
class LoadReport:
    """What ``load_encoder_weights`` did, by key name (encoder names for loaded/missing, file names otherwise)."""

    source: str
    loaded: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    unexpected: list[str] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)  # classifier ``fc.*`` the feature encoder does not have
    prefixes: list[str] = field(default_factory=list)  # prefixes stripped from the file's keys

    @property
    def ok(self) -> bool:
        return not self.missing and not self.unexpected

    def __str__(self) -> str:
        def names(keys: list[str]) -> str:
            more = f", ... (+{len(keys) - _SHOWN})" if len(keys) > _SHOWN else ""
            return ", ".join(keys[:_SHOWN]) + more if keys else "none"

        total = len(self.loaded) + len(self.missing)
        stripped = ", ".join(repr(p) for p in self.prefixes) or "none"
        return (
            f"Loaded {len(self.loaded)}/{total} encoder tensors from {self.source} (prefixes stripped: {stripped}). "
            f"Missing ({len(self.missing)}): {names(self.missing)}. "
            f"Unexpected ({len(self.unexpected)}): {names(self.unexpected)}. "
            f"Ignored classifier keys ({len(self.ignored)}): {names(self.ignored)}."
        )


def read_checkpoint(path: str | PathLike[str], trust: bool = False) -> Any:
    """``torch.load`` on CPU, refusing pickled Python objects unless ``trust=True``.

    Original Dobb-E policy checkpoints load without ``trust``: the original saves its ``cfg`` through
    ``OmegaConf.to_container`` (a plain dict) beside state dicts, all tensors and plain types. A file that
    pickles objects (an OmegaConf ``DictConfig``, a loss module) is refused with the class it names; unpickling
    arbitrary objects can run arbitrary code, so ``trust=True`` is for files from a source you trust.
    """
    try:
        return torch.load(path, map_location="cpu", weights_only=not trust)
    except pickle.UnpicklingError as e:
        refused = re.search(r"Unsupported global: GLOBAL (\S+)", str(e))
        if refused:
            raise ValueError(
                f"{path}: pickles Python objects ({refused[1]}) that weights_only loading refuses; "
                "pass trust=True if you trust where this file came from"
            ) from e
        detail = re.search(r"WeightsUnpickler error:\s*(.+?)\s*$", str(e), re.MULTILINE)
        raise ValueError(f"{path}: not a readable torch checkpoint ({detail[1] if detail else e})") from e
    except (RuntimeError, EOFError) as e:
        raise ValueError(f"{path}: not a readable torch checkpoint ({str(e) or type(e).__name__})") from e


def _state_dict_of(obj: Any, source: str) -> Mapping[str, Any]:
    if isinstance(obj, Mapping):
        for key in ("model", "state_dict"):
            if isinstance(obj.get(key), Mapping):
                return obj[key]
        return obj
    if isinstance(obj, nn.Module):
        return obj.state_dict()
    raise ValueError(f"{source}: expected a state dict or a checkpoint dict, got {type(obj).__name__}")


def _strip(key: str, prefixes: tuple[str, ...] = _PREFIXES) -> tuple[str, str]:
    """(key without leading wrapper prefixes, the prefix removed)."""
    start = 0
    while True:
        p = next((p for p in prefixes if key.startswith(p, start)), None)
        if p is None:
            return key[start:], key[:start]
        start += len(p)


def load_encoder_weights(encoder: nn.Module, path_or_state_dict: Source, trust: bool = False,
                         source: str | None = None) -> LoadReport:  # fmt: skip
    """Copy matching tensors into ``encoder`` and report missing / unexpected / ignored keys by name.

    Raises ValueError (naming the source) when no key matches, when a matched key has the wrong shape, or when
    two file keys map to the same encoder key. Missing keys are reported, not fatal: callers decide. ``source``
    names an already loaded file in the report.
    """
    if isinstance(path_or_state_dict, Mapping):
        source, obj = source or "<state dict>", path_or_state_dict
    else:
        source, obj = str(path_or_state_dict), read_checkpoint(path_or_state_dict, trust)
    src = _state_dict_of(obj, source)

    target = encoder.state_dict()
    by_canonical = {_strip(k)[0]: k for k in target}
    has_fc = any(c.startswith("fc.") for c in by_canonical)
    report = LoadReport(source)
    mapped: dict[str, torch.Tensor] = {}
    origin: dict[str, str] = {}
    mismatched: list[str] = []
    for key, value in src.items():
        canonical, prefix = _strip(key)
        tkey = by_canonical.get(canonical)
        if tkey is None or not isinstance(value, torch.Tensor):
            (report.ignored if canonical.startswith("fc.") and not has_fc else report.unexpected).append(key)
            continue
        if tkey in mapped:
            raise ValueError(f"{source}: keys {origin[tkey]!r} and {key!r} both map to encoder key {tkey!r}")
        if value.shape != target[tkey].shape:
            mismatched.append(f"{key} {tuple(value.shape)} vs {tkey} {tuple(target[tkey].shape)}")
            continue
        mapped[tkey], origin[tkey] = value, key
        if prefix and prefix not in report.prefixes:
            report.prefixes.append(prefix)
    if mismatched:
        shown = "; ".join(mismatched[:_SHOWN])
        raise ValueError(
            f"{source}: {len(mismatched)} tensors have the wrong shape for {type(encoder).__name__}: {shown}"
        )
    if not mapped:
        raise ValueError(
            f"{source}: no key matches {type(encoder).__name__}; file keys look like {list(src)[:3]}, "
            f"the encoder expects {list(target)[:3]}"
        )
    encoder.load_state_dict(mapped, strict=False)
    report.loaded = [k for k in target if k in mapped]
    report.missing = [k for k in target if k not in mapped]
    return report


def _resnet_arch(keys: list[str], source: str) -> str:
    blocks = [0, 0, 0, 0]
    for key in keys:
        m = re.match(r"encoder\.model\.layer([1-4])\.(\d+)\.", key)
        if m:
            layer, block = int(m[1]) - 1, int(m[2])
            blocks[layer] = max(blocks[layer], block + 1)
    for arch, layers in RESNET_LAYERS.items():
        if tuple(blocks) == layers:
            return arch
    raise ValueError(f"{source}: encoder blocks per layer {blocks} match none of {dict(RESNET_LAYERS)}")


def is_dobbe_checkpoint(obj: Any) -> bool:
    """The original's file layout: ``{"cfg", "epoch", "model", "optimizer", "scheduler", "loss_fn"}``."""
    return isinstance(obj, Mapping) and "format" not in obj and isinstance(obj.get("model"), Mapping) and "cfg" in obj


def _dobbe_use_depth(cfg: Any, source: str) -> bool:
    """The original's own ``cfg["use_depth"]``: its ``fc1`` is 1024 wide either way, so the weights cannot tell."""
    value = cfg.get("use_depth") if isinstance(cfg, Mapping) else None
    if not isinstance(value, bool):
        raise ValueError(f"{source}: the checkpoint's cfg has no boolean use_depth ({value!r}), and an original "
                         "Dobb-E policy's weights look the same with and without depth: pass use_depth=True/False")  # fmt: skip
    return value


def load_dobbe_policy(path: str | PathLike[str], trust: bool = False, use_depth: bool | None = None) -> BCPolicy:
    """An original Dobb-E policy checkpoint (``{"cfg", "epoch", "model", ...}``) as a ``BCPolicy`` in eval mode.

    ResNet18/34 is inferred from the encoder's block counts; depth use is the checkpoint's ``cfg["use_depth"]``
    (``use_depth`` overrides it; neither: ValueError, never a guess). Without depth the policy feeds ``fc1``
    ``cat([features, features])`` as the original does. The original's file loads with ``weights_only``
    (``trust=False``); see ``read_checkpoint``. Loading is strict: any missing or unexpected key raises ValueError.
    """
    policy, _ = _dobbe_policy(read_checkpoint(path, trust), str(path), use_depth)
    return policy


def _dobbe_policy(obj: Any, source: str, use_depth: bool | None) -> tuple[BCPolicy, str]:
    raw = _state_dict_of(obj, source)
    sd = {_strip(k, ("module.", "_orig_mod."))[0]: v for k, v in raw.items()}
    if "encoder.model.conv1.weight" not in sd or "fc1.weight" not in sd:
        raise ValueError(f"{source}: not a Dobb-E policy state dict (keys look like {list(sd)[:3]})")
    if use_depth is None:
        use_depth = _dobbe_use_depth(obj.get("cfg") if isinstance(obj, Mapping) else None, source)
    arch = _resnet_arch(list(sd), source)
    encoder = ResNetEncoder(arch)
    width = sd["fc1.weight"].shape[1]
    if width != 2 * encoder.out_dim:
        raise ValueError(
            f"{source}: fc1 takes {width} inputs; the original Dobb-E policy's takes {2 * encoder.out_dim}"
        )
    policy = BCPolicy(encoder, use_depth=use_depth, duplicate_features=not use_depth)
    try:
        policy.load_state_dict(sd, strict=True)
    except RuntimeError as e:
        detail = " ".join(str(e).split())  # torch's message spans lines; errors here are one line
        raise ValueError(f"{source}: does not match the Dobb-E policy layout: {detail}") from e
    return policy.eval(), arch


def dobbe_payload(obj: Mapping[str, Any], source: str) -> dict:
    """An original Dobb-E checkpoint as a ``policy.checkpoint`` payload: BC, the original robot's preprocessing
    (``dobbe_original``: cubic squash to 256, centre crop 224), the portrait axis change its robot used, and
    its action statistics from the ``act_mean``/``act_std`` buffers."""
    from .preprocess import DOBBE_ORIGINAL, PreprocessConfig

    policy, arch = _dobbe_policy(obj, source, None)
    model_cfg = {"encoder": arch, "use_depth": policy.use_depth, "duplicate_features": policy.duplicate_features}
    return {
        "method": "bc",
        "model": policy.state_dict(),
        "stats": {"mean": policy.act_mean.tolist(), "std": policy.act_std.tolist()},
        "preprocess": PreprocessConfig(image_size=224, use_depth=policy.use_depth, mode=DOBBE_ORIGINAL).to_dict(),
        "config": {
            "method": {"name": "bc"},
            "model": model_cfg,
            "dobbe_cfg": dict(obj["cfg"]),
            "data": {"root": None, "k": DOBBE_K, "val_fraction": 0.1, "seed": 0, "cache_dir": None},
        },
        "axis_change": "portrait",
        "gripper_threshold": DOBBE_GRIPPER_THRESHOLD,
        "epoch": obj.get("epoch"),
    }
