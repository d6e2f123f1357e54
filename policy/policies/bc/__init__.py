"""Behaviour cloning (Dobb-E's policy): ``configuration`` (its settings), ``modeling`` (the network), ``kind``
(the registered ``PolicyKind``)."""

from .configuration import BCConfig
from .kind import BehaviourCloning
from .modeling import BCPolicy

__all__ = ["BCConfig", "BCPolicy", "BehaviourCloning"]
