"""cdhssrl.rl.her: relabelled goals, rewards and observations by hand, the strategies, the
episode-end relabeler feeding a buffer that SAC trains from, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cdhssrl.rl import HindsightRelabeler, ReplayBuffer, SACLearner, her_relabel

torch.set_num_threads(1)


def _reward(ag, g):
    """Sparse goal reward: 0 within 0.5 of the goal, else -1 (the HER paper's form)."""
    return -(np.linalg.norm(ag - g, axis=-1) > 0.5).astype(np.float32)


def _episode(T=5):
    # obs = [position, goal_x, goal_y, velocity]; goal at indices 1:3; position moves +1
    obs = np.array([[t, 9.0, 9.0, 0.1 * t] for t in range(T)], np.float32)
    next_obs = np.array([[t + 1, 9.0, 9.0, 0.1 * (t + 1)] for t in range(T)], np.float32)
    achieved = np.array([[t + 1, 0.0] for t in range(T)], np.float32)  # after step t
    actions = np.arange(T, dtype=np.float32).reshape(T, 1)
    return obs, actions, next_obs, np.zeros(T), achieved


def test_future_relabels_by_hand():
    obs, actions, next_obs, term, ag = _episode()
    rel = her_relabel(obs, actions, next_obs, term, ag, goal=(1, 3), reward_fn=_reward, k=4,
                      rng=0)
    assert rel["obs"].shape == (20, 4)
    np.testing.assert_array_equal(rel["source"], np.repeat(np.arange(5), 4))
    for i in range(20):
        t, tg = rel["source"][i], rel["goal_index"][i]
        assert t <= tg <= 4  # a goal achieved at or after the transition
        g = ag[tg]
        np.testing.assert_array_equal(rel["goals"][i], g)
        # only the goal part of obs and next_obs changes
        np.testing.assert_array_equal(rel["obs"][i], [obs[t, 0], g[0], g[1], obs[t, 3]])
        np.testing.assert_array_equal(rel["next_obs"][i],
                                      [next_obs[t, 0], g[0], g[1], next_obs[t, 3]])
        np.testing.assert_array_equal(rel["actions"][i], actions[t])
        # reward by hand: achieved after step t is (t + 1, 0); success iff t' == t
        assert rel["rewards"][i] == (0.0 if tg == t else -1.0)
    # the last transition can only be relabelled with its own outcome: a success
    assert np.all(rel["rewards"][-4:] == 0.0)
    # over many draws the future index is uniform on {t, ..., T-1}
    many = her_relabel(obs, actions, next_obs, term, ag, goal=(1, 3), reward_fn=_reward,
                       k=4000, rng=1)
    t0 = many["goal_index"][many["source"] == 0]
    np.testing.assert_allclose(np.bincount(t0, minlength=5) / t0.size, 0.2, atol=0.03)


def test_same_seed_same_relabels():
    obs, actions, next_obs, term, ag = _episode()
    a, b, c = (her_relabel(obs, actions, next_obs, term, ag, goal=(1, 3), reward_fn=_reward,
                           k=3, rng=s) for s in (7, 7, 8))
    assert all(np.array_equal(a[key], b[key]) for key in a)
    assert not np.array_equal(a["goal_index"], c["goal_index"])


def test_final_and_episode_strategies_and_done_fn():
    obs, actions, next_obs, term, ag = _episode()
    fin = her_relabel(obs, actions, next_obs, term, ag, goal=(1, 3), reward_fn=_reward, k=2,
                      strategy="final", done_fn=lambda a, g: _reward(a, g) == 0)
    assert np.all(fin["goal_index"] == 4)
    np.testing.assert_array_equal(fin["terminated"], (fin["source"] == 4).astype(np.float32))
    ep = her_relabel(obs, actions, next_obs, term, ag, goal=(1, 3), reward_fn=_reward, k=200,
                     strategy="episode", rng=0)
    assert np.any(ep["goal_index"] < ep["source"])  # past goals too


def test_relabeler_adds_k_copies_at_episode_end_and_sac_trains_on_them():
    buf = ReplayBuffer(200, 4, 1, seed=0)
    her = HindsightRelabeler(buf, (1, 3), _reward, k=3, seed=0)
    obs, actions, next_obs, term, ag = _episode(6)
    for t in range(6):
        her.add(obs[t], actions[t], -1.0, next_obs[t], False, t == 5, ag[t])
        assert len(buf) == (t + 1 if t < 5 else 6 * 4)
    relabelled = buf.obs[6:24]
    assert np.all(relabelled[:, 1:3] != 9.0)  # hindsight goals, not the desired (9, 9)
    assert np.sum(buf.rewards[:24] == 0.0) >= 3  # each last transition is a success
    learner = SACLearner(4, 1, hidden=(16,), seed=0)
    stats = learner.update(buf.sample(16))
    assert np.isfinite(float(stats["critic_loss"]))


def test_bad_input_names_the_argument():
    obs, actions, next_obs, term, ag = _episode()
    with pytest.raises(ValueError, match="strategy"):
        her_relabel(obs, actions, next_obs, term, ag, goal=(1, 3), reward_fn=_reward,
                    strategy="random")
    with pytest.raises(ValueError, match="goal"):
        her_relabel(obs, actions, next_obs, term, ag, goal=(3, 6), reward_fn=_reward)
    with pytest.raises(ValueError, match="achieved_goals"):
        her_relabel(obs, actions, next_obs, term, ag[:, :1], goal=(1, 3), reward_fn=_reward)
    with pytest.raises(ValueError, match="reward_fn"):
        her_relabel(obs, actions, next_obs, term, ag, goal=(1, 3),
                    reward_fn=lambda a, g: np.zeros(1))
    with pytest.raises(ValueError, match="k"):
        her_relabel(obs, actions, next_obs, term, ag, goal=(1, 3), reward_fn=_reward, k=0)
    with pytest.raises(ValueError, match="buffer"):
        HindsightRelabeler(ReplayBuffer(10, 4, 1, n_step=3), (1, 3), _reward)
