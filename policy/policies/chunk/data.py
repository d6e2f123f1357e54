"""Training samples for the chunked, temporal policy, built on a ``policy.data.StickDataset`` (its caches, its
actions and its statistics).

Sample ``i`` (frame ``f`` of a trajectory whose actions run to frame ``n - 1``):

- ``rgb`` ``(history, S, S, 3)`` and ``depth`` ``(history, 192, 256)``: frames ``f - (history - 1) k, ..., f - k,
  f``, oldest first, one robot step (``k`` frames) apart; before the first frame the first frame is repeated,
  which is what the robot sees at the start of an episode (its history is filled with its first frame);
- ``action``: frame ``f``'s normalized action (what behaviour cloning learns; the validation loss compares it);
- ``chunk`` ``(chunk, 7)``: the normalized actions of frames ``f, f + k, ..., f + (chunk - 1) k``, the steps the
  robot takes next, and ``chunk_mask``, false where that frame is past the demonstration's end;
- ``done``: 1 for the last ``done_frames`` frames of the demonstration, else 0.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from ...data import StickDataset


class ChunkDataset(Dataset):
    def __init__(self, base: StickDataset, history: int, chunk: int, done_frames: int) -> None:
        self.base, self.history, self.chunk, self.done_frames = base, history, chunk, done_frames
        self.k = int(base.cfg.k)
        self.normalized = base.stats.normalize(base.actions_raw).astype(np.float32)
        self.lengths = np.diff(base.offsets)  # actions per trajectory

    @property
    def trajectories(self):
        return self.base.trajectories

    @property
    def stats(self):
        return self.base.stats

    def __len__(self) -> int:
        return len(self.base)

    def done_labels(self) -> np.ndarray:
        """Every sample's done label, in sample order."""
        j, f = self.base.index[:, 0], self.base.index[:, 1]
        return (f >= self.lengths[j] - self.done_frames).astype(np.float32)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor | int]:
        j, f = (int(v) for v in self.base.index[i])
        rgb, depth = self.base._arrays(j)
        frames = [max(0, f - m * self.k) for m in range(self.history - 1, -1, -1)]
        ahead = np.array([f + m * self.k for m in range(self.chunk)])
        valid = ahead < self.lengths[j]
        first = int(self.base.offsets[j])
        chunk = self.normalized[first + np.minimum(ahead, self.lengths[j] - 1)]
        sample = {
            "rgb": torch.from_numpy(np.stack([np.asarray(rgb[g]) for g in frames])),
            "action": torch.from_numpy(self.normalized[i].copy()),
            "chunk": torch.from_numpy(np.ascontiguousarray(chunk)),
            "chunk_mask": torch.from_numpy(valid),
            "done": torch.tensor(float(f >= self.lengths[j] - self.done_frames)),
            "trajectory": j,
            "frame": f,
        }
        if depth is not None:
            sample["depth"] = torch.from_numpy(np.stack([np.asarray(depth[g]) for g in frames]))
        return sample
