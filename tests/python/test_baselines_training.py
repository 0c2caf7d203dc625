"""The baselines on the agent API: construction checks (action kinds, mode control),
the shared flat collection (masks in infos, rule-based mode switch), each method's
training-time part (HEA-PPO's PPO updates, IMTCMO's relaxation, BarrierNet's rows,
pH-DRL's subgoal argmax and hindsight relabelling), learn/predict/save/load round trips, refusal of another
method's checkpoint, and ``cdhssrl train --method NAME`` / ``eval --checkpoint`` at the
smoke preset."""

from __future__ import annotations

import json
from typing import ClassVar

import numpy as np
import pytest
import torch

from cdhssrl.agents import BASELINES, Agent, FlatAgent, FlatConfig, get_agent, register_agent
from cdhssrl.training import load_config, make_env_factory

ENV = {"max_steps": 150}
#: Small settings per method so that every distinctive part runs within a few hundred steps.
SMALL = {
    "hea_ppo": {"population": 8, "generations": 5, "hh_runs_per_update": 2, "hh_minibatch": 5},
    "imtcmo": {"population": 8, "generations": 6},
    "barriernet": {"learning_starts": 20},
    "ph_drl": {"learning_starts": 20, "hl_batch": 4, "subgoal_every": 10},
    "ddqn": {"learning_starts": 20},
    "rlca": {"learning_starts": 20},
    "apf_d3qnper": {"learning_starts": 20, "history": 4},
    "apf_dqn": {"learning_starts": 20},
    "mp_dql": {"learning_starts": 20, "batch_size": 16},
    "morl": {"learning_starts": 20},
    "i_ddpg": {"learning_starts": 20},
    "ippo": {"n_steps": 16, "batch_seqs": 2, "n_epochs": 2},
    "clppo_gic": {"n_steps": 16, "seq_len": 8, "batch_seqs": 4},
}


def build(method, env=None, **agent):
    cfg = load_config(None, method=method, preset="smoke", dynamics="planar", device="cpu", seed=0,
                      env=dict(env or ENV), agent={**SMALL.get(method, {}), **agent})
    return cfg, get_agent(method)(cfg, make_env_factory(cfg), torch.device("cpu"))


class _DiscreteOnly(FlatAgent):
    """A stand-in for a value-based method: it can only use the discrete adapter."""

    config_cls = FlatConfig
    supported_actions: ClassVar[tuple[str, ...]] = ("discrete",)

    def __init__(self, *args):
        super().__init__(*args)
        self.seen_masks, self.steps_seen = [], []

    def act_batch(self, obs, infos):
        mask = infos["action_mask"]
        self.seen_masks.append(mask.copy())
        return np.array([int(np.flatnonzero(m)[-1]) for m in mask])  # the last allowed pair

    def observe(self, step):
        self.steps_seen.append(step)
        return {}

    def predict(self, obs, info=None, state=None, deterministic=True):
        m = self.mask_of(info)
        return self.to_command(int(np.flatnonzero(m)[-1])), None


register_agent("test_discrete_only", _DiscreteOnly, overwrite=True)


def test_baselines_registered_and_unknown_names_list_them():
    for name in BASELINES:
        assert get_agent(name).name == name and issubclass(get_agent(name), Agent)
    with pytest.raises(ValueError, match=r"known methods: .*barriernet.*hea_ppo.*imtcmo.*ph_drl"):
        get_agent("barrier_net")
    with pytest.raises(ValueError, match="known methods"):
        load_config(None, method="hea-ppo", preset="smoke")


def test_a_method_given_an_action_space_it_cannot_use_fails_at_construction():
    with pytest.raises(ValueError, match=r"barriernet: cannot use a discrete action set \(agent.action_adapter"):
        build("barriernet", action_adapter="discrete")
    with pytest.raises(ValueError, match=r"test_discrete_only: cannot use the continuous .*action_adapter 'discrete'"):
        build("test_discrete_only")
    with pytest.raises(ValueError, match="action_adapter: expected 'none' or 'discrete'"):
        build("ph_drl", action_adapter="grid")
    # flat methods use the environment's rule-based mode switch
    cfg = load_config(None, method="ph_drl", preset="smoke", dynamics="planar", env={"mode_control": "agent"})
    with pytest.raises(ValueError, match=r"env.mode_control: ph_drl is a flat method"):
        get_agent("ph_drl")(cfg, make_env_factory(cfg), torch.device("cpu"))


def test_flat_collection_masks_the_pairs_the_rows_forbid():
    _, m = build("test_discrete_only", env={"max_steps": 60}, action_adapter="discrete", n_v=3, n_omega=3,
                 v_min=-1.0, num_envs=2)
    assert m.venv.unwrapped.envs[0].mode_control == "auto"  # the rule-based mode switch
    for _ in range(5):
        m.train_step()
    assert len(m.seen_masks) == 5 and m.seen_masks[0].shape == (2, 9)
    # the masks handed to act_batch are those of the members' states at that moment
    A, b, _, count = m.current_rows()
    assert np.array_equal(m._infos["action_mask"], m.actions.masks(A, b, count))
    step = m.steps_seen[-1]
    assert step.action.shape == (2,) and np.allclose(step.a_exec, m.actions.command(step.action))
    assert m.env_steps == 10
    # evaluation sees the same masks through wrap_env
    env = m.wrap_env(make_env_factory(m.config)("val"))
    obs, info = env.reset(seed=0, options={"episode": 2})
    assert info["action_mask"].shape == (9,)
    a, _ = m.predict(obs, info)
    assert a.shape == (2,)
    with pytest.raises(ValueError, match="action_mask"):
        m.predict(obs, {})


def test_optional_safety_projection_executes_the_projected_commands():
    from cdhssrl.safety import SafetyProjection, SafetyProjectionVec

    _, m = build("test_discrete_only", env={"max_steps": 60}, action_adapter="discrete", num_envs=2,
                 safety_projection=True)
    assert isinstance(m.venv, SafetyProjectionVec) and m.venv.enabled
    for _ in range(3):
        m.train_step()
    step = m.steps_seen[-1]
    assert np.array_equal(step.a_exec, step.infos["safety_a_safe"].astype(np.float32))
    env = m.wrap_env(make_env_factory(m.config)("val"))
    assert isinstance(env.env, SafetyProjection)  # the projection inside, the mask wrapper outside
    _, plain = build("test_discrete_only", action_adapter="discrete", num_envs=2)
    assert not isinstance(plain.venv, SafetyProjectionVec)


def test_hea_ppo_plans_per_episode_and_updates_the_hyper_heuristic():
    _, m = build("hea_ppo", env={"max_steps": 30}, random_start=0.0)
    before = [p.detach().clone() for p in m.hh_actor.parameters()]
    for _ in range(35):  # every member finishes one episode: 2 plans each, 8 runs of 5 generations
        m.train_step()
    assert m.hh_updates >= 3  # one update per 2 planning runs
    assert any(not torch.equal(a, b) for a, b in zip(before, m.hh_actor.parameters()))
    assert m.op_counts.sum() >= 8 * 5
    # the tracked path starts at the robot and ends at the goal
    env = m.members[0]
    path = m._trackers[0]._plan
    assert np.allclose(path[-1], env.spec_.goal)
    x, y, _ = env.robot_pose
    assert np.hypot(*(path[0] - np.array([x, y]))) < 3.0  # planned at the episode's start


def test_imtcmo_relaxation_shrinks_and_the_plan_keeps_the_endpoints():
    _, m = build("imtcmo", generations=8)
    assert not m.trainable
    env = m.wrap_env(make_env_factory(m.config)("val"))
    env.reset(seed=0, options={"episode": 1})
    pb = m.problem(env)
    path = m.plan(pb, np.random.default_rng(0), learn=False)
    eps = np.asarray(m.eps_history)
    assert len(eps) == 8 and np.all(np.diff(eps) <= 0) and eps[-1] < eps[0]
    assert np.allclose(path[0], pb.start) and np.allclose(path[-1], pb.goal)
    # the chosen path is no worse on violation than the straight line it started from
    line = np.stack([pb.start + t * (pb.goal - pb.start) for t in np.linspace(0, 1, m.hp.n_waypoints)])[None]
    assert pb.total_violation(pb.evaluate(path[None])[1])[0] <= pb.total_violation(pb.evaluate(line)[1])[0] + 1e-9


def test_barriernet_executes_the_qp_of_its_rows_and_learns_through_it():
    _, m = build("barriernet", env={"max_steps": 60})
    for _ in range(40):
        m.train_step()
    assert m.sac.n_updates == (m.env_steps - 20) // m.hp.env_steps_per_update
    n = len(m.buffer)
    rows, acts = m.buffer.extras["rows"][:n], m.buffer.actions[:n]
    gains = 0.5 * m.hp.gain_max * (m.buffer.extras["out"][:n, 2:] + 1.0)
    assert np.all(gains > 0) and np.all(gains < m.hp.gain_max)
    # the executed command meets the rows with their gains where they were feasible
    from cdhssrl.agents.barriernet import _SLOT

    kinds = m.buffer.extras["kinds"][:n].astype(np.int64)
    g1 = np.concatenate([gains, np.ones((n, 1))], 1)
    scale = np.take_along_axis(g1, _SLOT[kinds], 1)
    viol = np.einsum("nkj,nj->nk", rows[..., :2], acts) - rows[..., 2] * scale
    ok = np.abs(acts).sum(1) > 0  # (0, 0) is the fallback of contradictory rows
    assert np.all(viol[ok] <= 1e-3 * (1 + np.abs(rows[ok][..., 2])))
    stats = m.train_step()
    assert all(0 < stats[f"gain_{k}"] < 4 for k in ("obstacle", "shore"))


def test_ph_drl_picks_the_argmax_value_subgoal():
    _, m = build("ph_drl")
    env = m.wrap_env(make_env_factory(m.config)("val"))
    obs, info = env.reset(seed=0, options={"episode": 4})
    cands = m.candidates(obs[None])[0]
    target = cands[len(cands) // 2 + 1]

    class _Known(torch.nn.Module):  # Q_H(s, g) = -|g - target|^2: the best is the target
        def forward(self, x):
            g = x[..., -2:] * m.wp_scale
            return -(g - torch.as_tensor(target, dtype=x.dtype)).pow(2).sum(-1, keepdim=True)

    m.q_high = _Known()
    _, state = m.predict(obs, info, None)
    slot, off = state[0], state[1]
    assert slot * len(m.offsets) + off == len(cands) // 2 + 1
    # and in training: the members' chosen subgoals are their argmax candidates (epsilon 0)
    m.hp.hl_epsilon = 0.0
    m._reset()
    c = m.candidates(m._obs)
    v = m.candidate_values(m._obs, c)
    assert np.array_equal(m._slot * len(m.offsets) + m._off, v.argmax(1))


def test_ph_drl_learns_both_levels():
    _, m = build("ph_drl", env={"max_steps": 40})
    for _ in range(60):
        stats = m.train_step()
    assert m.sac.n_updates > 0 and stats["hl_updates"] > 0 and np.isfinite(stats["hl_loss"])
    n = len(m.buffer)
    assert np.abs(m.buffer.extras["cond"][:n]).max() > 0  # the low level is conditioned on subgoals


def test_ph_drl_pose_frame_matches_the_observation():
    """info["pose"] put through to_body gives the goal's bearing the observation reports."""
    from cdhssrl.agents.ph_drl import to_body

    env = make_env_factory(build("ph_drl")[0])("val")
    obs, info = env.reset(seed=0, options={"episode": 3})
    sl = env.unwrapped.obs_layout["goal"]
    goal = np.asarray(env.unwrapped.spec_.goal, dtype=np.float64)[None]
    for t in range(12):
        b = to_body(np.asarray(info["pose"])[None], goal)[0]
        assert np.allclose(obs[sl][1:], b / np.linalg.norm(b), atol=1e-5), t  # (cos, sin) of the bearing
        obs, _, _, _, info = env.step(np.array([0.6, 0.5 if t < 6 else -0.7], np.float32))


class _Recorder:
    """Stands in for a buffer: forwards ``add`` and remembers the rows each call wrote."""

    def __init__(self, buffer):
        self.buffer, self.rows = buffer, []

    def add(self, obs, *args, **kw):
        start = self.buffer.pos
        self.buffer.add(obs, *args, **kw)
        self.rows.extend((start + np.arange(len(obs))) % self.buffer.capacity)

    def __getattr__(self, name):
        return getattr(self.buffer, name)


def _run_recording(m, steps):
    """Trains ``m`` ``steps`` vector steps; returns per member the steps' (obs, pose after,
    done, a new subgoal chosen after it: a segment's end, the pose the next step starts
    from) with the reset poses first, and the calls of ``relabel_segment``."""
    import cdhssrl.agents.ph_drl as ph

    calls, chosen = [], []
    orig_rel, orig_choose = ph.relabel_segment, m._choose

    def relabel(*a, **kw):
        out = orig_rel(*a, **kw)
        calls.append((len(chosen), a, out))
        return out

    def choose(idx, *a):
        chosen[-1].update(int(i) for i in idx)
        return orig_choose(idx, *a)

    m._choose = choose
    recs = [[] for _ in range(m.n)]
    ph.relabel_segment = relabel
    try:
        chosen.append(set())  # the initial reset's choices
        m._reset()
        starts = np.asarray(m._infos["pose"]).copy()
        for _ in range(steps):
            chosen.append(set())
            obs = m._obs.copy()
            m.train_step()
            infos = m._infos
            done = np.zeros(m.n, bool) if "final_info" not in infos else infos["_final_info"]
            for i in range(m.n):
                pose = infos["final_info"]["pose"][i] if done[i] else infos["pose"][i]
                recs[i].append((obs[i], np.asarray(pose), bool(done[i]), i in chosen[-1],
                                np.asarray(infos["pose"][i])))
    finally:
        ph.relabel_segment = orig_rel
    return starts, recs, calls


def test_ph_drl_relabels_with_positions_reached_later_in_the_same_segment():
    _, m = build("ph_drl", env={"max_steps": 25}, subgoal_every=7, her_k=3)
    assert m.hp.her_k == 3
    starts, recs, calls = _run_recording(m, 60)
    assert len(calls) > 20
    n_done = sum(r[2] for rec in recs for r in rec)
    assert n_done >= 4  # episode ends happened
    covered = 0
    for n_chosen, (o, _a, _r, _d, _no, poses), rel in calls:
        L, end = len(o), n_chosen - 1  # relabelled during vector step end - 1 (0-based)
        s = end - L
        # the member whose steps s .. end - 1 these are (by the observations)
        found = [i for i in range(m.n) if s >= 0 and all(np.array_equal(recs[i][s + t][0], o[t]) for t in range(L))]
        assert len(found) == 1
        i = found[0]
        seg = recs[i][s:end]
        # the segment runs from just after a subgoal choice to the next one: no subgoal change
        # inside, and an episode end only at its last step
        assert seg[-1][3] and not any(r[3] for r in seg[:-1])
        assert s == 0 or recs[i][s - 1][3]
        assert not any(r[2] for r in seg[:-1])
        # the poses: where step s started (after the step before, or the new episode's start), then after each
        np.testing.assert_array_equal(poses[0], starts[i] if s == 0 else recs[i][s - 1][4])
        np.testing.assert_array_equal(poses[1:], [r[1] for r in seg])
        assert s == 0 or not recs[i][s - 1][2] or not np.array_equal(poses[0], recs[i][s - 1][1])
        after = np.array([r[1][:2] for r in seg])
        for j in range(len(rel["goals"])):
            t = rel["source"][j]
            hits = np.flatnonzero(np.all(after == rel["goals"][j], axis=1))
            assert hits.size and hits.max() >= t  # a position reached at or after step t, in the segment
        covered += L
    assert m._her_added == 3 * covered


def test_ph_drl_a_reached_subgoal_ends_the_low_levels_bootstrap():
    """A real transition whose subgoal is reached is stored terminal: the low level's value
    does not bootstrap past the end of its option (with the finished subgoal it grew
    without bound, reach_bonus at every step of hovering)."""
    def run(radius):
        _, m = build("ph_drl", env={"max_steps": 25}, subgoal_every=7, her_k=0, learning_starts=100_000,
                     reach_radius=radius)
        for _ in range(30):
            m.train_step()
        return m.buffer.terminated[:len(m.buffer)]

    term_all = run(1e3)  # every subgoal is reached by the first step
    assert len(term_all) > 100 and np.all(term_all == 1.0)
    term = run(1e-3)  # none is: only the episode's terminations and vanished subgoals end a window
    assert len(term) > 100 and 0.0 < np.mean(term == 0.0)


def test_ph_drl_her_k_0_stores_exactly_the_real_transitions():
    def run(k):
        _, m = build("ph_drl", env={"max_steps": 25}, subgoal_every=7, her_k=k, learning_starts=100_000)
        rec = _Recorder(m.buffer)
        m.nstep.buffer = rec  # the real (n-step) transitions go through the writer
        for _ in range(50):
            m.train_step()
        return m, np.array(rec.rows, dtype=np.int64)

    m0, rows0 = run(0)
    m4, rows4 = run(4)
    b0, b4 = m0.buffer, m4.buffer
    assert len(b0) == len(rows0) > 100 and m0._her_added == 0 and np.array_equal(rows0, np.arange(len(b0)))
    # the same (random-action) run with relabelling: its real rows are those of her_k = 0, the rest 4 copies
    assert len(rows4) == len(rows0) and len(b4) == len(rows4) + m4._her_added and m4._her_added > 0
    assert m4._her_added % 4 == 0
    for name in ("obs", "actions", "rewards", "next_obs", "terminated", "discounts"):
        np.testing.assert_array_equal(getattr(b4, name)[rows4], getattr(b0, name)[:len(b0)], err_msg=name)
    for name in ("cond", "next_cond"):
        np.testing.assert_array_equal(b4.extras[name][rows4], b0.extras[name][:len(b0)], err_msg=name)
    with pytest.raises(ValueError, match="agent.her_k"):
        build("ph_drl", her_k=-1)
    with pytest.raises(ValueError, match="agent.her_k"):
        build("ph_drl", her_k=1.5)


def test_ph_drl_hindsight_is_deterministic_and_checkpointed(tmp_path):
    def run():
        _, m = build("ph_drl", env={"max_steps": 25}, subgoal_every=7)
        for _ in range(50):
            m.train_step()
        return m

    a, b = run(), run()
    assert a.hp.her_k == 4 and a._her_added > 0 and a.sac.n_updates > 0  # on by default, learning from it
    n = len(a.buffer)
    assert len(b.buffer) == n
    for name in ("obs", "actions", "rewards", "next_obs", "discounts"):
        np.testing.assert_array_equal(getattr(a.buffer, name)[:n], getattr(b.buffer, name)[:n], err_msg=name)
    np.testing.assert_array_equal(a.buffer.extras["cond"][:n], b.buffer.extras["cond"][:n])
    for pa, pb in zip(a.sac.state_dict()["actor"].values(), b.sac.state_dict()["actor"].values()):
        assert torch.equal(pa, pb)
    m2 = Agent.load(a.save(tmp_path / "agent.pt"))
    assert m2.hp.her_k == 4 and m2.her_rng.bit_generator.state == a.her_rng.bit_generator.state


@pytest.mark.parametrize("method", BASELINES)
def test_learn_predict_save_load_round_trip(method, tmp_path):
    _, m = build(method)
    m.learn(120)
    assert m.env_steps >= (120 if m.trainable else 0)
    p = m.save(tmp_path / "agent.pt")
    m2 = Agent.load(p)
    assert type(m2) is type(m) and m2.env_steps == m.env_steps
    env = m.wrap_env(make_env_factory(m.config)("val"))
    env2 = m2.wrap_env(make_env_factory(m2.config)("val"))
    obs, info = env.reset(seed=0, options={"episode": 5})
    obs2, info2 = env2.reset(seed=0, options={"episode": 5})
    m.bind(env)
    m2.bind(env2)
    st = st2 = None
    for _ in range(3):
        a, st = m.predict(obs, info, st)
        a2, st2 = m2.predict(obs2, info2, st2)
        assert np.allclose(a, a2)  # the loaded agent acts as the saved one
        obs, _, _, _, info = env.step(a)
        obs2, _, _, _, info2 = env2.step(a2)
    other = "ph_drl" if method != "ph_drl" else "barriernet"
    with pytest.raises(ValueError, match="not a"):
        get_agent(other).load(p)
    _, o = build(other)
    with pytest.raises(ValueError, match=method):
        o.load_state_dict(m.state_dict())
    with pytest.raises(ValueError, match="obs"):
        m.predict(np.zeros(3), info, None)


def test_resume_continues_a_baseline_run(tmp_path):
    from cdhssrl.training.runner import train

    def cfg(steps):
        return load_config(None, method="barriernet", preset="smoke", dynamics="planar", device="cpu", seed=0,
                           out_dir=str(tmp_path / "run"), env=dict(ENV), agent=dict(SMALL["barriernet"]),
                           total_steps=steps, eval_every=200, checkpoint_every=100, eval_episodes=1)

    assert train(cfg(200), progress=False).steps == 200
    res = train(cfg(300), resume=True, progress=False)
    assert res.resumed_from == 200 and res.steps == 300


@pytest.mark.parametrize("method", BASELINES)
def test_cli_train_and_eval_at_the_smoke_preset(method, tmp_path, capsys):
    from cdhssrl.cli import main

    out = tmp_path / "run"
    conf = tmp_path / "c.json"
    conf.write_text(json.dumps({"env": ENV, "agent": SMALL[method]}))
    args = ["train", "--config", str(conf), "--method", method, "--preset", "smoke", "--dynamics", "planar",
            "--seed", "0", "--device", "cpu", "--quiet", "--out", str(out)]
    assert main(args) == 0
    ckpt = out / "last.pt"
    assert ckpt.exists()
    rc = main(["eval", "--checkpoint", str(ckpt), "--split", "val", "--episodes", "1", "--out", str(tmp_path / "ev")])
    assert rc == 0
    metrics = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert metrics["method"] == method and metrics["episodes"] == 1
    capsys.readouterr()
