"""VINN's settings (the ``method=vinn`` option of ``policy-train``, ``method.k=3``)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class VINNConfig:
    name: str = "vinn"
    k: int = 5  # neighbours averaged, softmax(-distance)-weighted
