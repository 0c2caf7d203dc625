"""cdhssrl.rl.ddpg: TD3 smoothing clip, twin-min target by hand, delayed actor updates,
the action-change penalty, PER and prev-action plumbing, determinism, save/load, bad input."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from cdhssrl.rl import (DDPG, TD3, DDPGLearner, ReplayBatch, ReplayBuffer,
                        action_change_penalty)

torch.set_num_threads(1)


def _batch(n=8, obs_dim=3, act_dim=1, seed=0, extras=None):
    g = torch.Generator().manual_seed(seed)
    return ReplayBatch(obs=torch.randn(n, obs_dim, generator=g),
                       actions=torch.rand(n, act_dim, generator=g) * 2 - 1,
                       rewards=torch.randn(n, generator=g),
                       next_obs=torch.randn(n, obs_dim, generator=g),
                       terminated=(torch.rand(n, generator=g) < 0.3).float(),
                       discounts=torch.full((n,), 0.9), indices=torch.arange(n),
                       weights=torch.ones(n), extras=extras or {})


def _constant_output(module, values):
    """Zeroes the last layer's weights so the output is its bias (per head)."""
    with torch.no_grad():
        if hasattr(module, "weights"):  # TwinQCritic: bias (n, 1, 1)
            module.weights[-1].zero_()
            module.biases[-1].copy_(torch.as_tensor(values, dtype=torch.float32).reshape(-1, 1, 1))
        else:  # DeterministicActor: Linear then Tanh
            lin = module.net[-2]
            lin.weight.zero_()
            lin.bias.copy_(torch.as_tensor(values, dtype=torch.float32))


def test_td3_target_policy_smoothing_is_clipped():
    learner = DDPGLearner(3, 2, hidden=(8,), td3=True, target_noise=10.0, target_noise_clip=0.5,
                          seed=0)
    _constant_output(learner.actor_target, [0.0, np.arctanh(0.8)])  # mu_t = (0, 0.8)
    a = learner.smoothed_target_action(torch.randn(4000, 3))
    # dimension 0: noise of std 10 clipped to +-0.5 -> nearly always exactly at the clip
    assert float(a[:, 0].abs().max()) == pytest.approx(0.5, abs=1e-6)
    assert float((a[:, 0].abs() > 0.5 - 1e-6).float().mean()) > 0.9
    # dimension 1: 0.8 + [-0.5, 0.5], then clipped to the action bound 1
    assert float(a[:, 1].max()) == pytest.approx(1.0) and float(a[:, 1].min()) == pytest.approx(0.3)
    ddpg = DDPGLearner(3, 2, hidden=(8,), td3=False, seed=0)
    _constant_output(ddpg.actor_target, [0.0, np.arctanh(0.8)])
    torch.testing.assert_close(ddpg.smoothed_target_action(torch.randn(5, 3)),
                               torch.tensor([[0.0, 0.8]]).expand(5, 2))


def test_target_is_the_min_over_twin_critics():
    learner = DDPGLearner(3, 1, hidden=(8,), td3=True, seed=1)
    _constant_output(learner.critic_target, [3.0, 1.0])
    b = _batch()
    expect = b.rewards + 0.9 * (1 - b.terminated) * 1.0
    torch.testing.assert_close(learner.target(b), expect)
    single = DDPGLearner(3, 1, hidden=(8,), td3=False, seed=1)
    assert single.critic.n == 1
    _constant_output(single.critic_target, [3.0])
    torch.testing.assert_close(single.target(b), b.rewards + 0.9 * (1 - b.terminated) * 3.0)


def test_delayed_actor_and_target_updates():
    learner = DDPGLearner(3, 1, hidden=(8,), td3=True, seed=2)
    actor0 = [p.clone() for p in learner.actor.parameters()]
    targ0 = [p.clone() for p in learner.critic_target.parameters()]
    learner.update(_batch(seed=1))
    assert all(torch.equal(p, q) for p, q in zip(actor0, learner.actor.parameters()))
    assert all(torch.equal(p, q) for p, q in zip(targ0, learner.critic_target.parameters()))
    learner.update(_batch(seed=2))
    assert not all(torch.equal(p, q) for p, q in zip(actor0, learner.actor.parameters()))
    assert not all(torch.equal(p, q) for p, q in zip(targ0, learner.critic_target.parameters()))
    ddpg = DDPGLearner(3, 1, hidden=(8,), td3=False, seed=2)
    a0 = [p.clone() for p in ddpg.actor.parameters()]
    ddpg.update(_batch(seed=1))
    assert not all(torch.equal(p, q) for p, q in zip(a0, ddpg.actor.parameters()))


def test_action_change_penalty_by_hand_and_in_the_actor_loss():
    prev = torch.tensor([[0.5, -0.5], [0.0, 0.0]])
    b = _batch(n=2, act_dim=2, extras={"prev_action": prev})
    a = torch.tensor([[1.0, 0.5], [0.2, -0.1]])
    pen = action_change_penalty(2.0)(a, b)
    torch.testing.assert_close(pen, torch.tensor([2 * (0.25 + 1.0), 2 * (0.04 + 0.01)]))
    learner = DDPGLearner(3, 2, hidden=(8,), td3=False, penalty=action_change_penalty(3.0),
                          seed=0)
    with torch.no_grad():
        mu = learner.actor(b.obs)
        expect = float((3.0 * (mu - prev).pow(2).sum(-1)).mean())
    out = learner.update(b)
    assert float(out["penalty"]) == pytest.approx(expect, rel=1e-5)
    # a large penalty drives the policy onto the previous action
    strong = DDPGLearner(3, 2, hidden=(16,), td3=False, lr=1e-2,
                         penalty=action_change_penalty(100.0), seed=0)
    for _ in range(200):
        strong.update(b)
    with torch.no_grad():
        torch.testing.assert_close(strong.actor(b.obs), prev, atol=0.05, rtol=0)
    with pytest.raises(ValueError, match="prev_action"):
        strong.update(_batch(n=2, act_dim=2))


def test_trainer_stores_previous_action_and_updates_priorities():
    agent = TD3("Pendulum-v1", learning_starts=50, batch_size=16, buffer_size=1000,
                hidden=(16, 16), prioritized=True, action_change_coef=0.1, seed=0)
    agent.env = __import__("gymnasium").wrappers.TimeLimit(agent.env.unwrapped, 40)
    agent.learn(120)
    n = len(agent.buffer)
    acts, prev = agent.buffer.actions[:n], agent.buffer.extras["prev_action"][:n]
    for t in range(n):
        if t % 40 == 0:   # episode start: zeros
            assert np.all(prev[t] == 0), t
        else:
            np.testing.assert_array_equal(prev[t], acts[t - 1])
    assert agent.learner.n_updates == 70
    leaves = agent.buffer.tree.leaves()[:n]
    assert len(np.unique(leaves)) > 10  # priorities follow |td|, not the initial max
    assert agent.act(np.zeros(3)).shape == (1,)
    assert np.all(np.abs(agent.act(np.zeros(3))) <= 2.0)


def test_episode_train_freq_with_all_steps():
    agent = DDPG("Pendulum-v1", learning_starts=200, batch_size=16, hidden=(16,),
                 train_freq="episode", gradient_steps=-1, seed=0)
    agent.learn(600)  # episodes of 200 steps: trains 200 + 200 after steps 400 and 600
    assert agent.learner.n_updates == 400


def _run(seed):
    learner = DDPGLearner(3, 1, hidden=(16, 16), seed=seed)
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(300, 3, 1, seed=0)
    buf.add(rng.normal(size=(200, 3)), rng.uniform(-1, 1, (200, 1)), rng.normal(size=200),
            rng.normal(size=(200, 3)), rng.random(200) < 0.1)
    for _ in range(6):
        learner.update(buf.sample(32))
    return learner


def test_determinism_and_state_dict_round_trip():
    a, b, c = _run(5), _run(5), _run(6)
    for m in ("actor", "critic", "actor_target", "critic_target"):
        assert all(torch.equal(p, q) for p, q in zip(getattr(a, m).parameters(),
                                                     getattr(b, m).parameters())), m
    assert not torch.equal(next(a.actor.parameters()), next(c.actor.parameters()))
    blob = io.BytesIO()
    torch.save(a.state_dict(), blob)
    blob.seek(0)
    d = DDPGLearner(3, 1, hidden=(16, 16), seed=77)
    d.load_state_dict(torch.load(blob, weights_only=True))
    batch = _batch()
    sa, sd = a.update(batch), d.update(batch)
    assert all(torch.equal(sa[k], sd[k]) for k in sa)
    np.testing.assert_array_equal(a.act(np.ones(3), noise=0.3), d.act(np.ones(3), noise=0.3))


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="env"):
        TD3("CartPole-v1")
    with pytest.raises(ValueError, match="n_critics"):
        DDPGLearner(3, 1, n_critics=0)
    with pytest.raises(ValueError, match="target_noise"):
        DDPGLearner(3, 1, target_noise=-0.1)
    with pytest.raises(ValueError, match="tau"):
        DDPGLearner(3, 1, tau=0.0)
    with pytest.raises(ValueError, match="noise"):
        DDPGLearner(3, 1, hidden=(4,)).act(np.zeros(3), noise=-1.0)
    with pytest.raises(ValueError, match="train_freq"):
        DDPG("Pendulum-v1", train_freq="step")
    with pytest.raises(ValueError, match="coef"):
        action_change_penalty(-1.0)
