"""The chunked, temporal policy kind (``method=chunk``): a history of frames in, the next actions and "done" out.

Trained like behaviour cloning (``TrainContext.descend``: the same encoders, preprocessing, augmentation and
checkpoint), on ``ChunkDataset`` samples, with the loss

    MSE(predicted chunk, demonstrated chunk) over the steps inside the demonstration
    + done_weight * BCE(done logit, done label)   (positives weighted up to balance the negatives)

After training, the done threshold is chosen on the validation demonstrations (the probability that maximises F1
of "done" against the done labels; 0.5 without validation data) and written into ``best.pt`` and ``last.pt``
beside what it scored there. The robot ends an episode as ``done`` when the probability reaches it.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn

from ... import checkpoint
from ...encoders import build_encoder
from ...registry import PolicyKind, register
from .configuration import ChunkConfig
from .data import ChunkDataset
from .execution import ChunkActor
from .modeling import ChunkPolicy

if TYPE_CHECKING:
    from ...context import TrainContext

DEFAULT_DONE_THRESHOLD = 0.5  # without validation demonstrations to choose it on


@register
class Chunk(PolicyKind):
    name = "chunk"
    Config = ChunkConfig

    def __init__(self, config: ChunkConfig | None = None) -> None:
        super().__init__(config)
        self.done_pos_weight = 1.0

    def build(self, model_cfg: Mapping[str, Any]) -> nn.Module:
        c = self.config
        return ChunkPolicy(build_encoder(model_cfg["encoder"]), c.history, c.chunk, bool(model_cfg["use_depth"]),
                           c.token_dim, c.history_grad)  # fmt: skip

    def _history(self, image: torch.Tensor, depth16: torch.Tensor | None):
        """A single frame per sample becomes a history of that frame (what the robot has at an episode's start)."""
        if image.ndim == 4:
            image = image[:, None].expand(-1, self.config.history, -1, -1, -1)
            depth16 = None if depth16 is None else depth16[:, None].expand(-1, self.config.history, -1)
        return image, depth16

    def act(self, model: nn.Module, image: torch.Tensor, depth16: torch.Tensor | None) -> torch.Tensor:
        """(B, [history,] 3, S, S) -> (B, 7): the first action of each chunk, every sample on its own (no memory)."""
        chunk, _ = model(*self._history(image, depth16))
        return chunk[:, 0]

    def loss(self, model: nn.Module, image: torch.Tensor, depth16: torch.Tensor | None, batch: dict) -> torch.Tensor:
        chunk, done_logit = model(image, depth16)
        mask = batch["chunk_mask"].to(chunk.dtype)[..., None]
        squared = (chunk.float() - batch["chunk"].float()) ** 2 * mask
        actions = squared.sum() / (mask.sum() * chunk.shape[-1]).clamp(min=1)
        weight = torch.tensor(self.done_pos_weight, device=done_logit.device)
        done = nn.functional.binary_cross_entropy_with_logits(
            done_logit.float(), batch["done"].float(), pos_weight=weight
        )
        return actions + self.config.done_weight * done

    def actor(self, model: nn.Module) -> ChunkActor:
        return ChunkActor(model, self.config)

    def fit(self, ctx: TrainContext) -> dict:
        c = self.config
        ctx.train_ds = ChunkDataset(ctx.train_ds, c.history, c.chunk, c.done_frames)
        if ctx.val_ds is not None:
            ctx.val_ds = ChunkDataset(ctx.val_ds, c.history, c.chunk, c.done_frames)
        labels = ctx.train_ds.done_labels()
        self.done_pos_weight = float((len(labels) - labels.sum()) / max(labels.sum(), 1.0))
        summary = ctx.descend(self)
        judged = ctx.val_ds if ctx.val_ds is not None and len(ctx.val_ds) else None
        for name in ("last.pt", "best.pt"):  # last first: ctx.model holds the last epoch's weights
            path = ctx.out / name
            payload = checkpoint.read(path, map_location=ctx.device)
            ctx.model.load_state_dict(payload["model"])
            threshold, scores = self.choose_done_threshold(ctx, judged)
            payload.update(done_threshold=threshold, done_validation=scores)
            checkpoint.save(path, payload)
            summary[f"done_{name.removesuffix('.pt')}"] = {"threshold": threshold, **scores}
        print(f"done head: threshold {summary['done_best']['threshold']:.3f} on the validation demonstrations "
              f"(precision {summary['done_best'].get('precision')}, recall {summary['done_best'].get('recall')})",
              file=sys.stderr)  # fmt: skip
        return ctx.summarize(**summary)

    @torch.no_grad()
    def done_probabilities(self, ctx: TrainContext, dataset: ChunkDataset) -> np.ndarray:
        ctx.model.eval()
        out = []
        for batch in ctx.batches(ctx.loader(dataset, shuffle=False)):
            image, depth = ctx.inputs(batch, None)
            out.append(torch.sigmoid(ctx.model(image, depth)[1].float()).cpu())
        return torch.cat(out).numpy() if out else np.zeros(0)

    def choose_done_threshold(self, ctx: TrainContext, dataset: ChunkDataset | None) -> tuple[float, dict]:
        if dataset is None:
            return DEFAULT_DONE_THRESHOLD, {"samples": 0}
        return best_f1_threshold(self.done_probabilities(ctx, dataset), dataset.done_labels())


def best_f1_threshold(probability: np.ndarray, label: np.ndarray) -> tuple[float, dict]:
    """The threshold (one of the probabilities) with the highest F1 of ``probability >= threshold`` against
    ``label``, the highest such threshold on a tie, with its precision, recall and F1 there."""
    positives = int(label.sum())
    if positives == 0 or len(label) == 0:
        return DEFAULT_DONE_THRESHOLD, {"samples": len(label), "positives": positives}
    best = (-1.0, DEFAULT_DONE_THRESHOLD, 0.0, 0.0)
    for t in np.unique(probability):
        predicted = probability >= t
        tp = int((predicted & (label > 0)).sum())
        precision, recall = tp / max(int(predicted.sum()), 1), tp / positives
        f1 = 2 * precision * recall / max(precision + recall, 1e-12)
        if (f1, t) > (best[0], best[1]):
            best = (f1, float(t), precision, recall)
    f1, threshold, precision, recall = best
    return threshold, {"samples": len(label), "positives": positives, "precision": round(precision, 4),
                       "recall": round(recall, 4), "f1": round(f1, 4)}  # fmt: skip
