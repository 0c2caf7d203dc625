"""cdhssrl.rl.rollout: GAE (hand-computed, independent loop), bootstrapping, SMDP discounts."""

from __future__ import annotations

import numpy as np
import pytest

from cdhssrl.rl import RolloutBuffer, gae


def _reference_gae(r, v, done, last_v, disc, lam):
    """Independent form: A_t = sum_l (prod_{j<l} c_j) delta_{t+l}, c_j = d lam (1 - done)."""
    T, N = r.shape
    v_next = np.vstack([v[1:], last_v[None]])
    delta = r + disc * (1 - done) * v_next - v
    adv = np.zeros((T, N))
    for n in range(N):
        for t in range(T):
            coef, total = 1.0, 0.0
            for k in range(t, T):
                total += coef * delta[k, n]
                coef *= disc[k, n] * lam * (1 - done[k, n])
                if coef == 0:
                    break
            adv[t, n] = total
    return adv


def test_gae_tiny_example_by_hand():
    # T = 3, one env, gamma 0.9, lambda 0.5, no done; V = [1, 2, 3], last V = 4
    r = np.array([[1.0], [0.0], [2.0]])
    v = np.array([[1.0], [2.0], [3.0]])
    adv, ret = gae(r, v, np.zeros((3, 1)), np.array([4.0]), 0.9, 0.5)
    d2 = 2 + 0.9 * 4 - 3          # 2.6
    d1 = 0 + 0.9 * 3 - 2          # 0.7
    d0 = 1 + 0.9 * 2 - 1          # 1.8
    a2 = d2
    a1 = d1 + 0.45 * a2
    a0 = d0 + 0.45 * a1
    np.testing.assert_allclose(adv[:, 0], [a0, a1, a2])
    np.testing.assert_allclose(ret[:, 0], [a0 + 1, a1 + 2, a2 + 3])


def test_gae_matches_independent_loop_with_dones_and_discounts():
    rng = np.random.default_rng(0)
    T, N = 7, 3
    r = rng.normal(size=(T, N))
    v = rng.normal(size=(T, N))
    done = (rng.random((T, N)) < 0.3).astype(float)
    disc = 0.95 ** rng.integers(1, 5, size=(T, N))  # SMDP: gamma ** k
    last_v = rng.normal(size=N)
    adv, ret = gae(r, v, done, last_v, disc, 0.9)
    np.testing.assert_allclose(adv, _reference_gae(r, v, done, last_v, disc, 0.9), atol=1e-12)
    np.testing.assert_allclose(ret, adv + v)


def test_rollout_buffer_time_limit_bootstrap_and_per_step_discounts():
    g, lam = 0.9, 0.8
    buf = RolloutBuffer(3, 2, 1, (), gamma=g, gae_lambda=lam, action_dtype=np.int64)
    vals = np.array([[0.5, 1.0], [0.2, 0.3], [0.4, 0.1]])
    # step 1: env 0 truncated (final obs value 5), env 1 terminated
    buf.add(np.zeros((2, 1)), [0, 1], [1.0, 1.0], [0, 0], vals[0], [0.0, 0.0])
    buf.add(np.zeros((2, 1)), [0, 1], [1.0, 2.0], [1, 1], vals[1], [0.0, 0.0],
            truncated=[True, False], final_values=[5.0, 99.0])
    # step 2: env 1 an option lasting 3 steps: discount g**3
    buf.add(np.zeros((2, 1)), [0, 1], [0.0, 3.0], [0, 0], vals[2], [0.0, 0.0],
            discounts=[g, g**3])
    assert buf.rewards[1, 0] == pytest.approx(1.0 + g * 5.0)
    assert buf.rewards[1, 1] == pytest.approx(2.0)  # terminated: no bootstrap
    buf.compute_returns_and_advantages(np.array([2.0, 4.0]))
    r = buf.rewards.astype(float)
    done = buf.dones.astype(float)
    disc = np.array([[g, g], [g, g], [g, g**3]])
    expect = _reference_gae(r, vals, done, np.array([2.0, 4.0]), disc, lam)
    np.testing.assert_allclose(buf.advantages, expect, rtol=1e-5, atol=1e-6)
    # env 1 at t = 2: delta = 3 + g^3 * 4 - 0.1
    assert buf.advantages[2, 1] == pytest.approx(3 + g**3 * 4 - 0.1, rel=1e-5)
    batches = list(buf.get(4, np.random.default_rng(0)))
    assert [len(b) for b in batches] == [4, 2]
    assert sorted(np.concatenate([b.indices.numpy() for b in batches]).tolist()) == list(range(6))


def test_rollout_bad_input():
    buf = RolloutBuffer(2, 2, 3, (1,))
    with pytest.raises(ValueError, match="obs"):
        buf.add(np.zeros((2, 2)), np.zeros((2, 1)), [0, 0], [0, 0], [0, 0], [0, 0])
    with pytest.raises(ValueError, match="rewards"):
        buf.add(np.zeros((2, 3)), np.zeros((2, 1)), [np.nan, 0], [0, 0], [0, 0], [0, 0])
    with pytest.raises(ValueError, match="final_values"):
        buf.add(np.zeros((2, 3)), np.zeros((2, 1)), [0, 0], [1, 0], [0, 0], [0, 0],
                truncated=[True, False])
    with pytest.raises(ValueError, match="compute_returns"):
        buf.compute_returns_and_advantages(np.zeros(2))
    with pytest.raises(ValueError, match="gae_lambda"):
        RolloutBuffer(2, 2, 3, gae_lambda=1.5)
