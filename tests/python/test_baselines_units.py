"""Distinctive parts of the baselines, on hand-made inputs: the discrete adapter and its
masks, path operators and scoring, constrained domination, the shrinking relaxation, the
barrier QP layer and its gains, the subgoal candidates and selection, pH-DRL's hindsight
relabelling of a subgoal segment by hand."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch

from cdhssrl.agents.barriernet import BARRIER_KINDS, barrier_qp, gains_of
from cdhssrl.agents.discrete import DiscreteActions, RowSource, check_action_kind, masked_argmax, masked_uniform
from cdhssrl.agents.hea_ppo import FEATURES, search_features
from cdhssrl.agents.imtcmo import relaxation
from cdhssrl.agents.paths import (OPERATORS, PathProblem, apply_operator, crowding_distance, initial_population,
                                  knee_point, nondominated_ranks, nsga2_select)
from cdhssrl.agents.ph_drl import PHDRL, PHDRLConfig, candidates, relabel_segment, select_subgoal, subgoal_cond, to_body
from cdhssrl.safety import KIND_CODES


# ---------------------------------------------------------------------- discrete adapter
def test_grid_pairs_and_index_to_command():
    acts = DiscreteActions(3, 5, v_range=(0.0, 1.0))
    assert acts.n == 15
    assert np.allclose(acts.command(0), [0.0, -1.0]) and np.allclose(acts.command(14), [1.0, 1.0])
    assert np.allclose(acts.command(np.array([7])), [[0.5, 0.0]])
    with pytest.raises(ValueError, match="index"):
        acts.command(15)
    with pytest.raises(ValueError, match="n_omega"):
        DiscreteActions(3, 0)
    with pytest.raises(ValueError, match="pairs"):
        DiscreteActions(pairs=[[2.0, 0.0]])


def test_mask_forbids_pairs_beyond_a_row_with_tolerance_in_command_units():
    acts = DiscreteActions(3, 3, v_range=(0.0, 1.0), tol=1e-3)  # v in {0, .5, 1}, w in {-1, 0, 1}
    # a collision row stored with |A| = 10: v <= 0.5 (b / |A| = 0.5 in command units)
    A = np.array([[[10.0, 0.0]]])
    m = acts.masks(A, np.array([[5.0]]))[0]
    assert m.tolist() == [True] * 6 + [False] * 3
    # v <= 0.49: the v = 0.5 pairs violate by 0.01 > tol; v <= 0.4995: by 5e-4 < tol
    assert acts.masks(A, np.array([[4.9]]))[0].tolist() == [True] * 3 + [False] * 6
    assert acts.masks(A, np.array([[4.995]]))[0].tolist() == [True] * 6 + [False] * 3
    # rows beyond count are ignored
    assert acts.masks(np.array([[[10.0, 0.0], [0.0, 1.0]]]), np.array([[5.0, -5.0]]), np.array([1]))[0].sum() == 6
    # turning left forbidden too (w <= 0, a give-way row with |A| = 1)
    m2 = acts.masks(np.array([[[10.0, 0.0], [0.0, 1.0]]]), np.array([[5.0, 0.0]]))[0]
    assert m2.reshape(3, 3).tolist() == [[True, True, False], [True, True, False], [False, False, False]]


def test_contradictory_rows_keep_the_least_violating_pairs():
    acts = DiscreteActions(3, 3)
    # v <= -0.5 (no pair has v < 0) and nothing else: every pair violates; v = 0 violates least
    m = acts.masks(np.array([[[1.0, 0.0]]]), np.array([[-0.5]]))[0]
    assert m.reshape(3, 3).tolist() == [[True] * 3, [False] * 3, [False] * 3]


def test_masks_agree_with_the_rows_of_a_real_state():
    import gymnasium as gym

    import cdhssrl.envs  # noqa: F401
    from cdhssrl.safety import ConstraintBuilder

    env = gym.make("cdhssrl/LandNav-v0", dynamics="planar", max_steps=400)  # BARN: obstacles near
    acts = DiscreteActions(5, 7, v_range=(-1.0, 1.0), tol=0.0)
    src, cb = RowSource(), ConstraintBuilder()
    obs, _ = env.reset(seed=0, options={"episode": 3})
    forbidden_seen = 0
    for t in range(60):
        A, b, kind, count = src.rows([env.unwrapped])
        mask = acts.masks(A, b, count)[0]
        rows = cb.rows(env.unwrapped)
        want = np.array([bool(np.all(rows.A @ p.astype(np.float64) <= rows.b)) for p in acts.pairs])
        if want.any():
            assert np.array_equal(mask, want), t
        forbidden_seen += int((~want).sum())
        obs, _, term, trunc, _ = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if term or trunc:
            break
    assert forbidden_seen > 0  # the check saw forbidden pairs, not only an empty row set
    env.close()


def test_masked_argmax_and_masked_exploration_never_pick_a_forbidden_pair():
    q = np.array([[5.0, 1.0, 3.0], [0.0, -1.0, -2.0]])
    mask = np.array([[False, True, True], [False, False, True]])
    assert masked_argmax(q, mask).tolist() == [2, 2]
    assert masked_argmax(torch.tensor(q), mask).tolist() == [2, 2]
    rng = np.random.default_rng(0)
    draws = np.stack([masked_uniform(mask, rng) for _ in range(300)])
    assert set(draws[:, 0].tolist()) == {1, 2} and set(draws[:, 1].tolist()) == {2}
    with pytest.raises(ValueError, match="at least one"):
        masked_argmax(q, np.zeros((2, 3), dtype=bool))


def test_nearest_rows_by_margin_with_kinds():
    A = np.array([[[10.0, 0.0], [1.0, 0.0], [0.0, 3.0]]])
    b = np.array([[5.0, 0.1, 3.0]])  # margins 0.5, 0.1, 1.0
    kind = np.array([[0, 4, 2]], dtype=np.uint8)
    rows, kinds = RowSource.nearest(A, b, kind, np.array([3]), 2)
    assert np.allclose(rows[0], [[1.0, 0.0, 0.1], [10.0, 0.0, 5.0]]) and kinds[0].tolist() == [4, 0]
    rows, kinds = RowSource.nearest(A, b, kind, np.array([1]), 2)  # one used row: the rest unused
    assert np.allclose(rows[0, 1], [0, 0, 1]) and kinds[0, 1] == 255


def test_action_kind_check_names_the_setting():
    check_action_kind("x", ("box", "discrete"), "discrete")
    with pytest.raises(ValueError, match=r"ddqn: cannot use the continuous .*action_adapter 'discrete'"):
        check_action_kind("ddqn", ("discrete",), "none")
    with pytest.raises(ValueError, match=r"barriernet: cannot use a discrete action set"):
        check_action_kind("barriernet", ("box",), "discrete")


# ---------------------------------------------------------------------- paths
def _problem(**kw):
    G = np.zeros((10, 20))
    G[:, 10] = 1.0  # one column of cost 1
    lethal = np.zeros((10, 20), dtype=bool)
    lethal[5, 15] = True
    dom = np.full((10, 20), 2)  # land
    return PathProblem(G, lethal, dom, 1.0, 0.0, 0.0, (0.5, 5.5), (19.5, 5.5), sample_spacing=0.01, **kw)


def test_path_objectives_and_violations_on_a_hand_map():
    pb = _problem(energy_budget=1.0)
    line = np.array([[[0.5, 5.5], [19.5, 5.5]]])
    f, cv = pb.evaluate(line)
    assert np.isclose(f[0, 0], 19.0)
    assert np.isclose(f[0, 1], 1.0, atol=0.02)  # the cost-1 column is 1 m wide
    assert np.isclose(f[0, 2], 19.0 / 1.5, atol=1e-6)  # land: 1 / 1.5 s per metre
    assert np.isclose(cv[0, 0], 1.0, atol=0.02)  # one lethal cell crossed
    assert cv[0, 1] == 0.0  # the straight line is the budget (factor 1)
    detour = np.array([[[0.5, 5.5], [10.0, 9.5], [19.5, 5.5]]])
    f2, cv2 = pb.evaluate(detour)
    assert f2[0, 0] > 19.0 and cv2[0, 0] == 0.0 and cv2[0, 1] > 0.0  # longer: over the energy budget


@pytest.mark.parametrize("op", OPERATORS)
def test_every_operator_keeps_the_endpoints(op):
    rng = np.random.default_rng(0)
    pb = _problem()
    pop = initial_population(pb, 12, 8, 2.0, rng)
    mates = initial_population(pb, 12, 8, 2.0, rng)
    child = apply_operator(op, pop, mates, rng, sigma=1.0)
    assert child.shape == pop.shape
    assert np.array_equal(child[:, 0], pop[:, 0]) and np.array_equal(child[:, -1], pop[:, -1])
    assert np.allclose(pop[:, 0], pb.start) and np.allclose(pop[:, -1], pb.goal)
    if op in ("gaussian_mutation", "reset_point", "differential", "smoothing"):
        assert not np.allclose(child[:, 1:-1], pop[:, 1:-1])
    with pytest.raises(ValueError, match="unknown operator"):
        apply_operator("teleport", pop, mates, rng, sigma=1.0)


def test_constrained_domination_ranks_and_selection():
    f = np.array([[1.0, 1.0], [2.0, 2.0], [1.0, 3.0], [3.0, 1.0], [0.0, 0.0]])
    cv = np.array([0.0, 0.0, 0.0, 0.0, 2.0])  # the best objectives, but infeasible
    assert nondominated_ranks(f[:4]).tolist() == [0, 1, 1, 1]
    r = nondominated_ranks(f, cv)
    assert r[4] > r[:4].max()  # the infeasible one ranks behind every feasible one
    assert nondominated_ranks(f, cv, eps=2.0)[4] == 0  # within the relaxation it is feasible and dominates all
    keep = nsga2_select(f, cv, 2)
    assert 0 in keep and 4 not in keep
    cd = crowding_distance(np.array([[0.0, 3.0], [1.0, 2.0], [2.0, 1.0], [3.0, 0.0]]))
    assert np.isinf(cd[0]) and np.isinf(cd[3]) and np.allclose(cd[1:3], [4 / 3, 4 / 3])
    assert knee_point(np.array([[0.0, 1.0], [0.3, 0.3], [1.0, 0.0]])) == 1


def test_relaxation_shrinks_monotonically_to_zero():
    t = np.arange(0, 31)
    eps = relaxation(t, 30, 5.0, 2.0)
    assert eps[0] == 5.0 and eps[-1] == 0.0
    assert np.all(np.diff(eps) <= 0) and np.all(np.diff(eps)[:-1] < 0)
    assert np.isclose(relaxation(15, 30, 5.0, 2.0), 5.0 * 0.25)


def test_search_features_layout():
    F = np.array([10.0, 12.0, 14.0])
    x = search_features(3, 10, F, 20.0, np.array([True, False, False]), 0.5, 0.1, 2, 1)
    assert x.shape == (len(FEATURES),) and x.dtype == np.float32
    assert np.isclose(x[0], 0.3) and np.isclose(x[1], 0.5) and np.isclose(x[4], 1 / 3)
    assert x[8 + 1] == 1.0 and x[8:].sum() == 1.0


# ---------------------------------------------------------------------- barrier layer
def test_barrier_gains_are_positive_and_bounded():
    out = torch.tensor([[0.0, 0.0] + [-1.0] * 5, [0.0, 0.0] + [1.0] * 5, [0.0, 0.0] + [0.3] * 5])
    g = gains_of(out, 4.0)
    assert g.shape == (3, len(BARRIER_KINDS))
    assert torch.all(g >= 0) and torch.all(g <= 4.0)
    assert torch.allclose(g[2], torch.full((5,), 2.6))
    # through tanh the gains stay strictly inside (0, 4) for any finite logit
    logits = torch.tensor([-30.0, -3.0, 0.0, 3.0, 30.0]).reshape(1, 5)
    g2 = gains_of(torch.cat([torch.zeros(1, 2), torch.tanh(logits.double()).float()], 1), 4.0)
    assert torch.all(g2[0, 1:4] > 0) and torch.all(g2[0, 1:4] < 4.0)


def test_barrier_qp_scales_the_class_k_term_and_is_differentiable():
    ob = KIND_CODES["obstacle"]
    rows = torch.tensor([[[1.0, 0.0, 0.25]]])  # v <= 0.25 p
    kinds = torch.tensor([[ob]])
    out = torch.tensor([[1.0, 0.0, 0.0, 0.9, 0.9, 0.9, 0.9]], requires_grad=True)  # obstacle gain 4 (0+1)/2 = 2
    a = barrier_qp(out, rows, kinds, 4.0)
    assert torch.allclose(a, torch.tensor([[0.5, 0.0]]), atol=1e-6)
    a[0, 0].backward()
    assert np.isclose(float(out.grad[0, 2]), 0.25 * 2.0, atol=1e-5)  # d(0.25 * 4 (x+1)/2)/dx
    assert float(out.grad[0, 0]) == 0.0  # u_ref's v is cut off by the active row
    # a non-barrier row (stability) is not scaled; a feasible reference passes unchanged
    st = KIND_CODES["stability"]
    a2 = barrier_qp(torch.tensor([[1.0, 0.0, -1.0, 0, 0, 0, 0]]), torch.tensor([[[1.0, 0.0, 0.6]]]),
                    torch.tensor([[st]]), 4.0)
    assert torch.allclose(a2, torch.tensor([[0.6, 0.0]]), atol=1e-6)
    a3 = barrier_qp(torch.tensor([[0.1, 0.2, 0, 0, 0, 0, 0]]), rows, kinds, 4.0)
    assert torch.allclose(a3, torch.tensor([[0.1, 0.2]]))


# ---------------------------------------------------------------------- subgoals
def test_candidates_along_and_around_the_plan():
    layout = slice(2, 12)  # two waypoints x 5
    obs = np.zeros((1, 14), dtype=np.float32)
    obs[0, 2:7] = [0.2, 0.0, 1, 0, 0]  # (2, 0) m with scale 10
    obs[0, 7:12] = [0.2, 0.3, 1, 0, 0]  # (2, 3) m
    c = candidates(obs, layout, 10.0, np.array([-1.5, 0.0, 1.5]), 2)
    assert c.shape == (1, 6, 2)
    # slot 0: the segment robot -> (2, 0) points along +x, its left normal is +y
    assert np.allclose(c[0, :3], [[2.0, -1.5], [2.0, 0.0], [2.0, 1.5]], atol=1e-6)
    # slot 1: segment (2, 0) -> (2, 3) points along +y, its left normal is -x
    assert np.allclose(c[0, 3:], [[3.5, 3.0], [2.0, 3.0], [0.5, 3.0]], atol=1e-6)


def test_subgoal_selection_picks_the_argmax_value():
    v = np.array([[0.1, 0.5, -1.0], [3.0, 2.0, 2.5]])
    assert select_subgoal(v).tolist() == [1, 0]
    rng = np.random.default_rng(0)
    picks = np.array([select_subgoal(v, 1.0, rng) for _ in range(200)])
    assert set(picks[:, 0].tolist()) == {0, 1, 2}  # epsilon 1: uniform


def _low_reward(**hp):
    """pH-DRL's own low-level reward (``PHDRL.low_reward``) with the given settings, scale 10 m."""
    from types import SimpleNamespace

    return functools.partial(PHDRL.low_reward, SimpleNamespace(hp=PHDRLConfig(**hp), wp_scale=10.0))


def test_low_level_reward_by_hand():
    f = _low_reward(reward_scale=2.0, subgoal_coef=1.0, reach_bonus=1.0, reach_radius=0.3)
    r, reached = f(np.array([0.1, 0.1, 0.1]), np.array([[0.1, 0.0], [0.0, -0.1], [0.1, 0.0]]),
                   np.array([[0.5, 0.0], [0.0, -0.2], [0.5, 0.0]]), np.array([True, True, False]))
    # 1 m -> 0.5 m: 2 (0.1 + 0.5); 1 m -> 0.2 m, reached: 2 (0.1 + 0.8 + 1); gone: 2 (0.1 + 1)
    assert np.allclose(r, [1.2, 3.8, 2.2]) and reached.tolist() == [False, True, False]


def test_to_body_and_the_goal_input():
    pose = np.array([[1.0, 2.0, np.pi / 2], [0.0, 0.0, np.pi]])
    # facing +y, a point 3 m further along +y is 3 m ahead; facing -x, (0, 1) is 1 m to the right
    assert np.allclose(to_body(pose, np.array([[1.0, 5.0], [0.0, 1.0]])), [[3.0, 0.0], [0.0, -1.0]])
    c = subgoal_cond(np.array([[5.0, -30.0]]), 10.0)
    assert c.dtype == np.float32 and np.allclose(c, [[0.5, -2.0]])  # clipped at 2 scales


def _segment():
    # 3 steps along +y facing +y (yaw pi/2), 0.5 m per step: positions after step t: 0.5 (t + 1)
    poses = np.array([[0.0, 0.5 * t, np.pi / 2] for t in range(4)])
    obs = np.arange(3, dtype=np.float32)[:, None] * np.ones((3, 4), np.float32)
    next_obs = obs + 100.0
    actions = np.array([[0.1 * t, -0.1 * t] for t in range(3)], np.float32)
    return obs, actions, np.array([0.1, 0.2, 0.3]), np.array([False, False, True]), next_obs, poses


def test_relabelled_segment_by_hand():
    obs, actions, env_r, term, next_obs, poses = _segment()
    f = _low_reward(reward_scale=2.0, subgoal_coef=1.0, reach_bonus=1.0, reach_radius=0.3)
    rel = relabel_segment(obs, actions, env_r, term, next_obs, poses, k=40, n_step=3, gamma=0.9, reward_fn=f,
                          scale=10.0, rng=np.random.default_rng(0))
    assert len(rel["rewards"]) == 120
    np.testing.assert_array_equal(rel["source"], np.repeat(np.arange(3), 40))
    seen = set()
    for i in range(120):
        t, tg, e = rel["source"][i], rel["goal_index"][i], rel["last"][i]
        assert t <= tg <= 2  # a position reached at or after step t, in this segment
        seen.add((t, tg))
        np.testing.assert_array_equal(rel["goals"][i], [0.0, 0.5 * (tg + 1)])
        # each step closes 0.5 m; the goal is reached (within 0.3 m) at step tg, which ends the window
        assert e == min(t + 2, tg)
        r = sum(0.9 ** (u - t) * 2.0 * (env_r[u] + 0.5 + (1.0 if u == tg else 0.0)) for u in range(t, e + 1))
        assert rel["rewards"][i] == pytest.approx(r)
        assert rel["discount"][i] == pytest.approx(0.9 ** (e - t + 1))
        # the goal straight ahead, in waypoint scales
        assert np.allclose(rel["cond"][i], [0.05 * (tg + 1 - t), 0.0], atol=1e-6)
        assert np.allclose(rel["next_cond"][i], [0.05 * (tg - e), 0.0], atol=1e-6)
        np.testing.assert_array_equal(rel["obs"][i], obs[t])
        np.testing.assert_array_equal(rel["actions"][i], actions[t])
        np.testing.assert_array_equal(rel["next_obs"][i], next_obs[e])
        # reaching the relabelled goal ends the option (no bootstrap), as does the episode's end
        assert rel["terminated"][i] == (1.0 if e == tg or term[e] else 0.0)
    assert seen == {(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)}
    # two cases in numbers: the goal reached by the step itself (success at once), and two steps on
    i0 = np.flatnonzero((rel["source"] == 0) & (rel["goal_index"] == 0))[0]
    assert rel["rewards"][i0] == pytest.approx(2.0 * (0.1 + 0.5 + 1.0)) and rel["discount"][i0] == pytest.approx(0.9)
    i2 = np.flatnonzero((rel["source"] == 0) & (rel["goal_index"] == 2))[0]
    assert rel["rewards"][i2] == pytest.approx(1.2 + 0.9 * 1.4 + 0.81 * 3.6)
    # 1-step windows; the same generator state gives the same draws, another one others
    one = relabel_segment(obs, actions, env_r, term, next_obs, poses, k=40, n_step=1, gamma=0.9, reward_fn=f,
                          scale=10.0, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(one["goal_index"], rel["goal_index"])
    assert np.array_equal(one["last"], one["source"])
    other = relabel_segment(obs, actions, env_r, term, next_obs, poses, k=40, n_step=3, gamma=0.9, reward_fn=f,
                            scale=10.0, rng=np.random.default_rng(1))
    assert not np.array_equal(other["goal_index"], rel["goal_index"])
    with pytest.raises(ValueError, match="poses"):
        relabel_segment(obs, actions, env_r, term, next_obs, poses[:3], k=2, n_step=3, gamma=0.9, reward_fn=f,
                        scale=10.0, rng=np.random.default_rng(0))


# ---------------------------------------------------------------------- n-step writer
def test_nstep_writer_folds_rewards_and_carries_extras_and_next_extras():
    from cdhssrl.agents.collection import NStepWriter
    from cdhssrl.rl import ReplayBuffer

    buf = ReplayBuffer(100, 1, 1, extras={"g": 1, "next_g": 1}, gamma=0.5)
    w = NStepWriter(buf, 2, 2, 0.5)
    no = np.zeros(2, dtype=bool)
    for t in range(3):
        obs = np.array([[t], [10 + t]], dtype=np.float32)
        done = np.array([False, t == 1])
        w.add(obs, obs, np.array([1.0, 2.0]) * (t + 1), obs + 1, no, done,
              {"g": np.array([[t], [10 + t]], dtype=np.float32)},
              {"next_g": np.array([[100 + t], [200 + t]], dtype=np.float32)})
    n = len(buf)
    o, r, d = buf.obs[:n, 0], buf.rewards[:n], buf.discounts[:n]
    # member 0: (obs 0: r 1 + 0.5 * 2, disc 0.25, next_g from step 1), (obs 1: 2 + 0.5 * 3, from step 2)
    i0 = np.flatnonzero(o == 0)[0]
    assert np.isclose(r[i0], 2.0) and np.isclose(d[i0], 0.25) and buf.extras["next_g"][i0, 0] == 101
    assert buf.extras["g"][i0, 0] == 0
    i1 = np.flatnonzero(o == 1)[0]
    assert np.isclose(r[i1], 3.5) and buf.extras["next_g"][i1, 0] == 102
    # member 1 ended at step 1: obs 10 folded over two steps, obs 11 alone (discount 0.5)
    j0, j1 = np.flatnonzero(o == 10)[0], np.flatnonzero(o == 11)[0]
    assert np.isclose(r[j0], 2.0 + 0.5 * 4.0) and np.isclose(d[j0], 0.25)
    assert np.isclose(r[j1], 4.0) and np.isclose(d[j1], 0.5) and buf.extras["next_g"][j1, 0] == 201
    assert buf.terminated[:n].sum() == 0  # done without terminated: no termination stored
    with pytest.raises(ValueError, match="n_step"):
        NStepWriter(buf, 2, 0, 0.5)


def test_densify_and_the_tracker_smooths_a_given_path_away_from_obstacles():
    from cdhssrl.agents.paths import PathTracker, densify

    d = densify(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]]), 0.5)
    assert np.allclose(d[[0, 2, -1]], [[0, 0], [1, 0], [1, 2]]) and len(d) == 7
    assert np.hypot(*np.diff(d, axis=0).T).max() <= 0.5 + 1e-12
    import gymnasium as gym

    import cdhssrl.envs  # noqa: F401

    env = gym.make("cdhssrl/WaterNav-v0", dynamics="planar")
    env.reset(seed=0, options={"episode": 9})
    tr = PathTracker()
    tr.reset(env)
    base = env.unwrapped
    x, y, _ = base.robot_pose
    raw = np.array([[x, y], base.spec_.goal])
    tr.set_path(raw)
    dense = densify(raw, tr._res)
    assert np.allclose(tr._plan[0], raw[0]) and np.allclose(tr._plan[-1], raw[1])
    # the smoother only moves a vertex where its clearance grows (or stays at the target)
    target = tr.params.path_clearance
    assert tr._clearance(dense).min() < target and not np.allclose(tr._plan, dense)  # this line grazes an obstacle
    assert np.all(tr._clearance(tr._plan) >= np.minimum(tr._clearance(dense), target) - 1e-9)
    env.close()
