"""The chunked, temporal policy's parts on hand-made numbers: its samples (history, chunk, mask, done labels), its
execution (ACT's temporal ensembling, receding horizon, the memory reset per episode), its network's shapes and
gradient, and the done threshold chosen by F1. Training it on simulated demonstrations is in test_policy_train.py."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from policy.data import ActionStats
from policy.encoders import SmallCNN
from policy.policies.chunk import ChunkActor, ChunkConfig, ChunkPolicy
from policy.policies.chunk.data import ChunkDataset
from policy.policies.chunk.execution import ensemble_weights
from policy.policies.chunk.kind import best_f1_threshold

K = 8  # frames per action


def fake_base(lengths=(30, 20)):
    """What ChunkDataset reads of a StickDataset: frames that hold their own index, actions that hold
    (trajectory, frame), identity statistics."""
    actions, index, maps = [], [], {}
    for j, n in enumerate(lengths):
        a = np.zeros((n, 7), np.float32)
        a[:, 0], a[:, 1] = j, np.arange(n)
        actions.append(a)
        index.append(np.stack([np.full(n, j), np.arange(n)], axis=1))
        frames = n + K
        rgb = np.arange(frames, dtype=np.uint8).reshape(frames, 1, 1, 1) * np.ones((1, 4, 4, 3), np.uint8)
        depth = np.arange(frames, dtype=np.float32).reshape(frames, 1, 1) * np.ones((1, 3, 3), np.float32)
        maps[j] = (rgb, depth)
    return SimpleNamespace(cfg=SimpleNamespace(k=K), stats=ActionStats(np.zeros(7), np.ones(7)),
                           actions_raw=np.concatenate(actions), index=np.concatenate(index),
                           offsets=np.cumsum([0, *lengths]), trajectories=[None] * len(lengths),
                           _arrays=lambda j: maps[j])  # fmt: skip


class Sized(SimpleNamespace):
    def __len__(self):
        return len(self.index)


def dataset(history=3, chunk=4, done=5):
    return ChunkDataset(Sized(**vars(fake_base())), history, chunk, done)


def test_a_sample_holds_its_history_oldest_first_repeating_the_first_frame():
    ds = dataset()
    s = ds[20]  # trajectory 0, frame 20
    assert s["rgb"][:, 0, 0, 0].tolist() == [4, 12, 20] and s["depth"][:, 0, 0].tolist() == [4, 12, 20]
    early = ds[3]
    assert early["rgb"][:, 0, 0, 0].tolist() == [0, 0, 3]  # before the first frame: the first frame


def test_a_sample_holds_the_next_chunk_masked_past_the_demonstration():
    ds = dataset()
    s = ds[5]
    assert s["chunk"][:, 1].tolist() == [5, 13, 21, 29] and s["chunk_mask"].tolist() == [True] * 4
    assert s["action"][1] == 5  # behaviour cloning's target is the chunk's first action
    late = ds[30 + 10]  # trajectory 1 (20 actions), frame 10
    assert late["chunk"][:, 0].tolist() == [1, 1, 1, 1]
    assert late["chunk_mask"].tolist() == [True, True, False, False]  # frames 26 and 34 lie past its end
    assert late["chunk"][2:, 1].tolist() == [19, 19]  # padded with the last action, and masked


def test_done_labels_are_the_last_frames_of_each_demonstration():
    ds = dataset(done=5)
    labels = ds.done_labels()
    assert labels[:30].tolist() == [0] * 25 + [1] * 5 and labels[30:].tolist() == [0] * 15 + [1] * 5
    assert [float(ds[i]["done"]) for i in (24, 25, 49)] == [0, 1, 1]


def test_ensemble_weights_follow_acts_rule():
    w = ensemble_weights(3, 0.5)
    expected = np.exp(-0.5 * np.arange(3))
    np.testing.assert_allclose(w.numpy(), expected / expected.sum(), rtol=1e-6)
    np.testing.assert_allclose(ensemble_weights(4, 0.0).numpy(), 0.25)


class ScriptedNetwork:
    """``head`` returns, at the n-th call, a chunk whose row r is the action (n, r, ...): who predicted what."""

    def __init__(self, history=2, chunk=3):
        self.history, self.chunk, self.calls, self.tokens_seen = history, chunk, 0, []

    def token(self, image, depth16=None):
        return image.flatten(1)[:, :1].clone()

    def head(self, tokens):
        self.tokens_seen.append(tokens[0, :, 0].tolist())
        chunk = torch.zeros(1, self.chunk, 7)
        chunk[0, :, 0], chunk[0, :, 1] = float(self.calls), torch.arange(self.chunk, dtype=torch.float32)
        self.calls += 1
        return chunk, torch.tensor([float(self.calls)])


def frame(value: float) -> torch.Tensor:
    return torch.full((1, 3, 4, 4), value)


def test_temporal_ensembling_averages_every_prediction_for_this_step():
    config = ChunkConfig(history=2, chunk=3, ensemble_decay=0.5)
    net = ScriptedNetwork(2, 3)
    actor = ChunkActor(net, config)
    taken = [actor.step(frame(t), None)[0] for t in range(4)]
    # step 3 is covered by the chunks of steps 1 (row 2), 2 (row 1) and 3 (row 0), oldest first
    w = ensemble_weights(3, 0.5)
    assert float(taken[3][0]) == pytest.approx(float(w @ torch.tensor([1.0, 2.0, 3.0])), rel=1e-6)
    assert float(taken[3][1]) == pytest.approx(float(w @ torch.tensor([2.0, 1.0, 0.0])), rel=1e-6)
    assert float(taken[0][0]) == 0 and float(taken[0][1]) == 0  # the first step has one prediction
    assert net.tokens_seen[0] == [0.0, 0.0] and net.tokens_seen[2] == [1.0, 2.0]  # history: first frame repeated


def test_receding_horizon_takes_a_chunks_actions_in_turn():
    net = ScriptedNetwork(1, 3)
    actor = ChunkActor(net, ChunkConfig(history=1, chunk=3, execution="receding", execute_steps=2))
    taken = [actor.step(frame(t), None)[0][:2].tolist() for t in range(5)]
    assert taken == [[0, 0], [0, 1], [2, 0], [2, 1], [4, 0]]  # predicted at steps 0, 2, 4


def test_reset_forgets_the_last_episode():
    net = ScriptedNetwork(2, 3)
    actor = ChunkActor(net, ChunkConfig(history=2, chunk=3))
    for t in range(3):
        actor.step(frame(t + 10), None)
    actor.reset()
    action, done = actor.step(frame(99), None)
    assert net.tokens_seen[-1] == [99.0, 99.0] and float(action[0]) == 3  # only this episode's chunk
    assert done == pytest.approx(float(torch.sigmoid(torch.tensor(4.0))))


def test_the_network_predicts_a_chunk_and_trains_the_encoder_from_the_newest_frame_only():
    torch.manual_seed(0)
    model = ChunkPolicy(SmallCNN(width=8), history=3, chunk=4, use_depth=True, token_dim=32)
    images, depth = torch.randn(2, 3, 3, 32, 32), torch.rand(2, 3, 16)
    chunk, done = model(images, depth)
    assert chunk.shape == (2, 4, 7) and done.shape == (2,)
    images.requires_grad_(True)
    model(images, depth)[0].sum().backward()
    grad = images.grad.abs().sum(dim=(2, 3, 4))
    assert (grad[:, :2] == 0).all() and (grad[:, 2] > 0).all()
    with torch.no_grad():  # the same numbers whichever frames carry gradient
        full = ChunkPolicy(SmallCNN(width=8), 3, 4, True, 32, history_grad=True)
        full.load_state_dict(model.state_dict())
        model.eval(), full.eval()
        torch.testing.assert_close(full(images, depth)[0], model(images, depth)[0])
    with pytest.raises(ValueError, match="history of 3"):
        model.head(torch.zeros(1, 2, 32))


def test_the_done_threshold_is_the_best_f1_on_validation():
    p = np.array([0.1, 0.2, 0.35, 0.4, 0.8, 0.9])
    y = np.array([0, 0, 1, 0, 1, 1])
    threshold, scores = best_f1_threshold(p, y)
    # >= 0.35: 3 of 4 right, every positive found (F1 0.86); >= 0.8: 2 of 2 right, 2 of 3 found (F1 0.8)
    assert threshold == pytest.approx(0.35) and scores["precision"] == 0.75 and scores["recall"] == 1.0
    assert best_f1_threshold(p, np.zeros(6))[0] == 0.5  # nothing to choose on


def test_bad_settings_are_refused():
    for bad in (dict(history=0), dict(execution="average"), dict(execution="receding", chunk=2, execute_steps=3)):
        with pytest.raises(ValueError, match="method"):
            ChunkConfig(**bad)
