"""cdhssrl.rl: learning smoke tests, determinism, checkpoint round trip, bad hyperparameters."""

from __future__ import annotations

import io

import gymnasium as gym
import numpy as np
import pytest
import torch

from cdhssrl.rl import (PPO, SAC, ReplayBuffer, RolloutBuffer, SACLearner, evaluate_policy,
                        ppo_update)

torch.set_num_threads(1)


def _lin(v):
    return lambda progress: progress * v


def _cartpole_ppo(seed, **kw):
    return PPO("CartPole-v1", n_envs=8, n_steps=32, batch_size=256, n_epochs=20, gamma=0.98,
               gae_lambda=0.8, learning_rate=_lin(1e-3), clip_range=_lin(0.2), seed=seed, **kw)


@pytest.mark.parametrize("seed", [1])  # seeds 0 and 1 both checked to pass
def test_ppo_cartpole_improves_within_15k_steps(seed):
    agent = _cartpole_ppo(seed)
    agent.learn(15_000)
    ret = np.mean(evaluate_policy(lambda o: int(agent.act(o)), "CartPole-v1", 5, seed=100))
    # a uniform random policy averages about 22 on CartPole-v1
    assert ret > 150, ret


def test_sac_pendulum_improves_within_3k_steps():
    env = gym.make("Pendulum-v1")
    agent = SAC(env, learning_rate=1e-3, hidden=(64, 64), seed=0)
    agent.learn(3_000)
    ret = np.mean(evaluate_policy(lambda o: agent.act(o), "Pendulum-v1", 5, seed=100))
    rng = np.random.default_rng(0)
    rand = np.mean(evaluate_policy(lambda o: rng.uniform(-2, 2, 1).astype(np.float32),
                                   "Pendulum-v1", 5, seed=100))
    # random actions score about -1200; a learner that is broken stays there
    assert ret > rand + 400 and ret > -800, (ret, rand)


def _filled_buffer(seed=0):
    rng = np.random.default_rng(seed)
    buf = ReplayBuffer(1000, 3, 1, seed=seed)
    n = 600
    buf.add(rng.normal(size=(n, 3)), rng.uniform(-1, 1, (n, 1)), rng.normal(size=n),
            rng.normal(size=(n, 3)), rng.random(n) < 0.05)
    return buf


def _sac_run(seed):
    learner = SACLearner(3, 1, hidden=(32, 32), seed=seed)
    buf = _filled_buffer(seed)
    stats = [learner.update(buf.sample(64)) for _ in range(4)]
    return learner, stats


def test_sac_learner_is_bitwise_deterministic_and_seed_sensitive():
    a, sa = _sac_run(3)
    b, sb = _sac_run(3)
    c, _ = _sac_run(4)
    for p, q in zip(a.actor.parameters(), b.actor.parameters()):
        assert torch.equal(p, q)
    for p, q in zip(a.critic_target.parameters(), b.critic_target.parameters()):
        assert torch.equal(p, q)
    assert torch.equal(a.log_alpha, b.log_alpha)
    assert all(torch.equal(x[k], y[k]) for x, y in zip(sa, sb) for k in x)
    assert not torch.equal(next(a.actor.parameters()), next(c.actor.parameters()))
    assert np.array_equal(a.act(np.zeros(3)), b.act(np.zeros(3)))


def test_ppo_is_bitwise_deterministic():
    runs = []
    for _ in range(2):
        agent = PPO("CartPole-v1", n_envs=2, n_steps=16, batch_size=8, n_epochs=2, seed=5)
        agent.learn(64)
        runs.append(agent)
    for p, q in zip(runs[0].actor.parameters(), runs[1].actor.parameters()):
        assert torch.equal(p, q)
    assert runs[0].last_stats == runs[1].last_stats


def test_state_dicts_round_trip_with_weights_only():
    a, _ = _sac_run(1)
    blob = io.BytesIO()
    torch.save(a.state_dict(), blob)
    blob.seek(0)
    state = torch.load(blob, weights_only=True)
    b = SACLearner(3, 1, hidden=(32, 32), seed=99)
    b.load_state_dict(state)
    buf = _filled_buffer(7)
    batch = buf.sample(64)
    sa, sb = a.update(batch), b.update(batch)
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    ppo = PPO("CartPole-v1", n_envs=1, n_steps=16, batch_size=8, n_epochs=1, seed=0)
    ppo.learn(16)
    blob = io.BytesIO()
    torch.save(ppo.state_dict(), blob)
    blob.seek(0)
    other = PPO("CartPole-v1", n_envs=1, n_steps=16, batch_size=8, n_epochs=1, seed=1)
    other.load_state_dict(torch.load(blob, weights_only=True))
    assert torch.equal(next(other.actor.parameters()), next(ppo.actor.parameters()))


def test_ppo_extra_loss_hook_is_called_and_added():
    agent = PPO("CartPole-v1", n_envs=1, n_steps=16, batch_size=8, n_epochs=1, seed=0)
    calls = []

    def extra(batch, policy):
        calls.append(len(batch))
        return 0.0 * sum(p.sum() for p in policy.parameters()) + 2.0

    agent.extra_loss = extra
    agent.learn(16)
    assert calls == [8, 8]
    assert agent.last_stats["extra_loss"] == pytest.approx(2.0)


def test_bad_hyperparameters_raise_value_error_naming_them():
    with pytest.raises(ValueError, match="lr"):
        SACLearner(3, 1, lr=-1e-3)
    with pytest.raises(ValueError, match="tau"):
        SACLearner(3, 1, tau=1.5)
    with pytest.raises(ValueError, match="batch_size"):
        SAC("Pendulum-v1", buffer_size=100, batch_size=256)
    with pytest.raises(ValueError, match="batch_size"):
        PPO("CartPole-v1", n_envs=2, n_steps=8, batch_size=64)
    with pytest.raises(ValueError, match="learning_rate"):
        PPO("CartPole-v1", n_steps=8, batch_size=8, learning_rate=-1.0)
    with pytest.raises(ValueError, match="clip_range"):
        PPO("CartPole-v1", n_steps=8, batch_size=8, clip_range=0.0)
    with pytest.raises(ValueError, match="env"):
        SAC("CartPole-v1")  # discrete actions
    buf = RolloutBuffer(2, 1, 4, ())
    agent = PPO("CartPole-v1", n_steps=8, batch_size=8)
    with pytest.raises(ValueError, match="clip"):
        ppo_update(agent.actor, agent.critic, agent.optimizer, buf, clip=0.0)
    with pytest.raises(ValueError, match="minibatch"):
        ppo_update(agent.actor, agent.critic, agent.optimizer, buf, minibatch=10)
