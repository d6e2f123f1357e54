"""The chunked, temporal network: each frame's encoder features (and tiled depth medians, as behaviour cloning
feeds them) are projected to a token; the last ``history`` tokens, oldest first, go through an MLP that predicts
the next ``chunk`` normalized actions and a "done" logit.

Split in two so the robot encodes each camera frame once: ``token`` (one frame) and ``head`` (a history of tokens).
"""

from __future__ import annotations

import torch
from torch import nn

from stick_data.contract import ACTION_DIM, DEPTH_FEATURES

from ...normalize import ActionNormalized

__all__ = ["ChunkPolicy"]


class ChunkPolicy(ActionNormalized):
    def __init__(self, encoder: nn.Module, history: int, chunk: int, use_depth: bool = True, token_dim: int = 256,
                 history_grad: bool = False) -> None:  # fmt: skip
        super().__init__()
        feat = int(encoder.out_dim)
        if use_depth and feat % DEPTH_FEATURES:
            raise ValueError(f"encoder width {feat} is not a multiple of depth_features={DEPTH_FEATURES}")
        self.encoder, self.use_depth = encoder, use_depth
        self.history, self.chunk, self.history_grad = history, chunk, history_grad
        self.project = nn.Sequential(nn.Linear(2 * feat if use_depth else feat, token_dim), nn.ReLU(inplace=True))
        self.trunk = nn.Sequential(nn.Linear(history * token_dim, 512), nn.ReLU(inplace=True))
        self.actions = nn.Linear(512, chunk * ACTION_DIM)
        self.done = nn.Linear(512, 1)

    def token(self, image: torch.Tensor, depth16: torch.Tensor | None = None) -> torch.Tensor:
        """(N, 3, S, S) normalized frames [+ (N, 16) depth medians] -> (N, token_dim)."""
        x = self.encoder(image)
        if self.use_depth:
            if depth16 is None or depth16.shape != (x.shape[0], DEPTH_FEATURES):
                shape = None if depth16 is None else tuple(depth16.shape)
                raise ValueError(
                    f"this policy uses depth: pass depth16 (N={x.shape[0]}, {DEPTH_FEATURES}), got {shape}"
                )
            x = torch.cat([x, depth16.to(x.dtype).repeat(1, x.shape[1] // DEPTH_FEATURES)], dim=1)
        return self.project(x)

    def head(self, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, history, token_dim), oldest first -> ((B, chunk, 7) normalized actions, (B,) done logits)."""
        if tokens.shape[1] != self.history:
            raise ValueError(f"expected a history of {self.history} tokens, got {tokens.shape[1]}")
        h = self.trunk(tokens.flatten(1))
        return self.actions(h).view(-1, self.chunk, ACTION_DIM), self.done(h)[:, 0]

    def forward(self, images: torch.Tensor, depth16: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, history, 3, S, S) [+ (B, history, 16)] -> ``head``'s outputs. Without ``history_grad`` only the
        newest frame's token carries gradient to the encoder."""
        b, h = images.shape[:2]
        d = None if depth16 is None else depth16.reshape(b * h, -1)
        if self.history_grad or h == 1 or not torch.is_grad_enabled():
            tokens = self.token(images.flatten(0, 1), d).view(b, h, -1)
        else:
            with torch.no_grad():
                older = self.token(
                    images[:, :-1].flatten(0, 1), None if d is None else d.view(b, h, -1)[:, :-1].flatten(0, 1)
                )
            newest = self.token(images[:, -1], None if d is None else d.view(b, h, -1)[:, -1])
            tokens = torch.cat([older.view(b, h - 1, -1), newest[:, None]], dim=1)
        return self.head(tokens)
