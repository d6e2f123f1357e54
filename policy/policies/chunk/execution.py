"""How the chunked policy acts step by step on the robot: its memory of the last frames' tokens and of the chunks
it predicted, reset at the start of every episode.

Temporal ensembling (ACT, Zhao et al. 2023): at step ``t`` every chunk predicted at steps ``t - chunk + 1 .. t``
holds a prediction for step ``t``; they are averaged with weights ``w_i = exp(-ensemble_decay * i)``, ``i = 0``
the oldest of them (ACT's convention: an older prediction weighs more, so the motion stays smooth; with a decay
of 0 it is the plain mean). The gripper value is averaged too, then thresholded by the planner as always.

Receding horizon: a chunk is predicted every ``execute_steps`` steps and its actions are taken in turn; the frames
in between still enter the history.
"""

from __future__ import annotations

from collections import deque

import torch

from .configuration import ChunkConfig
from .modeling import ChunkPolicy


def ensemble_weights(count: int, decay: float) -> torch.Tensor:
    """``count`` weights, oldest prediction first, summing to 1."""
    w = torch.exp(-decay * torch.arange(count, dtype=torch.float32))
    return w / w.sum()


class ChunkActor:
    """``step(image (1, 3, S, S), depth16 (1, 16) | None) -> (normalized action (7,), done probability)``."""

    def __init__(self, model: ChunkPolicy, config: ChunkConfig) -> None:
        self.model, self.config = model, config
        self.reset()

    def reset(self) -> None:
        self.tokens: deque[torch.Tensor] = deque(maxlen=self.config.history)
        self.chunks: deque[torch.Tensor] = deque(maxlen=self.config.chunk)  # newest last
        self.steps = 0

    @torch.inference_mode()
    def step(self, image: torch.Tensor, depth16: torch.Tensor | None) -> tuple[torch.Tensor, float]:
        token = self.model.token(image, depth16)[0]
        while len(self.tokens) < self.config.history - 1:  # the first frame fills the history, as in training
            self.tokens.append(token)
        self.tokens.append(token)
        chunk, done_logit = self.model.head(torch.stack(list(self.tokens))[None])
        done = float(torch.sigmoid(done_logit[0].float()))
        if self.config.execution == "receding":
            action = self._receding(chunk[0].float())
        else:
            action = self._temporal(chunk[0].float())
        self.steps += 1
        return action, done

    def _temporal(self, chunk: torch.Tensor) -> torch.Tensor:
        self.chunks.append(chunk)
        # the chunk predicted ``age`` steps ago holds this step's prediction at its row ``age``
        covering = [(age, c) for age, c in enumerate(reversed(self.chunks)) if age < len(c)]
        covering.reverse()  # oldest first, as the weights are
        weights = ensemble_weights(len(covering), self.config.ensemble_decay)
        return sum(w * c[age] for w, (age, c) in zip(weights, covering, strict=True))

    def _receding(self, chunk: torch.Tensor) -> torch.Tensor:
        offset = self.steps % self.config.execute_steps
        if offset == 0:
            self.chunks.clear()
            self.chunks.append(chunk)
        return self.chunks[-1][offset]
