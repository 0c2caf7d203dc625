"""CLPPO-GIC (docs/baselines.md): the integral compensator (integrates, anti-windup stops
the growth under saturation and unwinds, reset at an episode's start, zero gains give the
plain command), the errors from the observation, the agent (what PPO stores and sees,
its updates, save/load and seeded determinism, refusals, bad configuration). The
parametrised round trip and the CLI runs at the smoke preset are in
test_baselines_training.py (BASELINES lists clppo_gic)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cdhssrl.agents import Agent, get_agent
from cdhssrl.agents.clppo_gic import IntegralCompensator, tracking_errors
from cdhssrl.training import load_config, make_env_factory

ENV = {"max_steps": 60}
SMALL = {"num_envs": 2, "n_steps": 16, "seq_len": 8, "batch_seqs": 2, "n_epochs": 2, "cnn_channels": [4],
         "cnn_out": 8, "lstm_hidden": 16, "head_hidden": [16]}


def build(env=None, seed=0, **agent):
    cfg = load_config(None, method="clppo_gic", preset="smoke", dynamics="planar", device="cpu", seed=seed,
                      env=dict(env or ENV), agent={**SMALL, **agent})
    return get_agent("clppo_gic")(cfg, make_env_factory(cfg), torch.device("cpu"))


# ---------------------------------------------------------------------- the compensator
def test_compensator_integrates_the_errors():
    c = IntegralCompensator(1, kp=(0.0, 0.0), ki=(0.5, 0.2), dt=0.05)
    a = np.zeros((1, 2))
    err = np.array([[0.1, -0.2]])
    for _ in range(10):
        c.command(a, err)
    # by hand: z = 10 steps x dt x ki x e
    assert np.allclose(c.z, [[10 * 0.05 * 0.5 * 0.1, 10 * 0.05 * 0.2 * -0.2]])
    # the command uses the integral of the steps before it (not yet this step's)
    assert np.allclose(c.command(a, err), [[0.025, -0.02]])
    # with the proportional part: a + kp e + z
    p = IntegralCompensator(1, kp=(0.5, 1.0), ki=(0.0, 0.0), dt=0.05)
    assert np.allclose(p.command(np.array([[0.2, 0.1]]), np.array([[0.3, -0.4]])), [[0.35, -0.3]])


@pytest.mark.parametrize("scheme", ["conditional", "back_calculation"])
def test_anti_windup_stops_growth_under_saturation_and_unwinds(scheme):
    kw = dict(kp=(0.0, 0.0), ki=(2.0, 0.0), dt=0.05, z_max=100.0)
    c = IntegralCompensator(1, anti_windup=scheme, kb=10.0, **kw)
    a = np.array([[0.9, 0.0]])
    up, down = np.array([[1.0, 0.0]]), np.array([[-1.0, 0.0]])
    zs = []
    for _ in range(200):  # a naive integrator would reach 200 x 0.05 x 2 = 20
        cmd = c.command(a, up)
        zs.append(c.z[0, 0])
    assert cmd[0, 0] == pytest.approx(1.0)
    if scheme == "conditional":  # frozen once a + z > 1: z <= 0.1 + one step of 0.1
        assert 0.1 < zs[-1] <= 0.2 + 1e-12 and zs[-1] == zs[-50]
    else:  # back-calculation: ki e = kb (raw - sat) at rest: z = 1 + ki e / kb - a = 0.3
        assert zs[-1] == pytest.approx(0.3, abs=1e-6) and abs(zs[-1] - zs[-50]) < 1e-6
    # unwinding: the command leaves saturation within a few steps of the error's sign change
    steps = 0
    while c.command(a, down)[0, 0] >= 1.0 - 1e-9:
        steps += 1
        assert steps < 10, "the integral did not unwind"
    naive = IntegralCompensator(1, anti_windup="conditional", **{**kw, "ki": (2.0, 0.0)})
    naive.z[:] = 200 * 0.05 * 2.0  # what an integrator without anti-windup holds after the same run
    slow = 0
    while naive.command(a, down)[0, 0] >= 1.0 - 1e-9:
        slow += 1
    assert slow > 10 * max(steps, 1)


def test_compensator_bounds_and_resets_per_member():
    c = IntegralCompensator(3, kp=(0.0, 0.0), ki=(1.0, 1.0), dt=1.0, z_max=0.5)
    c.command(np.full((3, 2), -5.0), np.ones((3, 2)))  # raw far below -1: the error unwinds, integrate
    assert np.allclose(c.z, 0.5)  # clamped at z_max
    c.reset(np.array([False, True, False]))
    assert np.allclose(c.z[1], 0.0) and np.allclose(c.z[[0, 2]], 0.5)
    c.reset()
    assert np.all(c.z == 0)
    with pytest.raises(ValueError, match="anti_windup"):
        IntegralCompensator(1, (0, 0), (0, 0), 0.05, anti_windup="clamp")


def test_zero_gains_give_the_plain_command():
    rng = np.random.default_rng(0)
    c = IntegralCompensator(4, kp=(0.0, 0.0), ki=(0.0, 0.0), dt=0.05, anti_windup="back_calculation", kb=5.0)
    for _ in range(50):
        a = rng.normal(0.0, 1.5, (4, 2))
        assert np.array_equal(c.command(a, rng.normal(0.0, 1.0, (4, 2))), np.clip(a, -1, 1).astype(np.float32))
    assert np.all(c.z == 0)


def test_errors_from_the_observation_by_hand():
    layout = {"body_velocity": slice(0, 3), "carrots": slice(3, 9)}
    obs = np.zeros((3, 9))
    obs[:, 0] = 0.3  # surge u / v_max
    obs[0, 5:7] = (1.0, 1.0)  # carrot 1 ahead-left at 45 degrees
    obs[1, 5:7] = (-1.0, -1e-9)  # behind, just to the right
    a = np.array([[0.5, 0.0], [2.0, 0.0], [-0.2, 0.0]])  # the third: no carrot (zeros)
    e = tracking_errors(obs, a, layout, carrot_index=1)
    assert np.allclose(e[:, 0], [0.2, 0.7, -0.5])  # clip(a_v) - u
    assert np.allclose(e[:, 1], [0.25, -1.0, 0.0], atol=1e-6)  # atan2(y, x) / pi
    e0 = tracking_errors(obs, a, layout, carrot_index=0)  # carrot 0 is zero everywhere
    assert np.allclose(e0[:, 1], 0.0)


# ---------------------------------------------------------------------- the agent
def test_ppo_stores_its_own_action_and_sees_the_integral():
    m = build(kp_speed=0.5, ki_speed=1.0, kp_heading=1.0, ki_heading=0.5)
    assert m.in_dim == m.obs_dim + 2
    seen = []
    orig = m.observe

    def spy(step):
        seen.append((m.buffer.pos, step))
        return orig(step)

    m.observe = spy
    for _ in range(12):
        m.train_step()
    L = m.obs_layout
    for t, step in seen:
        x, a = m.buffer.obs[t], m.buffer.actions[t]
        assert np.array_equal(x[:, :m.obs_dim], step.obs.astype(np.float32))
        z = x[:, m.obs_dim:].astype(np.float64)
        err = tracking_errors(step.obs, a, L, 1)
        raw = a + np.array([0.5, 1.0]) * err + z
        assert np.allclose(step.a_exec, np.clip(raw, -1, 1), atol=1e-5)  # executed = compensated
    assert any(np.abs(m.buffer.obs[t][:, m.obs_dim:]).max() > 0 for t, _ in seen)  # z is in the input


def test_integral_is_zero_at_every_episode_start():
    m = build(env={"max_steps": 12}, ki_speed=2.0, ki_heading=2.0, random_start=0.0)
    for _ in range(15):  # one update per 16 steps: the buffer holds this rollout
        m.train_step()
    pos = m.buffer.pos
    first = m.buffer.episode_starts[:pos].astype(bool)
    z = m.buffer.obs[:pos, :, m.obs_dim:]
    assert first.sum() >= 3  # the initial reset and at least one episode end of each member
    assert np.all(z[first] == 0)
    assert np.abs(z[~first]).max() > 0
    # predict: state None starts from z = 0 and carries z on
    env = m.wrap_env(make_env_factory(m.config)("val"))
    obs, info = env.reset(seed=0, options={"episode": 2})
    _, st = m.predict(obs, info, None)
    comp = m.make_compensator(1)
    a0 = m.model.step(torch.as_tensor(m.policy_input(obs[None], np.zeros((1, 2)))),
                      m.model.initial_state(1), torch.ones(1), deterministic=True)[0].detach().numpy()
    comp.command(a0, m.errors(obs[None], a0))
    assert np.allclose(st[2], comp.z)


def test_ppo_updates_after_each_rollout():
    m = build()
    before = [p.detach().clone() for p in m.model.parameters()]
    for _ in range(16):
        stats = m.train_step()
    assert m.updates == 1 and m.buffer.pos == 0 and m.env_steps == 32
    assert any(not torch.equal(a, b) for a, b in zip(before, m.model.parameters()))
    assert math.isfinite(stats["ppo_value_loss"]) and stats["ppo_updates"] == 1.0


def _rollout(m, env, n=6):
    obs, info = env.reset(seed=0, options={"episode": 3})
    st, acts, states = None, [], []
    for _ in range(n):
        a, st = m.predict(obs, info, st)
        acts.append(a)
        states.append(st)
        obs, _, _, _, info = env.step(a)
    return np.array(acts), states


def test_save_load_round_trip_and_refusals(tmp_path):
    m = build()
    m.learn(40)
    p = m.save(tmp_path / "agent.pt")
    m2 = Agent.load(p)
    assert type(m2) is type(m) and m2.env_steps == m.env_steps and m2.updates == m.updates
    f = make_env_factory(m.config)
    a1, s1 = _rollout(m, m.wrap_env(f("val")))
    a2, s2 = _rollout(m2, m2.wrap_env(f("val")))
    assert np.array_equal(a1, a2)
    for x, y in zip(s1, s2):
        assert all(np.array_equal(u, v) for u, v in zip(x, y))  # LSTM state and integral
    assert np.abs(s1[-1][2]).max() > 0  # the integral was carried through state
    with pytest.raises(ValueError, match="not a"):
        get_agent("ddqn").load(p)
    d = get_agent("ddqn")(load_config(None, method="ddqn", preset="smoke", dynamics="planar", device="cpu",
                                      env=dict(ENV)), f, torch.device("cpu"))
    dp = d.save(tmp_path / "ddqn.pt")
    with pytest.raises(ValueError, match="not a"):
        get_agent("clppo_gic").load(dp)
    with pytest.raises(ValueError, match="clppo_gic"):
        d.load_state_dict(m.state_dict())
    with pytest.raises(ValueError, match="ddqn"):
        m.load_state_dict(d.state_dict())
    with pytest.raises(ValueError, match="obs"):
        m.predict(np.zeros(3))
    with pytest.raises(ValueError, match="state"):
        m.predict(np.zeros(m.obs_dim, np.float32), None, (np.zeros(2), np.zeros(2), np.zeros(2)))


def test_seeded_runs_are_identical():
    def run(seed):
        m = build(seed=seed)
        m.learn(64)  # two rollouts of 2 members x 16 steps
        return m, [p.detach().clone() for p in m.model.parameters()]

    m1, w1 = run(0)
    m2, w2 = run(0)
    _, w3 = run(1)
    assert m1.updates == 2
    assert all(torch.equal(a, b) for a, b in zip(w1, w2))
    assert any(not torch.equal(a, b) for a, b in zip(w1, w3))
    f = make_env_factory(m1.config)
    a1, _ = _rollout(m1, m1.wrap_env(f("val")))
    a2, _ = _rollout(m2, m2.wrap_env(f("val")))
    assert np.array_equal(a1, a2)
    # stochastic predictions draw from the agent's own seeded generator
    obs = np.zeros(m1.obs_dim, np.float32)
    assert np.array_equal(m1.predict(obs, None, None, deterministic=False)[0],
                          m2.predict(obs, None, None, deterministic=False)[0])


@pytest.mark.parametrize(("agent", "match"), [
    ({"kp_speeed": 0.5}, r"unknown key\(s\) \['kp_speeed'\]"),
    ({"kp_speed": "high"}, r"agent.kp_speed: expected float"),
    ({"seq_len": 2.5}, r"agent.seq_len: expected int"),
    ({"ki_heading": -0.1}, r"agent.ki_heading: expected a value >= 0"),
    ({"anti_windup": "clamp"}, r"agent.anti_windup: expected one of conditional, back_calculation"),
    ({"seq_len": 5}, r"agent.seq_len: 5 does not divide n_steps 16"),
    ({"batch_seqs": 5}, r"agent.batch_seqs: 5 exceeds the rollout's 4 chunks"),
    ({"carrot_index": 3}, r"agent.carrot_index"),
    ({"cnn_channels": []}, r"agent.cnn_channels"),
    ({"action_adapter": "discrete"}, r"clppo_gic: cannot use a discrete action set"),
])
def test_bad_configuration_is_named(agent, match):
    with pytest.raises(ValueError, match=match):
        build(**agent)
