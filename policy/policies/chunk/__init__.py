"""The chunked, temporal policy: ``configuration`` (its settings), ``modeling`` (the network), ``data`` (its
training samples), ``execution`` (its memory on the robot: temporal ensembling or receding horizon) and ``kind``
(the registered ``PolicyKind``)."""

from .configuration import ChunkConfig
from .execution import ChunkActor
from .kind import Chunk
from .modeling import ChunkPolicy

__all__ = ["Chunk", "ChunkActor", "ChunkConfig", "ChunkPolicy"]
