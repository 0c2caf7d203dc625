"""IPPO (``ippo``): its configuration checks, the network wiring (attention over the
lidar slice of the observation layout, LSTM 128), the recurrent collection (the LSTM state
carried between steps and zeroed at episode starts, time-limit bootstrapping), the PPO
updates, ``predict``'s state, save/load round trips, refusal of other methods'
checkpoints and seeded determinism. The attention block itself is tested in
test_rl_encoders.py (equal to torch's multi-head attention, order only through the
position embedding), the chunked BPTT in test_rl_recurrent_ppo.py."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cdhssrl.agents import IPPO, Agent, IPPOConfig, get_agent
from cdhssrl.rl.encoders import SectorAttention, SplitEncoder
from cdhssrl.training import load_config, make_env_factory

#: Short rollouts so that updates and episode boundaries happen within a few dozen steps.
SMALL = {"n_steps": 16, "seq_len": 16, "batch_seqs": 2, "n_epochs": 2}


def build(seed=0, env=None, **agent):
    cfg = load_config(None, method="ippo", preset="smoke", dynamics="planar", device="cpu", seed=seed,
                      env=dict(env or {"max_steps": 150}), agent={**SMALL, **agent})
    return get_agent("ippo")(cfg, make_env_factory(cfg), torch.device("cpu"))


def _record(m):
    """Keeps every StepBatch the agent observes (``m.seen``)."""
    m.seen = []
    orig = m.observe

    def observe(step):
        m.seen.append(step)
        return orig(step)

    m.observe = observe
    return m


def test_registered_with_the_reference_sizes_and_quick_preset_keys():
    assert get_agent("ippo") is IPPO and IPPO.name == "ippo"
    hp = IPPOConfig()
    assert hp.lstm_hidden == 128 and 16 <= hp.seq_len <= 32 and hp.n_steps % hp.seq_len == 0  # REFERENCE.md
    cfg = load_config(None, method="ippo", preset="quick")
    # the quick preset's shared collection keys apply, its SAC-sized keys do not exist here
    assert cfg.agent == {"num_envs": 16, "train_max_steps": 1500, "random_start": 0.5, "gamma": 0.995, "lr": 3e-4}


@pytest.mark.parametrize("bad, match", [
    ({"lstm_size": 64}, r"unknown key\(s\) \['lstm_size'\]"),
    ({"n_steps": 24}, r"agent.seq_len: 16 does not divide n_steps 24"),
    ({"batch_seqs": 5}, r"agent.batch_seqs: 5 exceeds the rollout.s 4 chunks"),
    ({"d_model": 30}, r"agent.n_heads: 4 does not divide d_model 30"),
    ({"gae_lambda": 1.5}, r"agent.gae_lambda"),
    ({"clip_range": 0.0}, r"agent.clip_range"),
    ({"target_kl": -0.01}, r"agent.target_kl"),
    ({"head_hidden": []}, r"agent.head_hidden"),
    ({"lstm_hidden": "128"}, r"agent.lstm_hidden: expected int"),
    ({"n_sectors": 5}, r"agent.n_sectors: 5 does not divide the lidar's 32 beams"),
    ({"action_adapter": "discrete"}, r"ippo: cannot use a discrete action set"),
])
def test_bad_configuration_names_the_key(bad, match):
    with pytest.raises(ValueError, match=match):
        build(num_envs=4, **bad)


def test_attention_reads_exactly_the_lidar_slice_of_the_layout():
    m = build()
    lidar = m.obs_layout["lidar"]
    enc = m.model.encoder
    assert isinstance(enc, SplitEncoder) and isinstance(enc.encoder, SectorAttention)
    assert (enc.start, enc.stop) == (lidar.start, lidar.stop) == (0, 32)
    att = enc.encoder
    assert (att.n_sectors, att.features) == (8, 4) and m.model.lstm.hidden_size == 128
    d = att.out_dim
    x = torch.rand(3, m.obs_dim, generator=torch.Generator().manual_seed(1))
    base = enc(x).detach()
    assert base.shape == (3, d + m.obs_dim - 32)
    y = x.clone()
    y[:, 5] += 0.5  # a beam: the attention features change, the passed-through rest does not
    out = enc(y).detach()
    assert not torch.allclose(out[:, :d], base[:, :d]) and torch.equal(out[:, d:], base[:, d:])
    y = x.clone()
    y[:, 40] += 0.5  # a waypoint entry: passed through unchanged, attention features untouched
    out = enc(y).detach()
    assert torch.equal(out[:, :d], base[:, :d])
    assert torch.allclose(out[:, d + 40 - 32], base[:, d + 40 - 32] + 0.5)


def test_collection_carries_the_lstm_state_and_zeroes_it_at_episode_starts():
    # 12-step training episodes inside a 32-step rollout: every member starts a new one mid-rollout
    m = _record(build(env={"max_steps": 150}, train_max_steps=12, random_start=0.0, n_steps=32))
    for _ in range(31):  # one step short of the update: the buffer holds the rollout so far
        m.train_step()
    buf, T = m.buffer, m.buffer.pos
    assert T == 31 and m.updates == 0
    done = np.stack([s.terminated | s.truncated for s in m.seen]).astype(np.float32)
    assert done[:-1].any(axis=0).all()  # each member has an episode boundary inside
    starts = buf.episode_starts[:T]
    assert np.all(starts[0] == 1) and np.array_equal(starts[1:], done[:-1])
    # re-running the stored observations from zeros with the stored starts reproduces the
    # collected log-probs and values, so collection reset the state exactly at the starts
    obs = torch.as_tensor(buf.obs[:T])
    st = torch.as_tensor(starts)
    acts = torch.as_tensor(buf.actions[:T])
    with torch.no_grad():
        logp, _, v = m.model.evaluate_sequence(obs, acts, st, m.model.initial_state(m.n))
    assert np.allclose(logp.numpy(), buf.log_probs[:T], atol=1e-4)
    assert np.allclose(v.numpy(), buf.values[:T], atol=1e-4)
    # the stored state fed at each step is the state after the previous step (not yet zeroed)
    with torch.no_grad():
        h, (hT, _) = m.model.features(obs[:5], m.model.initial_state(m.n), st[:5])
    assert np.allclose(buf.h[5], hT.numpy(), atol=1e-5) and np.abs(buf.h[5]).max() > 0
    # without the resets the same sequence gives other log-probs after the boundaries
    with torch.no_grad():
        logp0, _, _ = m.model.evaluate_sequence(obs, acts, torch.zeros_like(st), m.model.initial_state(m.n))
    after = starts[1:].astype(bool)
    assert not np.allclose(logp0.numpy()[1:][after], buf.log_probs[1:T][after], atol=1e-4)


def test_a_time_limit_bootstraps_from_the_true_last_observation():
    m = _record(build(train_max_steps=10, random_start=0.0, n_steps=32))
    for _ in range(20):
        m.train_step()
    buf = m.buffer
    raw = np.stack([s.reward for s in m.seen]).astype(np.float32)
    trunc = np.stack([s.truncated & ~s.terminated for s in m.seen])
    assert trunc.any() and not trunc.all()
    assert np.allclose(buf.rewards[:20][~trunc], raw[~trunc], atol=1e-6)
    t, n = map(int, np.argwhere(trunc)[0])
    real = torch.as_tensor(m.seen[t].real_next[n:n + 1])
    state = (torch.as_tensor(buf.h[t + 1][:, n:n + 1]), torch.as_tensor(buf.c[t + 1][:, n:n + 1]))
    with torch.no_grad():
        v_final = float(m.model.value(real, state, torch.zeros(1))[0])
    assert buf.rewards[t, n] == pytest.approx(raw[t, n] + m.hp.gamma * v_final, abs=1e-5)
    assert not np.allclose(real.numpy()[0], m.seen[t].next_obs[n])  # the autoreset's first obs differs


def test_an_update_every_n_steps_changes_the_network():
    m = build()
    before = [p.detach().clone() for p in m.model.parameters()]
    for _ in range(15):
        stats = m.train_step()
    assert m.updates == 0 and np.isnan(stats["ppo_policy_loss"])
    stats = m.train_step()  # the 16th vector step completes the rollout
    assert m.updates == 1 and stats["ppo_updates"] == 1.0 and m.buffer.pos == 0
    assert all(np.isfinite(stats[f"ppo_{k}"]) for k in ("policy_loss", "value_loss", "entropy", "approx_kl"))
    assert any(not torch.equal(a, b) for a, b in zip(before, m.model.parameters()))


def test_predict_carries_the_state_and_none_starts_an_episode():
    m = build()
    m.learn(64)
    env = m.wrap_env(make_env_factory(m.config)("val"))
    obs, info = env.reset(seed=0, options={"episode": 3})
    a0, st = m.predict(obs, info, None)
    zeros = tuple(np.zeros((1, 1, 128), np.float32) for _ in range(2))
    assert np.array_equal(a0, m.predict(obs, info, zeros)[0])  # None is the zero state
    assert st[0].shape == (1, 1, 128) and np.abs(st[0]).max() > 0
    for _ in range(10):
        obs, _, _, _, info = env.step(a0)
        a0, st = m.predict(obs, info, st)
    # the same observation with the carried state and at an episode's start: other commands
    carried, _ = m.predict(obs, info, st)
    fresh, _ = m.predict(obs, info, None)
    assert not np.allclose(carried, fresh, atol=1e-6)
    assert carried.shape == (2,) and np.all(np.abs(carried) <= 1.0)
    with pytest.raises(ValueError, match="state"):
        m.predict(obs, info, (np.zeros((1, 1, 64)), np.zeros((1, 1, 64))))
    with pytest.raises(ValueError, match="state"):
        m.predict(obs, info, "bad")
    with pytest.raises(ValueError, match="obs"):
        m.predict(np.zeros(5), info, None)


def test_save_load_gives_identical_deterministic_predictions_and_refuses_other_methods(tmp_path):
    m = build()
    m.learn(130)  # two updates of 4 members x 16 steps
    p = m.save(tmp_path / "ippo.pt")
    m2 = IPPO.load(p)
    assert m2.env_steps == m.env_steps and m2.updates == m.updates == 2
    assert m2.config.agent == m.config.agent
    env = m.wrap_env(make_env_factory(m.config)("val"))
    obs, info = env.reset(seed=0, options={"episode": 4})
    st = st2 = None
    for _ in range(20):
        a, st = m.predict(obs, info, st)
        a2, st2 = m2.predict(obs, info, st2)
        assert np.array_equal(a, a2) and np.array_equal(st[0], st2[0]) and np.array_equal(st[1], st2[1])
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            break
    # another method's checkpoint or state is refused
    cfg = load_config(None, method="ddqn", preset="smoke", dynamics="planar", device="cpu",
                      agent={"learning_starts": 20})
    other = get_agent("ddqn")(cfg, make_env_factory(cfg), torch.device("cpu"))
    q = other.save(tmp_path / "ddqn.pt")
    with pytest.raises(ValueError, match="not a IPPO"):
        IPPO.load(q)
    with pytest.raises(ValueError, match=r"checkpoint: holds 'ddqn', this method is 'ippo'"):
        m.load_state_dict(other.state_dict())
    with pytest.raises(ValueError, match=r"holds 'ippo'"):
        other.load_state_dict(m.state_dict())
    assert isinstance(Agent.load(p), IPPO)


def test_same_seed_same_run_other_seed_other_run():
    def run(seed):
        m = build(seed=seed)
        m.learn(70)  # past one update (64 env steps)
        return m

    a, b, c = run(0), run(0), run(1)
    assert a.updates == b.updates == 1
    for pa, pb in zip(a.model.parameters(), b.model.parameters()):
        assert torch.equal(pa, pb)
    assert np.array_equal(a.buffer.actions[:a.buffer.pos], b.buffer.actions[:b.buffer.pos])
    assert any(not torch.equal(pa, pc) for pa, pc in zip(a.model.parameters(), c.model.parameters()))
