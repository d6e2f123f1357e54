"""VINN baseline: k nearest neighbours in encoder space, softmax(-distance)-weighted mean of their actions."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import torch
from torch import nn

from stick_data.contract import ACTION_DIM

from ...normalize import ActionNormalized

__all__ = ["VINN"]


class VINN(ActionNormalized):
    """Non-parametric policy over a bank of (embedding, normalized action) pairs.

    The bank lives in buffers so ``state_dict()`` saves it with the encoder and the action statistics; loading
    resizes the bank to whatever the checkpoint holds.
    """

    _BANK = ("bank_embeddings", "bank_actions")

    def __init__(self, encoder: nn.Module, k: int = 5) -> None:
        super().__init__()
        if k < 1:
            raise ValueError(f"k must be >= 1, got {k}")
        self.encoder = encoder
        self.k = k
        self.register_buffer("bank_embeddings", torch.zeros(0, int(encoder.out_dim)))
        self.register_buffer("bank_actions", torch.zeros(0, ACTION_DIM))

    @torch.no_grad()
    def embed(self, image: torch.Tensor) -> torch.Tensor:
        """Encoder features in eval mode (BatchNorm running statistics), whatever mode the module is in."""
        was_training = self.encoder.training
        self.encoder.eval()
        try:
            return self.encoder(image).float()
        finally:
            self.encoder.train(was_training)

    @torch.no_grad()
    def fit(self, data: torch.Tensor | Iterable[Any], actions: torch.Tensor | None = None) -> VINN:
        """Store the bank from (N, D) embeddings + (N, 7) normalized actions, or from a DataLoader.

        A loader's batches are mappings with ``"image"`` and ``"action"`` or sequences ``(image, ..., action)``.
        """
        if isinstance(data, torch.Tensor):
            if actions is None:
                raise ValueError("fit(embeddings, actions): actions are required with precomputed embeddings")
            emb, act = data.float(), actions.float()
        else:
            embs, acts = [], []
            device = self.bank_embeddings.device
            for batch in data:
                image, action = (
                    (batch["image"], batch["action"]) if isinstance(batch, Mapping) else (batch[0], batch[-1])
                )
                embs.append(self.embed(image.to(device)))
                acts.append(action.float())
            if not embs:
                raise ValueError("fit: the loader yielded no batches")
            emb, act = torch.cat(embs), torch.cat(acts)
        if emb.ndim != 2 or emb.shape[1] != self.bank_embeddings.shape[1] or act.shape != (emb.shape[0], ACTION_DIM):
            raise ValueError(f"bank shapes: embeddings {tuple(emb.shape)}, actions {tuple(act.shape)}")
        self.bank_embeddings = emb.to(self.bank_embeddings.device).contiguous()
        self.bank_actions = act.to(self.bank_actions.device).contiguous()
        return self

    @torch.no_grad()
    def predict(self, embedding: torch.Tensor) -> torch.Tensor:
        """(B, D) embeddings -> (B, 7) normalized actions; ties break by bank order (stable sort)."""
        n = self.bank_embeddings.shape[0]
        if n == 0:
            raise RuntimeError("VINN bank is empty: call fit() or load a checkpoint first")
        # Exact pairwise distances (the matmul shortcut loses precision and could reorder near-ties).
        dist = torch.cdist(embedding.float(), self.bank_embeddings, compute_mode="donot_use_mm_for_euclid_dist")
        k = min(self.k, n)
        idx = torch.sort(dist, dim=1, stable=True).indices[:, :k]
        weights = torch.softmax(-dist.gather(1, idx), dim=1)
        return (weights.unsqueeze(-1) * self.bank_actions[idx]).sum(dim=1)

    def forward(self, image: torch.Tensor, depth16: torch.Tensor | None = None) -> torch.Tensor:
        """Same call as ``BCPolicy``; VINN uses images only, so ``depth16`` is ignored."""
        return self.predict(self.embed(image))

    def _load_from_state_dict(self, state_dict: Mapping[str, Any], prefix: str, *args: Any, **kwargs: Any) -> None:
        for name in self._BANK:
            incoming = state_dict.get(prefix + name)
            if isinstance(incoming, torch.Tensor):
                current = getattr(self, name)
                setattr(self, name, torch.empty(incoming.shape, dtype=current.dtype, device=current.device))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)
