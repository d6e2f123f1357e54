"""Behaviour cloning's settings (the ``method=bc`` option of ``policy-train``): none beyond its name yet."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class BCConfig:
    name: str = "bc"
