"""The value-based baselines' distinctive parts (docs/baselines.md): DDQN's masked choices
through the agent and the masks stored for the target; RLCA's give-way mask and
category-sampled exploration; the APF shaping is potential-based (sums telescope); the
APF prior and force; MP-DQL's primitives held k steps with the SMDP discount gamma^k.
The learn / predict / save / load round trips and the CLI at the smoke preset are the
parametrised tests of test_baselines_training.py (BASELINES lists these methods)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cdhssrl.agents import get_agent
from cdhssrl.agents.discrete import DiscreteActions
from cdhssrl.agents.value_based import PotentialField, apf_prior, category_uniform, give_way_mask, shaping
from cdhssrl.safety import KIND_CODES
from cdhssrl.training import load_config, make_env_factory

ENV = {"max_steps": 60}


def build(method, env=None, **agent):
    cfg = load_config(None, method=method, preset="smoke", dynamics="planar", device="cpu", seed=0,
                      env=dict(env or ENV), agent={"num_envs": 2, "learning_starts": 10, "batch_size": 8, **agent})
    return get_agent(method)(cfg, make_env_factory(cfg), torch.device("cpu"))


def test_value_methods_refuse_the_continuous_command():
    for method in ("ddqn", "rlca", "apf_d3qnper", "apf_dqn", "mp_dql"):
        with pytest.raises(ValueError, match=rf"{method}: cannot use the continuous .*action_adapter 'discrete'"):
            build(method, action_adapter="none")
    with pytest.raises(ValueError, match="unknown key"):
        build("ddqn", history=4)  # an APF-D3QNPER key
    with pytest.raises(ValueError, match="agent.mask_kinds"):
        build("rlca", mask_kinds=["give-way"])


# ---------------------------------------------------------------------- DDQN
def test_ddqn_never_picks_a_masked_pair_and_stores_the_next_masks():
    m = build("ddqn", eps_end=0.0, eps_steps=1)
    m._reset()
    obs = m._obs
    q = m.learner.q_values(obs).numpy()
    best = q.argmax(1)
    mask = np.ones((m.n, m.K), dtype=bool)
    mask[np.arange(m.n), best] = False  # forbid the unmasked argmax
    m._steps = 10_000  # greedy (epsilon 0)
    a = m.act_batch(obs, {"action_mask": mask})
    want = np.where(mask, q, -np.inf).argmax(1)
    assert np.array_equal(a, want)
    assert np.all(mask[np.arange(m.n), a])
    m._steps = 0  # random (epsilon 1): only allowed pairs, over many draws
    allowed = np.zeros((m.n, m.K), dtype=bool)
    allowed[:, [1, 4]] = True
    draws = np.stack([m.act_batch(obs, {"action_mask": allowed}) for _ in range(100)])
    assert set(np.unique(draws).tolist()) == {1, 4}
    # in evaluation the mask comes through wrap_env's info
    env = m.wrap_env(make_env_factory(m.config)("val"))
    o, info = env.reset(seed=0, options={"episode": 2})
    info = dict(info, action_mask=allowed[0])
    cmd, _ = m.predict(o, info)
    assert any(np.allclose(cmd, m.actions.command(i)) for i in (1, 4))
    # training stores the mask of the state each transition ends in (all allowed after an end)
    m._steps = 0
    m._obs = None
    for _ in range(20):
        m.train_step()
    n = len(m.buffer)
    assert n > 0
    nm = m.buffer.extras["next_mask"][:n]
    assert set(np.unique(nm).tolist()) <= {0.0, 1.0} and np.all(nm.sum(1) >= 1)
    assert m.learner.n_updates > 0 and m.learner.double


def test_ddqn_epsilon_schedule():
    m = build("ddqn", learning_starts=100, eps_start=1.0, eps_end=0.1, eps_steps=1000)
    for steps, eps in ((0, 1.0), (99, 1.0), (100, 1.0), (600, 0.55), (1100, 0.1), (5000, 0.1)):
        m._steps = steps
        assert m.epsilon == pytest.approx(eps)


# ---------------------------------------------------------------------- RLCA
def test_give_way_mask_forbids_port_turns_only_under_a_give_way_row():
    acts = DiscreteActions(3, 5, v_range=(0.0, 1.0))  # omega in {-1, -.5, 0, .5, 1}
    gw, ob = KIND_CODES["give_way"], KIND_CODES["obstacle"]
    A = np.array([[[0.0, 1.0], [10.0, 0.0]], [[0.0, 0.0], [10.0, 0.0]]])
    b = np.array([[0.0, 5.0], [1.0, 5.0]])  # member 0: a_w <= 0 and v <= 0.5; member 1: v <= 0.5 only
    kind = np.array([[gw, ob], [0, ob]], dtype=np.uint8)
    count = np.array([2, 2])
    m = give_way_mask(acts, A, b, kind, count)
    omega = acts.pairs[:, 1]
    assert np.array_equal(m[0], omega <= 0)  # the obstacle row is not a rule: ignored
    assert m[1].all()
    # with obstacle rows too, as DDQN's masks
    both = give_way_mask(acts, A, b, kind, count, ("give_way", "obstacle"))
    assert np.array_equal(both[0], (omega <= 0) & (acts.pairs[:, 0] <= 0.5))
    # the agent's training and evaluation masks are these
    r = build("rlca")
    assert np.array_equal(r.action_masks(A, b, kind, count), m)


def test_rlca_category_sampled_exploration():
    omega = np.array([-1.0, 0.0, 0.0, 0.0, 0.5, 1.0])
    mask = np.array([[True, True, True, True, False, False]] * 3000)  # starboard: 1 pair, straight: 3
    rng = np.random.default_rng(0)
    a = category_uniform(mask, omega, rng)
    assert mask[np.arange(len(a)), a].all()
    # categories are drawn uniformly (1/2 each here), not pairs (1/4 starboard)
    assert np.mean(a == 0) == pytest.approx(0.5, abs=0.04)
    assert np.mean(a == 1) == pytest.approx(1 / 6, abs=0.03)


# ---------------------------------------------------------------------- APF
def _field():
    layout = {"lidar": slice(0, 8), "goal": slice(8, 11)}
    return PotentialField(layout, lidar_range=8.0, goal_scale=50.0, k_att=1.0, k_rep=0.5, rho0=2.0, r_min=0.2)


def _obs(ranges_m, d, bearing):
    return np.concatenate([np.asarray(ranges_m) / 8.0, [d / 50.0, math.cos(bearing), math.sin(bearing)]])[None]


def test_potential_field_by_hand():
    f = _field()
    free = _obs([8.0] * 8, 10.0, 0.5)
    assert f.potential(free)[0] == pytest.approx(-10.0)
    assert np.allclose(f.force(free)[0], [math.cos(0.5), math.sin(0.5)])
    # beam 4 points forward (beams from the tail, counter-clockwise): a return at 1 m ahead
    near = _obs([8.0] * 4 + [1.0] + [8.0] * 3, 10.0, 0.0)
    rep = 0.5 * 0.5 * (1.0 / 1.0 - 1.0 / 2.0) ** 2
    assert f.potential(near)[0] == pytest.approx(-10.0 - rep)
    assert np.allclose(f.force(near)[0], [1.0 - 0.5 * (1.0 - 0.5) / 1.0, 0.0], atol=1e-9)


def test_apf_shaping_is_potential_based_and_telescopes():
    rng = np.random.default_rng(1)
    f, gamma = _field(), 0.97
    T = 12
    traj = np.concatenate([_obs(rng.uniform(0.3, 8.0, 8), rng.uniform(0, 40), rng.uniform(-3, 3))
                           for _ in range(T + 1)])
    phi = f.potential(traj)
    for terminal in (False, True):
        term = np.zeros(T, dtype=bool)
        term[-1] = terminal
        F = shaping(phi[:-1], phi[1:], term, gamma)
        total = float(np.sum(gamma ** np.arange(T) * F))
        want = (0.0 if terminal else gamma ** T * phi[-1]) - phi[0]
        assert total == pytest.approx(want, rel=1e-9, abs=1e-9)
    # the agent stores r + coef F (times reward_scale) for each step
    m = build("apf_d3qnper", shaping_coef=0.5, reward_scale=2.0)
    seen = []
    orig = m.shaped_reward
    m.shaped_reward = lambda step: seen.append((step, orig(step))) or seen[-1][1]
    for _ in range(3):
        m.train_step()
    step, r = seen[-1]
    F = shaping(m.field.potential(step.obs), m.field.potential(step.real_next), step.terminated, m.hp.gamma)
    assert np.allclose(r, 2.0 * (step.reward + 0.5 * F))
    assert m.buffer.obs.shape[1] == m.hp.history * m.obs_dim  # the LSTM reads the last `history` observations


def test_apf_prior_prefers_the_pairs_toward_the_force():
    pairs = np.array([[1.0, -1.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0], [-1.0, 0.0]], dtype=np.float32)
    left = np.array([[math.cos(math.pi / 4), math.sin(math.pi / 4)]])
    p = apf_prior(left, pairs, math.pi / 4)[0]
    assert p[2] == pytest.approx(1.0) and p[1] == pytest.approx(math.cos(math.pi / 4))
    assert p[0] == pytest.approx(0.0, abs=1e-9) and p[3] == 0.0
    assert p[4] == pytest.approx(-math.cos(math.pi / 4))  # reversing points away
    m = build("apf_dqn")
    m._reset()
    o = m._obs
    assert m.encode(o).shape == (m.n, m.obs_dim + 4)
    want = m.hp.apf_beta * apf_prior(m.fused_force(o), m.actions.pairs, m.hp.turn_angle)
    assert np.allclose(m.q_prior(o), want)


def test_apf_dqn_current_predictor_regresses_the_observed_current():
    m = build("apf_dqn", pred_lr=1e-2)
    obs = np.random.default_rng(0).uniform(-1, 1, (64, m.obs_dim)).astype(np.float32)
    target = np.tile(np.array([[0.4, -0.2]], dtype=np.float32), (64, 1))
    nxt = obs.copy()
    nxt[:, m.cur] = target
    before = np.abs(m.predict_current(obs) - target).mean()
    for _ in range(150):
        x = torch.as_tensor(obs)
        loss = (m.predictor(x) - torch.as_tensor(nxt[:, m.cur])).pow(2).sum(1).mean()
        m.pred_opt.zero_grad()
        loss.backward()
        m.pred_opt.step()
    after = np.abs(m.predict_current(obs) - target).mean()
    assert after < 0.2 * before
    # in training it regresses the next observation's current slice
    m._reset()
    m.train_step()
    assert np.isfinite(m._pred_loss) and m._pred_updates == 1


# ---------------------------------------------------------------------- MP-DQL
def test_mp_dql_holds_a_primitive_k_steps_with_the_smdp_discount():
    m = build("mp_dql", hold=4, learning_starts=1000, reward_scale=1.0, env={"max_steps": 200})
    assert m.K == 16
    steps = []
    orig = m.observe
    m.observe = lambda step: steps.append(step) or orig(step)
    for _ in range(12):
        m.train_step()
    acts = np.stack([s.action for s in steps])  # (12, N)
    done = np.stack([s.done for s in steps])
    assert not done.any()  # a 200-step limit: no episode ends in 12 steps
    for t0 in (0, 4, 8):  # held for 4 steps, then a new decision
        assert np.all(acts[t0:t0 + 4] == acts[t0])
    n = len(m.buffer)
    assert n == 3 * m.n  # one transition per decision
    g = m.hp.gamma
    assert np.allclose(m.buffer.discounts[:n], g ** 4)
    rew = np.stack([s.reward for s in steps])
    for j in range(3):
        for i in range(m.n):
            row = j * m.n + i
            want = sum(g ** k * rew[4 * j + k, i] for k in range(4))
            assert m.buffer.rewards[row] == pytest.approx(want, rel=1e-5, abs=1e-6)
            assert m.buffer.actions[row] == acts[4 * j, i]
    # evaluation holds it too
    env = m.wrap_env(make_env_factory(m.config)("val"))
    o, info = env.reset(seed=0, options={"episode": 1})
    st, cmds = None, []
    for _ in range(8):
        a, st = m.predict(o, info, st)
        cmds.append(a)
        o, _, _, _, info = env.step(a)
    assert all(np.allclose(c, cmds[0]) for c in cmds[:4]) and all(np.allclose(c, cmds[4]) for c in cmds[4:])


# ---------------------------------------------------------------------- MORL
def test_morl_gate_weights_sum_to_one_and_only_the_gate_learns_from_the_combination():
    from cdhssrl.agents.morl import gate_weights

    m = build("morl", env={"max_steps": 40})
    x = torch.randn(32, m.in_dim)
    w = gate_weights(m.gate, x)
    assert w.shape == (32, 2) and torch.allclose(w.sum(1), torch.ones(32)) and bool((w > 0).all())
    q, w2 = m.combined_q(x)
    want = w2[:, :1] * m.avoid.q(x) + w2[:, 1:] * m.learner.q(x)
    assert torch.allclose(q, want.detach(), atol=1e-6)
    for _ in range(25):
        m.train_step()
    assert m.learner.n_updates > 0 and m.avoid.n_updates == m.learner.n_updates
    gate0 = [p.detach().clone() for p in m.gate.parameters()]
    qa0 = [p.detach().clone() for p in m.avoid.q.parameters()]
    qg0 = [p.detach().clone() for p in m.learner.q.parameters()]
    assert np.isfinite(m.update_gate())
    assert any(not torch.equal(a, b) for a, b in zip(gate0, m.gate.parameters()))
    assert all(torch.equal(a, b) for a, b in zip(qa0, m.avoid.q.parameters()))  # sub-networks held fixed
    assert all(torch.equal(a, b) for a, b in zip(qg0, m.learner.q.parameters()))
    # greedy acting is the masked argmax of the combination
    xs = m._win.reshape(m.n, -1)
    mask = np.ones((m.n, m.K), dtype=bool)
    mask[:, 0] = False
    with torch.no_grad():
        qc, _ = m.combined_q(torch.as_tensor(xs))
    assert np.array_equal(m.greedy(xs, mask, m._obs), np.where(mask, qc.numpy(), -np.inf).argmax(1))


def test_morl_avoidance_reward():
    m = build("morl")
    m._reset()
    from cdhssrl.agents.collection import StepBatch

    nxt = m._obs.copy()
    nxt[:, m.lidar] = 1.0  # nothing within range
    nxt[1, m.lidar.start] = 0.5 / m.lidar_range  # a return 0.5 m away
    z = np.zeros(m.n, dtype=bool)
    infos = {"collision": np.array([True, False]), "grounding": np.array([False, False])}
    step = StepBatch(m._obs, np.zeros(m.n, np.int64), np.zeros((m.n, 2), np.float32), np.zeros(m.n), z, z, nxt,
                     nxt, infos)
    r = m.avoid_reward(step)
    assert r[0] == pytest.approx(-m.hp.avoid_penalty)
    assert r[1] == pytest.approx(-m.hp.avoid_coef * (1.0 - 0.5 / m.hp.avoid_radius))


# ---------------------------------------------------------------------- I-DDPG
def test_i_ddpg_action_change_penalty_and_its_gradient():
    from cdhssrl.rl.buffers import ReplayBatch
    from cdhssrl.rl.ddpg import action_change_penalty

    with pytest.raises(ValueError, match="i_ddpg: cannot use a discrete action set"):
        build("i_ddpg", action_adapter="discrete")
    pen = action_change_penalty(0.3)
    a = torch.tensor([[0.5, -0.2], [0.0, 0.9]], requires_grad=True)
    prev = torch.tensor([[0.1, 0.1], [0.0, 1.0]])
    z = torch.zeros(2)
    batch = ReplayBatch(z, z, z, z, z, z, z, z, extras={"prev_action": prev})
    p = pen(a, batch)
    assert torch.allclose(p, 0.3 * ((a - prev) ** 2).sum(1))
    p.sum().backward()
    assert torch.allclose(a.grad, 2 * 0.3 * (a.detach() - prev))
    # the agent stores the previous executed command with each transition (zero at a start)
    m = build("i_ddpg", n_step=1, env={"max_steps": 200})
    execs = []
    orig = m.observe
    m.observe = lambda step: execs.append(step.a_exec.copy()) or orig(step)
    for _ in range(15):
        m.train_step()
    n = len(m.buffer)
    prev_stored = m.buffer.extras["prev_action"][:n].reshape(-1, m.n, 2)
    assert np.allclose(prev_stored[0], 0.0)
    assert np.allclose(prev_stored[1:], np.stack(execs[:-1]))
    assert m.ddpg.n_updates > 0 and m.ddpg.penalty is not None and m.ddpg.n_critics == 1
