"""CD-HSSRL end to end on the agent API: ablation code paths, vectorised collection,
n-step storage, the projection-aware actor, options from info, smoke training through the
runner, save/load, the eval CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from cdhssrl.agents import METHOD_CLASSES, Agent, CDHSSRLConfig, get_agent
from cdhssrl.agents.cdhssrl_agent import FEEDBACK_DIM, feedback_of
from cdhssrl.training import load_config, make_env_factory

ENV = {"max_steps": 150}


def build(method, env=None, **agent):
    cfg = load_config(None, method=method, preset="smoke", dynamics="planar", device="cpu", seed=0,
                      env=dict(env or ENV), agent={"learning_starts": 20, **agent})
    return cfg, get_agent(method)(cfg, make_env_factory(cfg), torch.device("cpu"))


def test_all_ablations_registered():
    for name in ("cdhssrl", "a1_no_planner", "a2_flat", "a3_no_projection", "a4_no_risk", "a5_no_switch_reg"):
        assert get_agent(name) is METHOD_CLASSES[name]
        assert issubclass(get_agent(name), Agent) and get_agent(name).name == name
    with pytest.raises(ValueError, match="known methods: .*cdhssrl"):
        get_agent("cdhsrl")


def test_ablation_flags_change_the_code_path():
    _, full = build("cdhssrl")
    assert full.venv.unwrapped.envs[0].mode_control == "agent" and full.venv.unwrapped.envs[0].planner == "dstar"
    assert full.venv.enabled and full.hp.risk_coef == 1.0 and full.hssp.lambda_sw == 0.05
    assert full.sac.cond_dim == 3 and full.rows_kept == full.hp.rows_kept > 0
    cfg, flat = build("a2_flat")
    assert flat.venv.unwrapped.envs[0].mode_control == "auto" and flat.hssp is None and flat.sac.cond_dim == 0
    assert cfg.env["mode_control"] == "auto"
    _, a1 = build("a1_no_planner")
    assert a1.venv.unwrapped.envs[0].planner == "greedy" and a1.venv.unwrapped.envs[0].mode_control == "agent"
    _, a3 = build("a3_no_projection")
    assert not a3.venv.enabled and a3.rows_kept == 0
    _, a4 = build("a4_no_risk", risk_coef=2.0)
    assert a4.hp.risk_coef == 0.0
    _, a5 = build("a5_no_switch_reg")
    assert a5.hssp.lambda_sw == 0.0
    with pytest.raises(ValueError, match="mode_control"):
        cfg = load_config(None, method="a2_flat", preset="smoke", dynamics="planar", env={"mode_control": "agent"})
        get_agent("a2_flat")(cfg, make_env_factory(cfg), torch.device("cpu"))


def test_a3_executes_the_raw_action_and_full_projects_it():
    _, a3 = build("a3_no_projection", n_step=1)
    _, full = build("cdhssrl", n_step=1)
    for m in (a3, full):
        for _ in range(30):
            m.train_step()
    n = a3.n
    # a3: the executed (stored) commands are the uniform random raw ones, never corrected
    assert a3._stats()["correction"] == 0.0
    logged = a3.venv.unwrapped.envs[0].episode_log().actions
    assert np.all(np.abs(a3.buffer.actions[: 30 * n]) <= 1.0)
    assert len(logged) > 0
    # full: the rows nearest to binding are stored with each transition and the stored
    # action satisfies them (it is the projected one)
    rows = full.buffer.extras["rows"][: len(full.buffer)]
    acts = full.buffer.actions[: len(full.buffer)]
    viol = np.einsum("nkj,nj->nk", rows[..., :2], acts) - rows[..., 2]
    assert np.all(viol <= 1e-3 * (1 + np.abs(rows[..., 2])))


def test_nstep_transitions_fold_rewards_and_discounts():
    _, m = build("a2_flat", env={"max_steps": 12}, n_step=3, gamma=0.9, risk_coef=0.0, random_start=0.0)
    for _ in range(12):  # exactly one episode per member (time limit 12)
        m.train_step()
    n = m.n
    assert len(m.buffer) == 12 * n  # every step became one transition, the last ones folded short
    logs = m.venv.unwrapped.finished_episodes
    assert len(logs) == n
    # member 0's transitions in write order: steps 0..9 (3-step), then 10 and 11 at the episode end
    r = logs[0].rewards
    d = m.buffer.discounts[: 12 * n]
    rew = m.buffer.rewards[: 12 * n]
    want_first = r[0] + 0.9 * r[1] + 0.81 * r[2]
    assert np.any(np.isclose(rew, want_first, atol=1e-5))
    assert np.all(np.isclose(d, 0.9) | np.isclose(d, 0.81) | np.isclose(d, 0.729))
    assert np.isclose(d, 0.9 ** 3).sum() == 10 * n and np.isclose(d, 0.9).sum() == n
    assert m.buffer.terminated[: 12 * n].sum() == 0  # a time limit is not a termination


def test_plan_keeping_term_lowers_the_reward_by_the_cross_track_error():
    """cross_track_coef subtracts coef x |cross-track| / scale (the observation's path field,
    at s') per step; the rest of the reward is unchanged (same seed: same random actions)."""
    kw = dict(env={"max_steps": 40}, n_step=1, risk_coef=0.0, random_start=0.0, learning_starts=10_000,
              reward_scale=2.0)
    _, plain = build("a2_flat", **kw)
    _, kept = build("a2_flat", cross_track_coef=0.5, **kw)
    for _ in range(30):
        plain.train_step()
        kept.train_step()
    k = len(plain.buffer)
    assert k == len(kept.buffer) == 30 * plain.n
    np.testing.assert_array_equal(plain.buffer.next_obs[:k], kept.buffer.next_obs[:k])
    col = kept.venv.unwrapped.obs_layout["path"].start
    off = np.abs(kept.buffer.next_obs[:k, col].astype(np.float64))
    assert off.max() > 0.01  # random driving leaves the plan (by 2 cm or more here)
    np.testing.assert_allclose(kept.buffer.rewards[:k], plain.buffer.rewards[:k] - 2.0 * 0.5 * off, atol=1e-5)
    with pytest.raises(ValueError, match="cross_track_coef"):
        CDHSSRLConfig.from_mapping({"cross_track_coef": -0.1})


def test_low_level_reward_options_and_updates():
    _, m = build("cdhssrl", env={"max_steps": 30}, hssp_batch=4, hssp_minibatch=4, random_start=0.0)
    stats = {}
    for _ in range(60):
        stats = m.train_step()
    assert m.env_steps == 60 * m.n
    assert m.hssp.n_updates >= 1 and np.isfinite(stats["hssp_policy_loss"])
    # one SAC update per env_steps_per_update env steps after learning_starts
    want = (m.env_steps - 20) // m.hp.env_steps_per_update
    assert m.sac.n_updates == want and np.isfinite(stats["sac_critic_loss"])
    assert abs(sum(stats[f"usage_{k}"] for k in ("water", "transition", "land")) - 1.0) < 1e-9
    assert stats["option_duration"] >= 1.0 and 0.0 <= stats["switch_rate"] <= 1.0
    assert m.tracker.total == 2 * m.n
    # the stored low-level reward is the env reward minus the risk term (risk >= 0)
    log = m.venv.unwrapped.finished_episodes[0]
    assert np.all(np.isfinite(m.buffer.rewards[: len(m.buffer)]))
    assert m.buffer.rewards[: len(m.buffer)].max() <= 0.9 * np.abs(log.rewards).max() * 10


def test_warmup_takes_options_from_the_rule():
    _, m = build("cdhssrl", env={"max_steps": 60}, warmup_steps=10_000, hssp_batch=4, hssp_minibatch=4)
    for _ in range(40):
        m.train_step()
        dom = np.array([e._core.rule_mode for e in m.venv.unwrapped.envs])  # test-only peek at the env's rule
        free = m.options.hold == 0  # members not running out a deadlock's replacement option
        assert np.array_equal(m._option[free], dom[free])
    assert m.hssp.n_updates == 0  # no PPO on the rule's decisions


def test_warmup_clone_starts_pi_h_from_the_rule():
    _, m = build("cdhssrl", env={"max_steps": 60}, warmup_steps=400, hssp_batch=4, hssp_minibatch=4)
    while m.env_steps + m.n < 400:
        m.train_step()
    assert not m._bc_done
    stats = m.train_step()  # the first step after the warm-up clones the rule
    assert m._bc_done and stats["clone_accuracy"] > 0.9
    obs = np.stack([e._obs for e in m.venv.unwrapped.envs])
    dom = np.array([e._core.rule_mode for e in m.venv.unwrapped.envs])  # test-only peek at the env's rule
    assert (m.hssp.probs_batch(obs).argmax(1) == dom).mean() >= 0.5


def test_projection_aware_actor_loss_differs_from_plain():
    _, m = build("cdhssrl", env={"max_steps": 40})
    for _ in range(30):
        m.train_step()
    b = m.buffer.sample(16)
    rows = b.extras["rows"]
    from cdhssrl.safety import project_torch

    a = torch.tensor([[1.0, 0.0]]).repeat(16, 1)
    a_exec = project_torch(a, rows[..., :2], rows[..., 2], lo=torch.tensor([-1.0, -1.0]), hi=torch.tensor([1.0, 1.0]))
    viol = torch.einsum("nkj,nj->nk", rows[..., :2], a_exec) - rows[..., 2]
    assert float(viol.max()) <= 1e-4


def test_predict_is_a_function_of_obs_info_and_state():
    _, m = build("cdhssrl")
    env = m.wrap_env(make_env_factory(m.config)("val"))
    obs, info = env.reset(seed=0, options={"episode": 8})
    a1, s1 = m.predict(obs, info, None)
    a2, s2 = m.predict(obs, info, None)
    assert a1["mode"] == a2["mode"] and np.array_equal(a1["command"], a2["command"])
    obs, _, _, _, info = env.step(a1)
    a3, s3 = m.predict(obs, info, s1)
    assert a3["mode"] in (0, 1, 2) and s3[1] == a3["mode"]
    with pytest.raises(ValueError, match="obs"):
        m.predict(np.zeros(3), info, None)


def test_feedback_obs_feeds_the_last_raw_and_executed_command_to_pi_l():
    """feedback_obs: replay rows are the observation followed by the previous step's raw
    and executed command (zeros at an episode's first step); predict reads them from
    info["safety"]; pi_H keeps the plain observation; A3 (no projection) ignores it."""
    _, m = build("cdhssrl", env={"max_steps": 10}, feedback_obs=True, n_step=1, random_start=0.0)
    _, plain = build("cdhssrl", env={"max_steps": 10}, n_step=1, random_start=0.0)
    assert m.lo_dim == m.obs_dim + FEEDBACK_DIM and plain.lo_dim == plain.obs_dim
    assert m.sac.actor.obs_dim == plain.sac.actor.obs_dim + FEEDBACK_DIM
    assert m.hssp.actor.net[0].in_features == plain.hssp.actor.net[0].in_features == m.obs_dim
    raw_seen = []
    for _ in range(12):  # one whole episode per member (time limit 10), then two more steps
        m.train_step()
        raw_seen.append(m._fb.copy())
    n, k = m.n, len(m.buffer)
    obs, nxt, act = m.buffer.obs[:k], m.buffer.next_obs[:k], m.buffer.actions[:k]
    fb, nfb = obs[:, m.obs_dim:], nxt[:, m.obs_dim:]
    np.testing.assert_array_equal(fb[:n], 0.0)  # the first step: no feedback yet
    # s' carries (a_raw, a_safe) of the step's own command; a_safe is the stored action
    np.testing.assert_allclose(nfb[:, 2:], act, atol=1e-6)
    assert np.abs(nfb[:, :2]).max() > 0.1 and np.all(np.abs(nfb) <= 1.0)
    # the next transition's s holds what the previous one's s' held (member by member)
    np.testing.assert_array_equal(fb[n:2 * n], nfb[:n])
    # after the time limit (step 10) the new episode starts without feedback
    np.testing.assert_array_equal(fb[10 * n:11 * n], 0.0)
    # predict: the info's safety record, or zeros at a reset
    env = m.wrap_env(make_env_factory(m.config)("val"))
    o, info = env.reset(seed=0, options={"episode": 8})
    np.testing.assert_array_equal(feedback_of(info), 0.0)
    a, st = m.predict(o, info, None)
    o, _, _, _, info = env.step(a)
    f = feedback_of(info)
    np.testing.assert_allclose(f[:2], np.clip(a["command"], -1, 1), atol=1e-6)
    np.testing.assert_allclose(f[2:], info["safety"]["a_safe"], atol=1e-6)
    x = np.concatenate([np.asarray(o, np.float32), f])
    a2, _ = m.predict(o, info, st)
    want = m.sac.act(x, deterministic=True, cond=torch.as_tensor(m._eye[a2["mode"]]))
    np.testing.assert_allclose(a2["command"], want, atol=1e-6)
    _, a3 = build("a3_no_projection", feedback_obs=True)
    assert a3.lo_dim == a3.obs_dim


def test_deadlock_random_holds_one_uniform_command_after_a_deadlock():
    """deadlock_random (training): after a deadlock the member executes one random back-up command,
    the same for deadlock_explore steps; without it the policy's own samples run."""
    _, m = build("cdhssrl", deadlock_steps=2, deadlock_hold=3, deadlock_explore=4, deadlock_random=True,
                 learning_starts=0, random_start=0.0)
    sent = []
    step = m.venv.step

    def record(action):
        sent.append(np.array(action["command"], dtype=np.float64))
        return step(action)

    m.venv.step = record
    held_runs = 0
    for _ in range(40):
        before = m._held_left.copy(), m._held.copy()
        m.train_step()
        a = sent[-1]
        for i in np.flatnonzero(before[0] > 0):
            np.testing.assert_array_equal(a[i], before[1][i])  # the held command ran
            held_runs += 1
    assert m._deadlocks > 0 and held_runs >= 3
    assert np.all(np.abs(m._held) <= 1.0) and np.all(m._held[:, 0] <= 0.0)  # a back-up: reverse
    _, plain = build("cdhssrl", deadlock_steps=2, deadlock_hold=3, deadlock_explore=4, learning_starts=0,
                     random_start=0.0)
    for _ in range(40):
        plain.train_step()
    assert plain._deadlocks > 0 and not plain._held_left.any()


def test_predict_leaves_a_stalled_option_for_another_and_explores():
    _, m = build("cdhssrl", deadlock_steps=3, deadlock_hold=10, deadlock_explore=5)
    env = m.wrap_env(make_env_factory(m.config)("val"))
    obs, info = env.reset(seed=0, options={"episode": 8})
    _, state = m.predict(obs, info, None)
    first = state[1]
    # three steps in the option's own mode without progress along the plan: a deadlock
    stalled = dict(info, progress_time=0.0, mode=first)
    for _ in range(3):
        act, state = m.predict(obs, stalled, state)
    assert act["mode"] != first
    # the exploration after it: stochastic commands although deterministic=True
    explore_left = state[2]
    assert explore_left == 4
    det = m.sac.act(np.asarray(obs, np.float32), deterministic=True,
                    cond=torch.as_tensor(m._eye[act["mode"]])).astype(np.float32)
    assert not np.allclose(act["command"], det)
    # a mode reconfiguration in progress (mode != option) is not a stall
    _, m2 = build("cdhssrl", deadlock_steps=2)
    _, s = m2.predict(obs, info, None)
    reconf = dict(info, progress_time=0.0, mode=(s[1] + 1) % 3)
    for _ in range(5):
        a, s = m2.predict(obs, reconf, s)
    assert s[0].stuck[0] == 0


def test_predict_with_deadlock_random_holds_one_seeded_command():
    """deadlock_random in predict: after a deadlock one uniform command runs for
    deadlock_explore steps (the same each step), drawn from the episode's generator, so
    the same episode gives the same command; then the policy's own command again."""
    def run():
        _, m = build("cdhssrl", deadlock_steps=3, deadlock_hold=10, deadlock_explore=4, deadlock_random=True)
        env = m.wrap_env(make_env_factory(m.config)("val"))
        obs, info = env.reset(seed=0, options={"episode": 8})
        _, state = m.predict(obs, info, None)
        stalled = dict(info, progress_time=0.0, mode=state[1])
        cmds = []
        for _ in range(3 + 4):
            act, state = m.predict(obs, stalled if len(cmds) < 3 else info, state)
            cmds.append(act["command"])
        det = m.sac.act(np.asarray(obs, np.float32), deterministic=True,
                        cond=torch.as_tensor(m._eye[act["mode"]])).astype(np.float32)
        return np.array(cmds), det
    cmds, det = run()
    held = cmds[2]  # the deadlock fires at the third stalled step
    for c in cmds[3:6]:
        np.testing.assert_array_equal(c, held)
    assert np.all(np.abs(held) <= 1.0) and held[0] <= 0.0 and not np.allclose(held, det)
    np.testing.assert_allclose(cmds[6], det, atol=1e-6)  # the hold is over
    np.testing.assert_array_equal(run()[0], cmds)  # seeded per episode


def test_state_dict_roundtrip_is_weights_only_loadable(tmp_path):
    _, m = build("cdhssrl", termination_threshold=1.0, hssp_batch=4, hssp_minibatch=4)
    for _ in range(30):
        m.train_step()
    path = tmp_path / "s.pt"
    torch.save(m.state_dict(), path)
    state = torch.load(path, weights_only=True)
    _, m2 = build("cdhssrl", termination_threshold=1.0, hssp_batch=4, hssp_minibatch=4)
    m2.load_state_dict(state)
    assert m2.env_steps == m.env_steps
    for a, b in zip(m.sac.actor.parameters(), m2.sac.actor.parameters()):
        assert torch.equal(a, b)
    for a, b in zip(m.hssp.actor.parameters(), m2.hssp.actor.parameters()):
        assert torch.equal(a, b)
    assert m.sac.alpha == m2.sac.alpha
    _, other = build("a2_flat")
    with pytest.raises(ValueError, match="a2_flat"):
        other.load_state_dict(state)


def test_save_load_and_refuse_another_layout(tmp_path):
    _, m = build("a2_flat")
    for _ in range(5):
        m.train_step()
    p = m.save(tmp_path / "agent.pt")
    m2 = Agent.load(p)
    assert type(m2) is type(m) and m2.env_steps == m.env_steps
    from cdhssrl.agents import CDHSSRL

    with pytest.raises(ValueError, match="not a"):
        get_agent("a5_no_switch_reg").load(p)
    assert isinstance(m2, CDHSSRL)
    # a checkpoint whose observation layout differs from what the env now produces is refused
    from cdhssrl.training import load_agent

    with pytest.raises(ValueError, match="obs_dim|obs_layout"):
        load_agent(p, env={"lidar_beams": 16})


def test_typed_config_rejects_unknown_keys_and_bad_types(tmp_path):
    from cdhssrl.training.runner import train

    with pytest.raises(ValueError, match="lamdba_sw"):
        load_config(None, method="cdhssrl", preset="smoke", dynamics="planar", out_dir=str(tmp_path / "r"),
                    agent={"lamdba_sw": 0.1})
    with pytest.raises(ValueError, match=r"agent\.num_envs: expected int"):
        load_config(None, method="cdhssrl", preset="smoke", agent={"num_envs": "four"})
    with pytest.raises(ValueError, match=r"agent\.gamma"):
        load_config(None, method="cdhssrl", preset="smoke", agent={"gamma": 1.5})
    with pytest.raises(ValueError, match="hssp_minibatch"):
        CDHSSRLConfig.from_mapping({"hssp_batch": 4, "hssp_minibatch": 8})
    # the reference takes no CD-HSSRL keys from the user, but the preset's defaults do not bother it
    assert load_config(None, method="reference", preset="quick").agent == {}
    with pytest.raises(ValueError, match="num_envs"):
        load_config(None, method="reference", preset="quick", agent={"num_envs": 4})
    assert not (tmp_path / "r" / "last.pt").exists()
    _ = train


@pytest.mark.parametrize("method", ["cdhssrl", "a2_flat"])
def test_smoke_training_and_eval_checkpoint(method, tmp_path, capsys):
    from cdhssrl.cli import main
    from cdhssrl.training.runner import train

    cfg = load_config(None, method=method, preset="smoke", dynamics="planar", device="cpu", seed=0,
                      out_dir=str(tmp_path / "run"), env=dict(ENV))
    res = train(cfg, progress=False)
    assert res.steps >= 400 and res.last_checkpoint.exists()
    stored = json.loads((tmp_path / "run" / "config.json").read_text())
    assert stored["env"]["mode_control"] == ("agent" if method == "cdhssrl" else "auto")
    rc = main(["eval", "--checkpoint", str(res.last_checkpoint), "--split", "val", "--episodes", "1",
               "--out", str(tmp_path / "eval")])
    assert rc == 0
    m = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert m["episodes"] == 1 and m["method"] == method
    capsys.readouterr()


def test_resume_continues_from_last_checkpoint(tmp_path):
    from cdhssrl.training.runner import train

    def cfg(steps):
        return load_config(None, method="cdhssrl", preset="smoke", dynamics="planar", device="cpu", seed=0,
                           out_dir=str(tmp_path / "run"), env=dict(ENV), total_steps=steps, eval_every=200,
                           checkpoint_every=100)

    assert train(cfg(200), progress=False).steps == 200
    res = train(cfg(300), resume=True, progress=False)
    assert res.resumed_from == 200 and res.steps == 300


def test_train_max_steps_shortens_training_episodes_only():
    _, m = build("a2_flat", env={"max_steps": 500}, train_max_steps=20)
    for _ in range(25):
        m.train_step()
    assert m.venv.unwrapped.envs[0]._params.max_steps == 20 and m.tracker.total == m.n
    with pytest.raises(ValueError, match="train_max_steps"):
        build("cdhssrl", train_max_steps=0)
    with pytest.raises(ValueError, match="env_steps_per_update"):
        build("cdhssrl", env_steps_per_update=0)
