"""VINN (k nearest neighbours in encoder space): ``configuration`` (its settings), ``modeling`` (the network and
its bank), ``kind`` (the registered ``PolicyKind``)."""

from .configuration import VINNConfig
from .kind import Vinn
from .modeling import VINN

__all__ = ["VINN", "VINNConfig", "Vinn"]
