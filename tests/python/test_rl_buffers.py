"""cdhssrl.rl.buffers: sum tree, prioritised and uniform replay, n-step folding."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cdhssrl.rl import PrioritizedReplayBuffer, ReplayBuffer, SumTree


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, 100.0, allow_nan=False), min_size=1, max_size=40),
       st.data())
def test_sum_tree_matches_brute_force_prefix_sums(prios, data):
    n = len(prios)
    tree = SumTree(n)
    p = np.array(prios)
    # write in two batches, the second overwriting part of the first
    tree.update(np.arange(n), np.zeros(n))
    tree.update(np.arange(n), p)
    k = data.draw(st.integers(0, n))
    idx = np.array(data.draw(st.lists(st.integers(0, n - 1), min_size=k, max_size=k)), dtype=int)
    new = np.array(data.draw(st.lists(st.floats(0.0, 10.0), min_size=k, max_size=k)))
    tree.update(idx, new)
    for i, v in zip(idx, new):  # last write wins, as a sequential loop would do
        p[i] = v
    assert tree.total == pytest.approx(p.sum(), rel=1e-9, abs=1e-9)
    positive = p[p > 0]
    assert tree.min == (positive.min() if positive.size else np.inf)
    if p.sum() > 0:
        cum = np.cumsum(p)
        masses = np.array(data.draw(st.lists(st.floats(0.0, 1.0, exclude_max=True),
                                             min_size=1, max_size=20))) * p.sum()
        found = tree.find(masses)
        for m, f in zip(masses, found):
            # the smallest i with cum[i] > m (brute force), skipping zero-priority leaves
            expect = int(np.argmax(cum > m)) if np.any(cum > m) else n - 1
            if abs(cum[expect] - m) > 1e-9 * max(1.0, p.sum()) and \
                    (expect == 0 or abs(cum[expect - 1] - m) > 1e-9 * max(1.0, p.sum())):
                assert f == expect
            assert p[f] > 0


def _filled_per(prios, alpha=0.6, seed=0):
    n = len(prios)
    buf = PrioritizedReplayBuffer(n, 2, 1, alpha=alpha, beta=0.4, seed=seed)
    buf.add(np.zeros((n, 2)), np.zeros((n, 1)), np.arange(n, dtype=float), np.zeros((n, 2)),
            np.zeros(n))
    buf.update_priorities(np.arange(n), np.asarray(prios) - buf.eps)
    return buf


def test_per_sampling_frequencies_are_proportional():
    prios = np.array([1.0, 2.0, 4.0, 8.0, 0.5])
    buf = _filled_per(prios, alpha=0.6)
    counts = np.zeros(len(prios))
    for _ in range(400):
        b = buf.sample(64)
        np.add.at(counts, b.indices.numpy(), 1)
    freq = counts / counts.sum()
    expect = prios**0.6 / (prios**0.6).sum()
    np.testing.assert_allclose(freq, expect, atol=0.01)


def test_per_importance_weights():
    prios = np.array([1.0, 3.0, 0.2, 5.0])
    buf = _filled_per(prios, alpha=0.7)
    b = buf.sample(16, beta=0.5)
    p = prios**0.7 / (prios**0.7).sum()
    w = (len(prios) * p) ** -0.5
    w /= w.max()
    np.testing.assert_allclose(b.weights.numpy(), w[b.indices.numpy()], rtol=1e-5)
    assert b.weights.max() <= 1.0 + 1e-6


def test_per_new_rows_get_max_priority_and_beta_anneals():
    buf = PrioritizedReplayBuffer(8, 1, 1, alpha=1.0, beta=0.4, beta_final=1.0, beta_steps=4,
                                  seed=1)
    buf.add(np.zeros((2, 1)), np.zeros((2, 1)), [0.0, 0.0], np.zeros((2, 1)), [0, 0])
    buf.update_priorities([0, 1], [10.0, 1.0])
    buf.add(np.zeros(1), np.zeros(1), 0.0, np.zeros(1), False)
    leaves = buf.tree.leaves()
    assert leaves[2] == pytest.approx(leaves[0])  # max priority so far
    betas = []
    for _ in range(6):
        betas.append(buf.beta)
        buf.sample(4)
    assert betas[0] == pytest.approx(0.4) and betas[-1] == pytest.approx(1.0)
    assert all(a <= b for a, b in zip(betas, betas[1:]))


def test_replay_buffer_add_sample_wraparound_extras_and_seed():
    buf = ReplayBuffer(5, 3, 2, seed=3, extras={"raw_action": (2,)}, gamma=0.9)
    for i in range(7):
        buf.add(np.full(3, i), np.full(2, i), float(i), np.full(3, i + 1), i == 6,
                extras={"raw_action": np.full(2, -i)})
    assert len(buf) == 5
    assert sorted(buf.rewards.tolist()) == [2, 3, 4, 5, 6]
    b = buf.sample(32)
    assert b.obs.shape == (32, 3) and b.actions.shape == (32, 2) and b.rewards.shape == (32,)
    assert b.extras["raw_action"].shape == (32, 2)
    assert torch.equal(b.extras["raw_action"][:, 0], -b.rewards)
    assert torch.equal(b.next_obs[:, 0], b.obs[:, 0] + 1)
    assert torch.all(b.discounts == torch.tensor(0.9))
    assert b.obs.dtype == torch.float32
    again = ReplayBuffer(5, 3, 2, seed=3, extras={"raw_action": (2,)}, gamma=0.9)
    for i in range(7):
        again.add(np.full(3, i), np.full(2, i), float(i), np.full(3, i + 1), i == 6,
                  extras={"raw_action": np.full(2, -i)})
    assert torch.equal(again.sample(32).rewards, b.rewards)


def test_n_step_folding_matches_hand_computation():
    g = 0.5
    buf = ReplayBuffer(20, 1, 1, n_step=3, gamma=g)
    rewards = [1.0, 2.0, 3.0, 4.0]
    for t, r in enumerate(rewards):  # episode terminates at t = 3
        buf.add([t], [t], r, [t + 1], t == 3)
    assert len(buf) == 4
    rows = {int(buf.obs[i, 0]): i for i in range(4)}
    # s0: r0 + g r1 + g^2 r2, bootstrap from s3 with g^3
    i = rows[0]
    assert buf.rewards[i] == pytest.approx(1 + g * 2 + g * g * 3)
    assert buf.next_obs[i, 0] == 3 and buf.discounts[i] == pytest.approx(g**3)
    assert buf.terminated[i] == 0
    i = rows[1]
    assert buf.rewards[i] == pytest.approx(2 + g * 3 + g * g * 4)
    assert buf.next_obs[i, 0] == 4 and buf.terminated[i] == 1
    i = rows[3]
    assert buf.rewards[i] == pytest.approx(4) and buf.discounts[i] == pytest.approx(g)
    # truncation flushes the window without terminating
    buf.add([10], [0], 1.0, [11], False)
    buf.add([11], [0], 1.0, [12], False, truncated=True)
    assert len(buf) == 6
    j = [k for k in range(6) if buf.obs[k, 0] == 10][0]
    assert buf.rewards[j] == pytest.approx(1 + g) and buf.terminated[j] == 0
    assert buf.next_obs[j, 0] == 12 and buf.discounts[j] == pytest.approx(g * g)


def test_buffer_bad_input():
    buf = ReplayBuffer(4, 3, 1)
    with pytest.raises(ValueError, match="obs"):
        buf.add(np.zeros(2), np.zeros(1), 0.0, np.zeros(3), False)
    with pytest.raises(ValueError, match="reward"):
        buf.add(np.zeros(3), np.zeros(1), float("nan"), np.zeros(3), False)
    with pytest.raises(ValueError, match="batch_size"):
        buf.sample(4)  # empty
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(0, 3, 1)
    with pytest.raises(ValueError, match="alpha"):
        PrioritizedReplayBuffer(4, 3, 1, alpha=-1.0)
    per = _filled_per([1.0, 2.0])
    with pytest.raises(ValueError, match="td_errors"):
        per.update_priorities([0, 1], [np.inf, 1.0])
    with pytest.raises(ValueError, match="indices"):
        per.update_priorities([5], [1.0])
