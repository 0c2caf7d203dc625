"""The safety layer end to end: rows from real environments, the wrappers, the risk model,
and forward invariance of the barrier against an adversarial policy (planar, exact map).

The 1,000-episode runs are in benchmarks/safety_rates.py (docs/benchmarks.md); here a
smaller set of the same check runs on cached worlds.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import cdhssrl.envs  # noqa: F401  (registers the ids)
from cdhssrl.controllers import ReferenceController
from cdhssrl.envs.navigation import NavigationEnv
from cdhssrl.evaluation import episode_ids
from cdhssrl.safety import (
    KINDS,
    AdversarialPolicy,
    ConstraintBuilder,
    OnlineRiskClassifier,
    RandomPolicy,
    RiskModel,
    RiskShaping,
    SafetyProjection,
    label_events,
    make_safety_params,
    reliability,
)


def _water_env(**kw):
    ids = episode_ids("water", "train")[:4]
    return NavigationEnv("water", dynamics="planar", episodes=ids, max_steps=kw.pop("max_steps", 250), **kw)


def test_rows_have_kinds_and_unit_normals():
    env = _water_env()
    env.reset(seed=0)
    rows = ConstraintBuilder().rows(env)
    assert rows.A.shape == (len(rows), 2) and rows.kind.shape == (len(rows),)
    assert set(KINDS[k] for k in rows.kind) <= set(KINDS)
    # rows are scaled by their kind's priority (collision 10, terrain 3, comfort 1)
    scale = {"obstacle": 10.0, "vessel": 10.0, "boundary": 10.0, "shore": 3.0, "grounding": 3.0}
    expected = [scale.get(KINDS[k], 1.0) for k in rows.kind]
    np.testing.assert_allclose(np.linalg.norm(rows.A, axis=1), expected, rtol=1e-12)
    # the stop command is safe wherever the robot is not already inside a margin
    if np.all(rows.b >= 0):
        assert rows.satisfied(np.zeros(2))


def test_rows_into_matches_rows_and_reports_overflow():
    env = _water_env()
    env.reset(seed=1)
    b = ConstraintBuilder()
    rows = b.rows(env)
    M = b.max_rows
    A, bb, k = np.zeros((M, 2)), np.zeros(M), np.zeros(M, dtype=np.uint8)
    m = b.rows_into(env, A, bb, k)
    assert m == len(rows)
    np.testing.assert_array_equal(A[:m], rows.A)
    np.testing.assert_array_equal(bb[:m], rows.b)
    if m > 0:
        with pytest.raises(ValueError, match="do not fit"):
            b.rows_into(env, A[: m - 1], bb[: m - 1], k[: m - 1])


def test_safety_params_errors_name_the_field():
    with pytest.raises(ValueError, match="unknown field 'gama'"):
        make_safety_params(gama=1.0)
    with pytest.raises(ValueError, match="gamma"):
        make_safety_params(gamma=-1.0)
    with pytest.raises(ValueError, match="margin"):
        make_safety_params(margin=float("nan"))
    p = make_safety_params(gamma=0.5, sectors=12)
    assert p.gamma == 0.5 and ConstraintBuilder(p).max_rows == 3 * 12 + 4 + 2 + 2 + 1


def test_builder_needs_a_reset_env():
    env = _water_env()
    with pytest.raises(RuntimeError, match="reset"):
        ConstraintBuilder().rows(env)


def test_projection_wrapper_passes_safe_commands_unchanged_and_records():
    env = SafetyProjection(_water_env())
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    s = info["safety"]
    assert s["status"] in ("feasible", "projected", "relaxed", "fallback")
    if s["was_safe"]:
        np.testing.assert_array_equal(s["a_safe"], np.zeros(2))
    with pytest.raises(ValueError, match="a_raw"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))


def test_projection_wrapper_works_with_agent_mode_dict_actions():
    env = SafetyProjection(_water_env(mode_control="agent"))
    env.reset(seed=0)
    _, _, _, _, info = env.step({"mode": 0, "command": np.array([1.0, 0.0], dtype=np.float32)})
    assert "safety" in info and info["mode"] in (0, 1, 2)


def test_projection_through_gym_make_and_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env

    env = SafetyProjection(gym.make("cdhssrl/WaterNav-v0", dynamics="planar", max_steps=50))
    check_env(env, warn=False)


@pytest.mark.parametrize("benchmark", ["water", "land", "crossdomain"])
def test_adversarial_policy_collides_without_and_not_with_projection(benchmark):
    """Forward invariance among static obstacles (planar backend, exact map)."""
    ids = episode_ids(benchmark, "train")[:3]
    counts = {}
    for proj in (False, True):
        base = NavigationEnv(benchmark, dynamics="planar", episodes=ids, max_steps=200)
        env = SafetyProjection(base) if proj else base
        pol = AdversarialPolicy()
        n = 0
        for j in range(6):
            obs, _ = env.reset(seed=j, options={"episode": int(ids[j % len(ids)])})
            pol.reset(base)
            while True:
                obs, _, term, trunc, info = env.step(pol.act(obs))
                n += bool(info["collision"])
                if term or trunc:
                    break
        counts[proj] = n
    assert counts[True] == 0
    if benchmark in ("water", "land"):  # obstacles are within reach of every start
        assert counts[False] >= 2


def test_random_policy_is_seeded():
    env = _water_env()
    a = []
    for _ in range(2):
        env.reset(seed=3, options={"episode": int(env._ids[0])})
        p = RandomPolicy(seed=5)
        p.reset(env)
        a.append(np.array([p.act(None) for _ in range(30)]))
    np.testing.assert_array_equal(a[0], a[1])


def test_risk_model_analytic_values_and_monotonicity():
    env = _water_env()
    env.reset(seed=0)
    m = RiskModel()
    pred = np.array([[0.0, np.inf, 0.2], [1.0, np.inf, 0.2], [np.inf, 2.0, 1.0], [np.inf, np.inf, 3.0]])
    p = m.probability_from(pred)
    np.testing.assert_allclose(p, [1.0, math.exp(-1.0 / 0.5), math.exp(-2.0 / 0.5), 0.0])
    # per step: the horizon's probability spread over its 40 steps
    ps = m.step_probability_from(pred)
    np.testing.assert_allclose(ps, 1.0 - (1.0 - p) ** (1.0 / 40.0))
    assert ps[0] == 1.0 and ps[3] == 0.0 and 0 < ps[1] < p[1]
    live = m.probability(env, np.array([[1.0, 0.0], [0.0, 0.0]]))
    assert live.shape == (2,) and np.all((0 <= live) & (live <= 1))
    assert live[1] <= live[0] + 1e-12  # standing still is no riskier than full speed


def test_risk_model_fit_recovers_a_logistic_law():
    rng = np.random.default_rng(0)
    n = 4000
    tc = rng.exponential(1.5, n)
    pred = np.column_stack([tc, np.full(n, np.inf), rng.uniform(0, 2, n)])
    # ground truth: a logistic law in exp(-t_c / 0.5)
    z = 6.0 * np.exp(-tc / 0.5) - 3.0
    y = rng.uniform(size=n) < 1.0 / (1.0 + np.exp(-z))
    m = RiskModel().fit(pred, y)
    assert abs(m.coef[0] - 6.0) < 0.8 and abs(m.coef[3] - (-3.0)) < 0.5
    rel = reliability(m.probability_from(pred), y)
    assert rel["ece"] < 0.03
    with pytest.raises(ValueError, match="one class"):
        RiskModel().fit(pred[:50], np.zeros(50))
    with pytest.raises(ValueError, match="labels"):
        RiskModel().fit(pred[:50], np.zeros(49))


def test_risk_model_json_round_trip(tmp_path):
    m = RiskModel(coef=[1.0, 2.0, 3.0, -1.0])
    p = m.to_json(tmp_path / "risk.json", command="test")
    m2 = RiskModel.from_json(p)
    np.testing.assert_array_equal(m2.coef, m.coef)
    assert m2.meta["command"] == "test"
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ValueError, match="bad.json"):
        RiskModel.from_json(tmp_path / "bad.json")


def test_label_events_and_reliability_by_hand():
    lab = label_events(np.array([0, 0, 0, 1, 0, 0]), 2)
    np.testing.assert_array_equal(lab, [0, 0, 1, 1, 0, 0])
    rel = reliability(np.array([0.05, 0.05, 0.95, 0.95]), np.array([0, 0, 1, 0]), bins=2)
    assert rel["count"] == [2, 2]
    np.testing.assert_allclose(rel["observed"], [0.0, 0.5])
    np.testing.assert_allclose(rel["ece"], 0.5 * 0.05 + 0.5 * 0.45)
    with pytest.raises(ValueError, match="probabilities"):
        reliability(np.array([1.5]), np.array([1]))


def test_online_classifier_labels_with_delay_and_refits():
    clf = OnlineRiskClassifier(label_window=3, refit_every=20)
    pred = np.array([0.5, np.inf, 0.1])
    for _ in range(5):
        clf.record(pred, False)
    assert clf.samples == 3  # the first 3 steps saw no event in their windows
    clf.record(pred, True)
    assert clf.samples == 6  # the event labels every pending step positive
    clf.end_episode()
    for k in range(40):
        clf.record(np.array([0.2 if k % 4 == 0 else 3.0, np.inf, 1.0]), k % 4 == 0)
    clf.end_episode()
    assert clf.fits >= 1 and clf.model.calibrated


def test_risk_shaping_subtracts_the_risk():
    base = _water_env()
    env = RiskShaping(SafetyProjection(base), risk_coef=2.0)
    env.reset(seed=0)
    for _ in range(5):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        assert r == pytest.approx(info["task_reward"] - 2.0 * info["risk"])
        if term or trunc:
            break
    with pytest.raises(ValueError, match="risk_coef"):
        RiskShaping(base, risk_coef=-1.0)


def test_reference_controller_through_projection_still_succeeds():
    ids = episode_ids("land", "test")[:2]
    base = NavigationEnv("land", dynamics="planar", split="test", episodes=ids)
    env = SafetyProjection(base)
    ok = 0
    for ep in ids:
        obs, _ = env.reset(seed=0, options={"episode": int(ep)})
        c = ReferenceController()
        c.reset(base)
        while True:
            obs, _, term, trunc, info = env.step(c.act(obs))
            if term or trunc:
                break
        ok += bool(info["is_success"])
        assert not info["collision"]
    assert ok >= 1


@pytest.mark.parametrize("backend", ["native", "python"])
def test_projection_wrapper_falls_back_on_a_broken_state(monkeypatch, backend):
    from cdhssrl import _core

    env = SafetyProjection(_water_env(), backend=backend)
    assert env.projector.backend == backend
    env.reset(seed=0)

    def broken(*args, **kwargs):
        raise ValueError("state: non-finite robot pose or velocity")

    # the native builder raises this for a non-finite robot state (safety.cpp)
    if backend == "python":
        monkeypatch.setattr(env.builder, "rows_into", broken)
    else:
        monkeypatch.setattr(_core.safety, "project_env", broken)
    _, _, _, _, info = env.step(np.array([1.0, 0.5], dtype=np.float32))
    assert info["safety"]["status"] == "fallback"
    np.testing.assert_array_equal(info["safety"]["a_safe"], [0.0, 0.0])
    with pytest.raises(ValueError, match="a_raw"):
        env.project(np.array([np.nan, 0.0]))


def test_contradictory_rows_from_the_world_give_a_finite_relaxed_command():
    env = SafetyProjection(_water_env())
    env.reset(seed=0)
    A = np.array([[1.0, 0.0], [-1.0, 0.0]])
    b = np.array([-0.5, -0.5])  # a_v <= -0.5 and a_v >= 0.5
    a, rec = env.projector.project(np.array([0.2, 0.3]), A, b)
    assert rec.status == "relaxed" and np.isfinite(a).all()
    # min (a - 0.2)^2 + (a + 0.5)^2 + (0.5 - a)^2 (lambda_safe 1): a_v = 0.4 / 6; omega untouched
    np.testing.assert_allclose(a, [0.4 / 6.0, 0.3], atol=1e-4)


def test_vector_projection_matches_the_single_wrapper_member_by_member():
    from cdhssrl.envs import make_vec
    from cdhssrl.safety import SafetyProjectionVec

    ids = episode_ids("water", "train")[:2]
    vec = SafetyProjectionVec(make_vec("water", 2, dynamics="planar", episodes=ids, max_steps=100))
    singles = [SafetyProjection(NavigationEnv("water", dynamics="planar", episodes=ids, max_steps=100))
               for _ in range(2)]
    vec.reset(seed=0)
    for i, s in enumerate(singles):
        s.reset(seed=i)
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.uniform(-1, 1, (2, 2))
        a_vec, _ = vec.project(a)
        for i, s in enumerate(singles):
            a_one, _ = s.project(a[i])
            np.testing.assert_allclose(a_vec[i], a_one, atol=1e-7)
        vec.step(a)
        for i, s in enumerate(singles):
            s.step(a[i].astype(np.float32))
