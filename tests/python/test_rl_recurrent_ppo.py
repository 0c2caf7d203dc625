"""cdhssrl.rl.recurrent_ppo and the shared ppo_loss: chunk layout, hidden-state resets inside
a chunk (values and gradients), the clipped loss by hand, determinism, save/load, bad input."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from cdhssrl.rl import (RecurrentActorCritic, RecurrentPPO, RecurrentRolloutBuffer, ppo_loss,
                        recurrent_ppo_update)

torch.set_num_threads(1)


def _model(seed=0, **kw):
    return RecurrentActorCritic(3, n_actions=2, lstm_hidden=8, hidden=(8,),
                                generator=torch.Generator().manual_seed(seed), **kw)


def test_chunk_reset_inside_a_chunk_matches_stepwise_and_blocks_gradients():
    model = _model()
    L, B = 6, 2
    obs = torch.randn(L, B, 3, generator=torch.Generator().manual_seed(1), requires_grad=True)
    actions = torch.randint(0, 2, (L, B), generator=torch.Generator().manual_seed(2))
    starts = torch.zeros(L, B)
    starts[4, 1] = 1.0  # env 1: a new episode at step 4 of the chunk
    h0 = model.initial_state(B)
    h0 = (h0[0] + 0.3, h0[1] - 0.2)  # a non-zero stored first state
    logp, ent, v = model.evaluate_sequence(obs, actions, starts, h0)
    # stepwise, the way the rollout ran it
    state = h0
    for t in range(L):
        a_dummy, _, v_t, state_next = model.step(obs[t], state, starts[t])
        torch.testing.assert_close(v[t], v_t)
        state = state_next
    # the gradient of the outputs after the reset does not reach the steps before it
    v[4:, 1].sum().backward()
    assert torch.all(obs.grad[:4, 1] == 0)
    assert torch.any(obs.grad[4:, 1] != 0)
    assert torch.all(obs.grad[:, 0] == 0)
    # and after the reset the output is the fresh-episode output
    fresh, _, v_fresh = model.evaluate_sequence(obs[4:, 1:].detach(), actions[4:, 1:],
                                                torch.zeros(2, 1), model.initial_state(1))
    torch.testing.assert_close(v[4:, 1:].detach(), v_fresh)


def _filled_buffer(T=8, N=3, seq_len=4, layers=1, H=5):
    buf = RecurrentRolloutBuffer(T, N, 1, (), state_shape=(layers, H), action_dtype=np.int64)
    for t in range(T):
        ids = t * 10 + np.arange(N)
        buf.add(ids.reshape(N, 1), np.zeros(N), np.ones(N), np.zeros(N), np.zeros(N), np.zeros(N),
                episode_starts=(ids % 3 == 0).astype(np.float32),
                state=(np.broadcast_to(ids[None, :, None], (layers, N, H)) + 0.5,
                       np.broadcast_to(ids[None, :, None], (layers, N, H)) - 0.5))
    buf.compute_returns_and_advantages(np.zeros(N))
    return buf


def test_sequence_layout_covers_every_chunk_once_with_its_first_state():
    T, N, L = 8, 3, 4
    buf = _filled_buffer(T, N, L)
    seen = []
    for mb in buf.get_sequences(L, 2, np.random.default_rng(0)):
        for j, idx in enumerate(mb.indices.tolist()):
            k, n = divmod(idx, N)
            expect = (k * L + np.arange(L)) * 10 + n
            np.testing.assert_array_equal(mb.obs[:, j, 0].numpy(), expect)
            np.testing.assert_array_equal(mb.episode_starts[:, j].numpy(),
                                          (expect % 3 == 0).astype(np.float32))
            assert torch.all(mb.state[0][:, j] == expect[0] + 0.5)
            assert torch.all(mb.state[1][:, j] == expect[0] - 0.5)
            seen.append(idx)
    assert sorted(seen) == list(range(N * T // L))


def test_ppo_loss_by_hand_and_row_weights():
    logp = torch.log(torch.tensor([0.5, 0.9, 0.2]))
    old = torch.log(torch.tensor([0.4, 0.5, 0.4]))
    adv = torch.tensor([1.0, 2.0, -1.0])
    v, ret = torch.tensor([0.0, 1.0, 2.0]), torch.tensor([1.0, 1.0, 0.0])
    ent = torch.tensor([0.7, 0.6, 0.5])
    loss, stats = ppo_loss(logp, ent, v, old, v, adv, ret, clip=0.2, vf_coef=0.5, ent_coef=0.1,
                           normalize_advantages=False)
    # ratios 1.25, 1.8, 0.5 -> clipped 1.2, 1.2, 0.8; min(rA, clip(r)A) = 1.2, 2.4, -0.8
    pg = -(1.2 + 2.4 - 0.8) / 3
    vl = (1.0 + 0.0 + 4.0) / 3
    assert float(stats["policy_loss"]) == pytest.approx(pg, rel=1e-6)
    assert float(loss) == pytest.approx(pg + 0.5 * vl - 0.1 * 0.6, rel=1e-6)
    assert float(stats["clip_fraction"]) == pytest.approx(1.0)
    # weights: a zero-weight row is ignored (padding), with and without normalisation
    w = torch.tensor([1.0, 1.0, 0.0])
    for norm in (False, True):
        lw, _ = ppo_loss(logp, ent, v, old, v, adv, ret, clip=0.2, weights=w,
                         normalize_advantages=norm)
        ls, _ = ppo_loss(logp[:2], ent[:2], v[:2], old[:2], v[:2], adv[:2], ret[:2], clip=0.2,
                         normalize_advantages=norm)
        assert float(lw) == pytest.approx(float(ls), rel=1e-6)


def test_recurrent_update_changes_parameters_and_reports_stats():
    model = RecurrentActorCritic(1, n_actions=2, lstm_hidden=5, hidden=(8,),
                                 generator=torch.Generator().manual_seed(0))
    buf = _filled_buffer()
    buf.obs /= 100.0
    buf.advantages[:] = np.random.default_rng(0).normal(size=buf.advantages.shape)
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    before = [p.detach().clone() for p in model.parameters()]
    stats = recurrent_ppo_update(model, opt, buf, seq_len=4, batch_seqs=2, epochs=2,
                                 generator=np.random.default_rng(0))
    assert stats["n_updates"] == 2 * 3  # 6 chunks, 2 per minibatch, 2 epochs
    assert {"policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction"} <= set(stats)
    assert any(not torch.equal(a, b) for a, b in zip(before, model.parameters()))


def _trainer(seed):
    return RecurrentPPO("CartPole-v1", n_envs=2, n_steps=16, seq_len=8, batch_seqs=2, n_epochs=2,
                        lstm_hidden=16, hidden=(16,), seed=seed)


def test_trainer_is_deterministic_and_round_trips():
    a, b = _trainer(3).learn(64), _trainer(3).learn(64)
    for p, q in zip(a.model.parameters(), b.model.parameters()):
        assert torch.equal(p, q)
    assert a.last_stats == b.last_stats
    c = _trainer(4).learn(64)
    assert not torch.equal(next(a.model.parameters()), next(c.model.parameters()))
    blob = io.BytesIO()
    torch.save(a.state_dict(), blob)
    blob.seek(0)
    d = _trainer(9)
    d.load_state_dict(torch.load(blob, weights_only=True))
    obs = np.zeros((3, 4), np.float32)
    (xa, sa), (xd, sd) = a.act(obs), d.act(obs)
    np.testing.assert_array_equal(xa, xd)
    assert torch.equal(sa[0], sd[0]) and torch.equal(sa[1], sd[1])
    # the state carries memory: acting from another state can change the value features
    act1, s1 = a.act(np.zeros(4, np.float32))
    assert s1[0].shape == (1, 1, 16)


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="seq_len"):
        RecurrentPPO("CartPole-v1", n_steps=16, seq_len=5)
    with pytest.raises(ValueError, match="batch_seqs"):
        RecurrentPPO("CartPole-v1", n_steps=16, seq_len=8, batch_seqs=3)
    with pytest.raises(ValueError, match="n_actions/act_dim"):
        RecurrentActorCritic(3, n_actions=2, act_dim=1)
    buf = RecurrentRolloutBuffer(4, 2, 3, (), state_shape=(1, 4))
    with pytest.raises(ValueError, match="episode_starts/state"):
        buf.add(np.zeros((2, 3)), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="state"):
        buf.add(np.zeros((2, 3)), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2),
                episode_starts=np.zeros(2), state=(np.zeros((1, 2, 3)), np.zeros((1, 2, 3))))
    with pytest.raises(ValueError, match="get_sequences"):
        next(buf.get_sequences(2, 1))


class _CueEnv:
    """Memory task: the first observation shows a cue (+-1), the next two show zeros; at the
    third step the reward is 1 when the action names the cue. Any memoryless policy scores
    0.5 in expectation; episodes of 3 steps make every chunk of 6 cross an episode start."""

    def __new__(cls):
        import gymnasium as gym

        class Cue(gym.Env):
            observation_space = gym.spaces.Box(-1, 1, (2,), np.float32)
            action_space = gym.spaces.Discrete(2)

            def reset(self, seed=None, options=None):
                super().reset(seed=seed)
                self.t, self.cue = 0, int(self.np_random.integers(2))
                return np.array([2 * self.cue - 1, 1], np.float32), {}

            def step(self, a):
                self.t += 1
                done = self.t == 3
                r = float(done and int(a) == self.cue)
                return np.zeros(2, np.float32), r, done, False, {}
        return Cue()


def test_recurrent_ppo_learns_a_memory_task_beyond_any_memoryless_policy():
    agent = RecurrentPPO(_CueEnv, n_envs=4, n_steps=24, seq_len=6, batch_seqs=4, n_epochs=4,
                         learning_rate=3e-3, lstm_hidden=16, hidden=(16,), seed=0)
    agent.learn(1440)  # 480 episodes; seeds 0 and 1 both checked (0.95 and 1.0 at the end)
    env = _CueEnv()
    wins = 0
    for ep in range(40):
        obs, _ = env.reset(seed=1000 + ep)
        state, done, start = None, False, True
        while not done:
            a, state = agent.act(obs, state, episode_start=start)
            obs, r, done, _, _ = env.step(a)
            start = False
        wins += r
    assert wins / 40 > 0.9, wins  # a memoryless policy averages 0.5
