"""The registry of policy kinds: each kind (``bc``, ``vinn``, ...) is one class registered under its name.

A kind owns everything that differs between kinds: its config dataclass (a Hydra ConfigStore option of the
``method`` group, chosen with ``method=NAME``), the network it builds, how that network acts on a
preprocessed observation, how it is fitted (``fit``: the loss and the loop it needs), what its checkpoint
stores and whether it has an exportable graph for the ONNX backends. Training, evaluation, ``policy.load``
and the robot server look a kind up in ``policy.policies`` (this registry with every kind imported) and call
it; nothing else compares kind names.

A new kind is one folder ``policy/policies/NAME/`` beside ``bc/``: ``configuration.py`` (its Config dataclass),
``modeling.py`` (its network) and ``kind.py`` (a ``PolicyKind`` subclass decorated with ``@register``), imported
by ``policy/policies/__init__.py``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import torch
from torch import nn

if TYPE_CHECKING:
    from .context import TrainContext

__all__ = ["KINDS", "PolicyKind", "get", "kind_for", "register"]

KINDS: dict[str, type[PolicyKind]] = {}


class PolicyKind:
    """Base class; subclasses set ``name`` and ``Config`` (a dataclass whose first field is ``name``)."""

    name: ClassVar[str]
    Config: ClassVar[type]

    def __init__(self, config: Any | None = None) -> None:
        self.config = config if config is not None else self.Config()

    # ------------------------------------------------------------ network

    def build(self, model_cfg: Mapping[str, Any]) -> nn.Module:
        """The untrained network for the shared ``model`` config section (encoder, use_depth, ...)."""
        raise NotImplementedError

    def uses_depth(self, model_cfg: Mapping[str, Any]) -> bool:
        """Whether the network reads the depth features (decides what the dataset and the robot feed)."""
        return bool(model_cfg.get("use_depth", False))

    def act(self, model: nn.Module, image: torch.Tensor, depth16: torch.Tensor | None) -> torch.Tensor:
        """Preprocessed (B, 3, S, S) image [+ (B, 16) depth features] -> (B, 7) normalized actions."""
        raise NotImplementedError

    def export_module(self, model: nn.Module) -> nn.Module | None:
        """A module with a traceable ``forward(image[, depth16])`` for the ONNX backends, or None."""
        return None

    def actor(self, model: Any) -> Actor:
        """What acts step by step on the robot, with whatever memory the kind keeps (reset per episode);
        ``model`` is the network or the backend that replaces it. Kinds without memory act on each frame alone."""
        return Stateless(self, model)

    # ------------------------------------------------------------ training and checkpoint

    def fit(self, ctx: TrainContext) -> dict:
        """Train (or fit) ``ctx.model`` on ``ctx.train_ds``, write checkpoints through ``ctx.save``; a summary."""
        raise NotImplementedError

    def payload(self, model: nn.Module) -> dict:
        """What this kind stores in a checkpoint besides the shared fields."""
        return {"model": model.state_dict()}

    def restore(self, model_cfg: Mapping[str, Any], payload: Mapping[str, Any], source: str) -> nn.Module:
        """The network from a checkpoint payload written by ``payload``; ValueError naming ``source``."""
        model = self.build(model_cfg)
        try:
            model.load_state_dict(payload["model"])
        except RuntimeError as e:
            raise ValueError(f"{source}: weights do not fit the configured {self.name} model ({e})") from None
        return model

    def config_dict(self) -> dict:
        return dataclasses.asdict(self.config)


class Actor(Protocol):
    """``step(image (1, 3, S, S), depth16 (1, 16) | None) -> (normalized action (7,), done probability | None)``;
    ``reset()`` at the start of every episode."""

    def reset(self) -> None: ...

    def step(self, image: torch.Tensor, depth16: torch.Tensor | None) -> tuple[torch.Tensor, float | None]: ...


class Stateless:
    """The actor of a kind without memory or done head: ``kind.act`` on each frame."""

    def __init__(self, kind: PolicyKind, model: Any) -> None:
        self.kind, self.model = kind, model

    def reset(self) -> None:
        pass

    def step(self, image: torch.Tensor, depth16: torch.Tensor | None) -> tuple[torch.Tensor, float | None]:
        return self.kind.act(self.model, image, depth16)[0], None


def register(cls: type[PolicyKind]) -> type[PolicyKind]:
    """Class decorator: add a kind to ``KINDS`` under ``cls.name``."""
    if cls.name in KINDS and KINDS[cls.name] is not cls:
        raise ValueError(f"policy kind {cls.name!r} is registered twice ({KINDS[cls.name].__name__}, {cls.__name__})")
    if not dataclasses.is_dataclass(cls.Config) or dataclasses.fields(cls.Config)[0].name != "name":
        raise TypeError(f"{cls.__name__}.Config must be a dataclass whose first field is 'name'")
    KINDS[cls.name] = cls
    return cls


def get(name: str) -> type[PolicyKind]:
    try:
        return KINDS[name]
    except KeyError:
        raise ValueError(f"unknown policy kind {name!r}; registered: {sorted(KINDS)}") from None


def kind_for(method: str | Mapping[str, Any] | None) -> PolicyKind:
    """The kind a config's ``method`` entry selects: ``{"name": "vinn", "k": 5}`` (or a bare name)."""
    if method is None:
        raise ValueError(f"no policy kind given; registered: {sorted(KINDS)}")
    if isinstance(method, str):
        return get(method)()
    cls = get(str(method["name"]))
    known = {f.name for f in dataclasses.fields(cls.Config)}
    unknown = sorted(set(method) - known)
    if unknown:
        raise ValueError(f"policy kind {cls.name!r} has no setting(s) {unknown}; it has {sorted(known)}")
    return cls(cls.Config(**dict(method)))
