"""cdhssrl.rl.dqn: double/vanilla targets by hand, dueling aggregation, n-step and PER
plumbing, action masks, target updates, determinism, save/load, bad input."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from cdhssrl.rl import (DQN, DQNLearner, PrioritizedReplayBuffer, QNetwork, ReplayBatch,
                        ReplayBuffer, linear_schedule, masked_argmax)

torch.set_num_threads(1)


def _set_linear_q(net: QNetwork, table: np.ndarray) -> None:
    """A QNetwork with ``hidden=()`` is one Linear layer: with one-hot states, Q(s_i, .) is
    column i of the weight (bias zeroed)."""
    lin = net.net[0]
    with torch.no_grad():
        lin.weight.copy_(torch.as_tensor(table, dtype=torch.float32).T)
        lin.bias.zero_()


def _batch(obs, actions, rewards, next_obs, terminated, discounts, weights=None, extras=None):
    t = lambda x: torch.as_tensor(np.asarray(x), dtype=torch.float32)  # noqa: E731
    n = len(rewards)
    return ReplayBatch(obs=t(obs), actions=t(actions), rewards=t(rewards), next_obs=t(next_obs),
                       terminated=t(terminated), discounts=t(discounts),
                       indices=torch.arange(n),
                       weights=t(np.ones(n) if weights is None else weights),
                       extras={k: t(v) for k, v in (extras or {}).items()})


def _two_state_learner(double: bool) -> DQNLearner:
    # two states (one-hot), two actions
    learner = DQNLearner(2, 2, hidden=(), double=double, seed=0)
    _set_linear_q(learner.q, np.array([[0.0, 0.0], [1.0, 3.0]]))        # online Q(s1) = [1, 3]
    _set_linear_q(learner.q_target, np.array([[0.0, 0.0], [5.0, 2.0]]))  # target Q(s1) = [5, 2]
    return learner


def test_double_and_vanilla_targets_on_a_two_state_toy():
    g = 0.9
    b = _batch([[1, 0], [1, 0]], [0, 1], [1.0, -1.0], [[0, 1], [0, 1]], [0.0, 1.0], [g, g])
    # double: a* = argmax online Q(s1) = 1, evaluated by the target: 2
    y = _two_state_learner(True).target(b)
    torch.testing.assert_close(y, torch.tensor([1.0 + g * 2.0, -1.0]))
    # vanilla: max of the target: 5; the terminated row bootstraps nothing
    y = _two_state_learner(False).target(b)
    torch.testing.assert_close(y, torch.tensor([1.0 + g * 5.0, -1.0]))


def test_masked_target_never_bootstraps_an_invalid_action():
    g = 0.5
    b = _batch([[1, 0]] * 3, [0, 0, 0], [0.0] * 3, [[0, 1]] * 3, [0.0, 0.0, 1.0], [g] * 3,
               extras={"next_mask": [[1, 0], [0, 1], [0, 0]]})
    learner = _two_state_learner(True)
    # row 0: only action 0 valid -> Qt(s1, 0) = 5; row 1: only action 1 -> 2;
    # row 2: no valid action (terminal) -> 0
    torch.testing.assert_close(learner.target(b), torch.tensor([g * 5.0, g * 2.0, 0.0]))
    vanilla = _two_state_learner(False)
    torch.testing.assert_close(vanilla.target(b), torch.tensor([g * 5.0, g * 2.0, 0.0]))


def test_dueling_aggregation_is_mean_subtracted():
    net = QNetwork(3, 4, hidden=(8,), dueling=True, generator=torch.Generator().manual_seed(0))
    obs = torch.randn(5, 3, generator=torch.Generator().manual_seed(1))
    h = net.trunk(obs)
    v, adv = net.value(h), net.advantage(h)
    q = net(obs)
    torch.testing.assert_close(q, v + adv - adv.mean(-1, keepdim=True))
    # the advantage part sums to zero over actions, so mean_a Q = V
    torch.testing.assert_close(q.mean(-1), v.squeeze(-1))


def test_n_step_target_uses_the_folded_return_and_gamma_to_the_m():
    g = 0.9
    buf = ReplayBuffer(10, 2, (), n_step=3, gamma=g, seed=0)
    # states alternate s0, s1 (one-hot); rewards 1, 2, 3; no termination in the window
    s = [np.array([1.0, 0.0]), np.array([0.0, 1.0])]
    for t, r in enumerate([1.0, 2.0, 3.0]):
        buf.add(s[t % 2], np.float32(0), r, s[(t + 1) % 2], False)
    assert len(buf) == 1  # the first 3-step row
    learner = _two_state_learner(True)
    batch = buf.sample(1)
    # s_3 = s1: double target Qt(s1, argmax Q(s1)) = 2
    expect = 1.0 + g * 2.0 + g * g * 3.0 + g**3 * 2.0
    assert float(learner.target(batch)) == pytest.approx(expect, rel=1e-6)


def test_importance_weights_scale_the_loss_and_priorities_follow_td():
    learner = DQNLearner(2, 2, hidden=(), lr=1e-3, seed=0, max_grad_norm=None)
    _set_linear_q(learner.q, np.array([[0.0, 0.0], [0.0, 0.0]]))
    _set_linear_q(learner.q_target, np.array([[0.0, 0.0], [0.0, 0.0]]))
    w = [0.25, 1.0]
    # Q = 0 everywhere, target = reward (terminated rows): td = -r; huber(0.5) = 0.125,
    # huber(3) = 3 - 0.5 = 2.5
    b = _batch([[1, 0], [0, 1]], [0, 1], [0.5, 3.0], [[1, 0], [0, 1]], [1.0, 1.0], [0.9, 0.9],
               weights=w)
    out = learner.update(b)
    assert float(out["loss"]) == pytest.approx((0.25 * 0.125 + 1.0 * 2.5) / 2)
    torch.testing.assert_close(out["td_error"], torch.tensor([-0.5, -3.0]))
    per = PrioritizedReplayBuffer(4, 2, (), alpha=0.5, seed=0)
    per.add(np.eye(2), np.zeros(2), [0.5, 3.0], np.eye(2), [1, 1])
    per.update_priorities(b.indices, out["td_error"])
    np.testing.assert_allclose(per.tree.leaves()[:2], (np.array([0.5, 3.0]) + per.eps) ** 0.5)


def test_masked_argmax_and_epsilon_never_pick_a_masked_action():
    rng = np.random.default_rng(0)
    q = torch.as_tensor(rng.normal(size=(200, 5)), dtype=torch.float32)
    mask = torch.as_tensor(rng.random((200, 5)) < 0.4)
    mask[torch.arange(200), torch.as_tensor(rng.integers(0, 5, 200))] = True  # one valid each
    a = masked_argmax(q, mask)
    assert bool(mask[torch.arange(200), a].all())
    # it is the best valid action (computed independently)
    best = [max(np.flatnonzero(m), key=lambda j: qq[j]) for qq, m in zip(q.numpy(), mask.numpy())]
    assert a.tolist() == best
    learner = DQNLearner(5, 5, hidden=(8,), seed=1)
    obs = torch.randn(200, 5)
    for eps in (0.0, 0.5, 1.0):
        acts = learner.act(obs, eps, mask)
        assert bool(mask[torch.arange(200), torch.as_tensor(acts)].all()), eps
    single = learner.act(np.zeros(5), 1.0, np.array([False, False, True, False, False]))
    assert int(single) == 2


def test_target_updates_hard_and_polyak():
    learner = DQNLearner(3, 2, hidden=(4,), tau=0.5, target_update_interval=0, seed=0)
    with torch.no_grad():
        for p in learner.q.parameters():
            p.fill_(2.0)
        for p in learner.q_target.parameters():
            p.fill_(0.0)
    learner.sync_target()
    assert all(torch.all(p == 1.0) for p in learner.q_target.parameters())
    hard = DQNLearner(3, 2, hidden=(4,), tau=1.0, target_update_interval=2, seed=0)
    before = [p.clone() for p in hard.q_target.parameters()]
    b = _batch(np.ones((4, 3)), [0, 1, 0, 1], [1.0] * 4, np.ones((4, 3)), [0.0] * 4, [0.9] * 4)
    hard.update(b)  # 1 update: target unchanged
    assert all(torch.equal(p, q) for p, q in zip(before, hard.q_target.parameters()))
    hard.update(b)  # 2 updates: target = online
    assert all(torch.equal(p, q) for p, q in zip(hard.q.parameters(), hard.q_target.parameters()))


def _run(seed: int, dueling: bool = True):
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(500, 4, (), seed=0)
    n = 300
    buf.add(rng.normal(size=(n, 4)), rng.integers(0, 3, n).astype(np.float32), rng.normal(size=n),
            rng.normal(size=(n, 4)), rng.random(n) < 0.1)
    learner = DQNLearner(4, 3, hidden=(16, 16), dueling=dueling, lr=1e-3, seed=seed)
    for _ in range(5):
        learner.update(buf.sample(32))
    return learner


def test_same_seed_same_parameters_and_seed_matters():
    a, b, c = _run(3), _run(3), _run(4)
    assert all(torch.equal(p, q) for p, q in zip(a.q.parameters(), b.q.parameters()))
    assert all(torch.equal(p, q) for p, q in zip(a.q_target.parameters(), b.q_target.parameters()))
    assert not torch.equal(next(a.q.parameters()), next(c.q.parameters()))


def test_state_dict_round_trip_weights_only():
    a = _run(1)
    blob = io.BytesIO()
    torch.save(a.state_dict(), blob)
    blob.seek(0)
    b = DQNLearner(4, 3, hidden=(16, 16), dueling=True, lr=1e-3, seed=99)
    b.load_state_dict(torch.load(blob, weights_only=True))
    obs = torch.randn(7, 4)
    torch.testing.assert_close(a.q_values(obs), b.q_values(obs), rtol=0, atol=0)
    batch = _batch(np.ones((4, 4)), [0, 1, 2, 0], [1.0] * 4, np.zeros((4, 4)), [0.0] * 4, [0.9] * 4)
    sa, sb = a.update(batch), b.update(batch)
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


def test_trainer_with_mask_fn_takes_only_valid_actions_and_n_step_per():
    agent = DQN("CartPole-v1", learning_starts=50, buffer_size=1000, batch_size=16, train_freq=4,
                target_update_interval=50, n_step=3, prioritized=True, dueling=True,
                mask_fn=lambda env: np.array([True, False]), seed=0)
    agent.learn(300)
    n = len(agent.buffer)
    assert n > 250
    assert np.all(agent.buffer.actions[:n] == 0)
    assert np.all(agent.buffer.extras["next_mask"][:n] == np.array([1.0, 0.0]))
    assert agent.learner.n_updates == 300 // 4 - 50 // 4  # steps 52, 56, ..., 300
    assert agent.act(np.zeros(4), mask=np.array([False, True])) == 1
    assert agent.epsilon == pytest.approx(0.05)


def test_linear_schedule():
    f = linear_schedule(1.0, 0.04, 0.16)
    assert f(0.0) == 1.0 and f(0.08) == pytest.approx(0.52) and f(0.5) == pytest.approx(0.04)


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="n_actions"):
        QNetwork(4, 1, dueling=True)
    with pytest.raises(ValueError, match="hidden"):
        QNetwork(4, 3, hidden=(), dueling=True)
    learner = DQNLearner(4, 3, hidden=(8,), seed=0)
    with pytest.raises(ValueError, match="mask"):
        learner.act(np.zeros((2, 4)), 0.0, np.ones((2, 2), bool))
    with pytest.raises(ValueError, match="mask"):
        learner.act(np.zeros(4), 0.0, np.zeros(3, bool))  # no valid action
    b = _batch(np.ones((2, 4)), [0, 1], [1.0, 1.0], np.ones((2, 4)), [0.0, 0.0], [0.9, 0.9],
               extras={"next_mask": np.ones((2, 4))})
    with pytest.raises(ValueError, match="next_mask"):
        learner.update(b)
    with pytest.raises(ValueError, match="epsilon"):
        learner.act(np.zeros(4), 1.5)
    with pytest.raises(ValueError, match="lr"):
        DQNLearner(4, 3, lr=0.0)
    with pytest.raises(ValueError, match="tau"):
        DQNLearner(4, 3, tau=1.5)
    with pytest.raises(ValueError, match="loss"):
        DQNLearner(4, 3, loss="l1")
    with pytest.raises(ValueError, match="env"):
        DQN("Pendulum-v1")
    with pytest.raises(ValueError, match="batch_size"):
        DQN("CartPole-v1", buffer_size=10, batch_size=32)
    with pytest.raises(ValueError, match="next_extras"):
        ReplayBuffer(4, 2, 1, extras={"a": 1}, next_extras=("b",))
