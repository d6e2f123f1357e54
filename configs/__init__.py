"""The YAML presets of the Hydra apps (``finetune``: policy-train, ``pretrain``: hpr-pretrain, ``robot``:
robot-server run). They ship inside the installed package, so a plain ``pip install .`` (how the robot's
computer installs it) finds them; ``config_dir`` is the one way code locates them."""

from __future__ import annotations

from pathlib import Path

STAGES = ("finetune", "pretrain", "robot")


def config_dir(stage: str) -> Path:
    """The folder of ``stage``'s YAML presets, wherever the package is installed (or checked out)."""
    path = Path(__file__).resolve().parent / stage
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no {stage!r} configs (known: {', '.join(STAGES)}); reinstall dobbe-home")
    return path
