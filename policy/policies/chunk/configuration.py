"""The chunked, temporal policy's settings (the ``method=chunk`` option of ``policy-train``,
``method.history=3 method.chunk=4``)."""

from __future__ import annotations

from dataclasses import dataclass

EXECUTIONS = ("temporal", "receding")


@dataclass
class ChunkConfig:
    name: str = "chunk"
    history: int = 2  # frames fed per step, one robot step (data.k frames) apart, the newest last; 1: this one only
    chunk: int = 4  # actions predicted per step: this step's and the next chunk - 1
    # how the overlapping chunks become one action per step: "temporal" ensembling (ACT) or "receding" horizon
    execution: str = "temporal"
    # temporal: prediction i (0 the oldest still covering this step) weighs exp(-ensemble_decay * i), ACT's rule
    ensemble_decay: float = 0.1
    execute_steps: int = 1  # receding: actions taken from one chunk before the next is predicted
    # the history's older frames go through the encoder without gradient: the encoder learns from the newest
    # frame, and training costs about 1 + (history - 1) / 3 times behaviour cloning's instead of history times
    history_grad: bool = False
    token_dim: int = 256  # each frame's features (image and depth) projected to this width before the head
    done_frames: int = 16  # the last frames of every demonstration are the positives of the done head
    done_weight: float = 0.5  # of the done head's loss beside the actions'

    def __post_init__(self) -> None:
        if self.history < 1 or self.chunk < 1 or self.execute_steps < 1 or self.token_dim < 1:
            raise ValueError(f"method.history, chunk, execute_steps and token_dim must be >= 1: {self}")
        if self.execution not in EXECUTIONS:
            raise ValueError(f"method.execution must be one of {EXECUTIONS}, got {self.execution!r}")
        if self.execution == "receding" and self.execute_steps > self.chunk:
            raise ValueError(f"method.execute_steps={self.execute_steps} exceeds method.chunk={self.chunk}")
        if self.ensemble_decay < 0 or self.done_frames < 1 or self.done_weight < 0:
            raise ValueError(f"method.ensemble_decay and done_weight must be >= 0, done_frames >= 1: {self}")
