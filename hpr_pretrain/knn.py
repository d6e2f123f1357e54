"""Weighted k-NN on frozen features: how well a representation separates classes without training a head.

Cosine similarity to a labelled bank, the ``k`` nearest vote with weight ``exp(sim / T)`` (Wu et al. 2018,
the probe MoCo/DINO report). Here the classes come from the dataset layout itself (task folder or
trajectory), so the probe needs no labels from outside.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


@torch.no_grad()
def knn_predict(bank: torch.Tensor, bank_labels: torch.Tensor, queries: torch.Tensor, k: int = 20,
                temperature: float = 0.07, num_classes: int | None = None) -> torch.Tensor:  # fmt: skip
    """Predicted class of each query (``(Q,)`` long)."""
    bank, queries = F.normalize(bank.float(), dim=1), F.normalize(queries.float(), dim=1)
    num_classes = int(bank_labels.max()) + 1 if num_classes is None else num_classes
    k = min(k, len(bank))
    sim, idx = (queries @ bank.T).topk(k, dim=1)
    votes = torch.zeros(len(queries), num_classes, device=queries.device)
    votes.scatter_add_(1, bank_labels[idx], (sim / temperature).exp())
    return votes.argmax(dim=1)


def knn_accuracy(bank: torch.Tensor, bank_labels: torch.Tensor, queries: torch.Tensor, query_labels: torch.Tensor,
                 k: int = 20, temperature: float = 0.07) -> float:  # fmt: skip
    num_classes = int(max(bank_labels.max(), query_labels.max())) + 1
    pred = knn_predict(bank, bank_labels, queries, k, temperature, num_classes)
    return float((pred == query_labels).float().mean())
