"""Soft rows in the safety projection (issue #10: the give-way rule as a penalised row):
the native and Python backends agree, the answer is the mixed QP's optimum (against an
independent solver), a soft row never makes the QP infeasible, a large penalty behaves
like the hard row, and the builder marks the give-way row soft."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from cdhssrl.envs.navigation import NavigationEnv
from cdhssrl.evaluation import episode_ids
from cdhssrl.safety import (
    AdversarialPolicy,
    BatchProjector,
    ConstraintBuilder,
    SafetyProjection,
    SafetyProjector,
)
from cdhssrl.safety.kinds import KINDS

TOL = 1e-6
GIVE_WAY = KINDS.index("give_way")


def _problem(rng, m):
    """Random rows with 1-2 soft ones (penalties 0.3 .. 50); sometimes hard rows that
    contradict each other."""
    th = rng.uniform(0, 2 * np.pi, m)
    A = np.c_[np.cos(th), np.sin(th)] * rng.uniform(0.3, 3.0, (m, 1))
    p = rng.uniform(-0.6, 0.6, 2)
    b = A @ p + rng.uniform(-0.3, 0.6, m)  # soft rows may cut p off
    w = np.zeros(m)
    ns = int(rng.integers(1, 3)) if m else 0
    w[rng.choice(m, size=min(ns, m), replace=False)] = np.exp(rng.uniform(np.log(0.3), np.log(50.0), min(ns, m)))
    b[w == 0] = np.maximum(b[w == 0], A[w == 0] @ p + 0.01)  # hard rows admit p
    if m > 2 and rng.random() < 0.25:  # contradictory hard rows: the relaxed QP
        i = int(np.flatnonzero(w == 0)[0])
        b[i] = A[i] @ p - rng.uniform(0.1, 0.8)
        A = np.vstack([A, -A[i] * rng.uniform(0.5, 2.0)])
        b = np.r_[b, -(A[-1] @ p) - rng.uniform(0.1, 0.5)]
        w = np.r_[w, 0.0]
    return rng.uniform(-1.3, 1.3, 2), A, b, w


def _objective(a, a_raw, A, b, w):
    r = A @ a - b
    return float(((a - a_raw) ** 2).sum() + (w * np.maximum(r, 0.0) ** 2).sum())


@pytest.mark.parametrize("exact_hard", [False, True])
@pytest.mark.parametrize("M", [6, 16, 20])  # 20: padded into a larger workspace
def test_native_equals_python_with_soft_rows(M, exact_hard):
    rng = np.random.default_rng(300 + M)
    nat = SafetyProjector(max_rows=M, backend="native", exact_hard=exact_hard)
    ref = SafetyProjector(max_rows=M, backend="python")
    seen = set()
    for it in range(1200):
        a_raw, A, b, w = _problem(rng, int(rng.integers(1, min(M, 12) - 1)))
        if it % 7 == 0:  # hard-only problems in between: the P update goes back and forth
            w = np.zeros_like(w)
        x, rx = nat.project(a_raw, A, b, soft=w)
        y, ry = ref.project(a_raw, A, b, soft=w)
        assert rx.status == ry.status, (a_raw, A, b, w, rx, ry)
        assert np.abs(x - y).max() <= TOL, (a_raw, A, b, w, rx, ry)
        assert rx.active.tolist() == ry.active.tolist()
        assert np.abs(rx.slack - ry.slack).max() <= TOL
        seen.add(rx.status)
    assert {"feasible", "projected", "relaxed"} <= seen
    assert nat.counters == ref.counters


def test_soft_answer_is_the_mixed_qp_optimum():
    # against scipy's SLSQP on the same objective (hard rows and the box as constraints)
    rng = np.random.default_rng(5)
    p = SafetyProjector(max_rows=16)
    checked = 0
    for _ in range(300):
        a_raw, A, b, w = _problem(rng, int(rng.integers(1, 10)))
        x, rec = p.project(a_raw, A, b, soft=w)
        if rec.status != "projected":
            continue
        hard = w == 0
        cons = [{"type": "ineq", "fun": (lambda a, g=g, h=h: h - g @ a), "jac": (lambda a, g=g: -g)}
                for g, h in zip(A[hard], b[hard])]
        best = None
        for x0 in (np.zeros(2), np.clip(a_raw, -1, 1), x):
            res = minimize(_objective, x0, args=(a_raw, A, b, w), method="SLSQP", bounds=[(-1, 1)] * 2,
                           constraints=cons, options={"ftol": 1e-14, "maxiter": 500})
            if res.success and (A[hard] @ res.x <= b[hard] + 1e-8).all():
                if best is None or res.fun < best:
                    best = res.fun
        assert best is not None
        assert (A[hard] @ x <= b[hard] + 1e-9).all() and (np.abs(x) <= 1 + 1e-12).all()
        assert _objective(x, a_raw, A, b, w) <= best + 1e-9
        assert rec.max_violation <= 1e-9  # soft violations are slack, not violations
        checked += 1
    assert checked >= 100


@pytest.mark.parametrize("backend", ["native", "python"])
def test_soft_row_never_makes_the_qp_infeasible(backend):
    rng = np.random.default_rng(11)
    p = SafetyProjector(max_rows=12, backend=backend)
    for _ in range(300):
        # hard rows around a feasible point p0, a soft row that cuts p0 and everything near it off
        m = int(rng.integers(1, 8))
        th = rng.uniform(0, 2 * np.pi, m)
        A = np.c_[np.cos(th), np.sin(th)]
        p0 = rng.uniform(-0.5, 0.5, 2)
        b = A @ p0 + rng.uniform(0.0, 0.3, m)
        g = rng.normal(size=2)
        g /= np.linalg.norm(g)
        A2 = np.vstack([A, g])
        b2 = np.r_[b, g @ p0 - 3.0]  # violated by >= 0.88 everywhere in the box
        w = np.r_[np.zeros(m), rng.uniform(0.5, 20.0)]
        x, rec = p.project(rng.uniform(-1, 1, 2), A2, b2, soft=w)
        assert rec.status in ("projected", "feasible") and rec.status != "relaxed"
        assert (A @ x <= b + 1e-9).all()
        assert rec.slack[-1] > 0.8 and rec.max_violation <= 1e-9
        # the same row hard: contradictory rows, relaxed
        _, rh = p.project(rng.uniform(-1, 1, 2), A2, b2)
        assert rh.status == "relaxed"


@pytest.mark.parametrize("backend", ["native", "python"])
def test_large_penalty_behaves_like_the_hard_row(backend):
    rng = np.random.default_rng(12)
    # The soft row's violation at the optimum is about mu / (w |g|^2) (mu the hard row's
    # multiplier, below 5 here; |g| >= 0.3): the answer tends to the hard one as 1/w.
    ps = SafetyProjector(max_rows=12, backend=backend)
    ph = SafetyProjector(max_rows=12, backend=backend)
    n = 0
    for _ in range(400):
        a_raw, A, b, w = _problem(rng, int(rng.integers(2, 9)))
        y, rh = ph.project(a_raw, A, b)  # every row hard
        if rh.status != "projected":
            continue  # the hard rows with the soft ones contradict: nothing to compare
        errs = []
        for pen in (1e2, 1e3, 1e4):
            x, rs = ps.project(a_raw, A, b, soft=np.where(w > 0, pen, 0.0))
            assert rs.status == "projected"
            errs.append(float(np.abs(x - y).max()))
            assert errs[-1] <= 60.0 / pen, (pen, x, y)
        if errs[0] > 1e-6:
            assert errs[2] <= 0.05 * errs[0]
            n += 1
    assert n >= 50


def test_bad_soft_input():
    for backend in ("native", "python"):
        p = SafetyProjector(max_rows=4, backend=backend)
        a, rec = p.project([0.5, 0.5], [[0.0, 1.0]], [0.0], soft=[-1.0])
        assert rec.status == "fallback" and rec.reason == "invalid_constraints"
        a, rec = p.project([0.5, 0.5], [[0.0, 1.0]], [0.0], soft=[np.nan])
        assert rec.status == "fallback"
        with pytest.raises(ValueError, match="soft"):
            p.project([0.5, 0.5], [[0.0, 1.0]], [0.0], soft=[1.0, 2.0])
        bp = BatchProjector(2, max_rows=4, backend=backend)
        with pytest.raises(ValueError, match="soft"):
            bp.project(np.zeros((2, 2)), np.zeros((2, 1, 2)), np.zeros((2, 1)), soft=np.zeros((2, 2)))


def _dynamic_water_states(steps=400):
    """(rows, a_raw) along adversarial dynamic_water episodes, planar (vessels, give-way)."""
    env = NavigationEnv("dynamic_water", dynamics="planar", episodes=episode_ids("dynamic_water", "train")[:6],
                        max_steps=steps)
    builder = ConstraintBuilder()
    pol = AdversarialPolicy()
    out = []
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        pol.reset(env)
        for _ in range(steps):
            a = np.asarray(pol.act(obs), dtype=np.float64).reshape(-1)[:2]
            rows = builder.rows(env)
            out.append((rows, a))
            if (rows.kind == GIVE_WAY).any():  # turn to port: the give-way row binds
                out.append((rows, np.array([a[0], 0.8])))
            obs, _, term, trunc, _ = env.step(a.astype(np.float32))
            if term or trunc:
                break
    return out


def test_give_way_row_is_soft_and_backends_agree_on_recorded_states():
    states = _dynamic_water_states()
    M = ConstraintBuilder().max_rows
    nat = SafetyProjector(max_rows=M, backend="native")
    exa = SafetyProjector(max_rows=M, backend="native", exact_hard=True)
    ref = SafetyProjector(max_rows=M, backend="python")
    gw = bent = 0
    builder = ConstraintBuilder()
    for rows, a in states:
        has = (rows.kind == GIVE_WAY).any()
        gw += bool(has)
        if has:  # the builder's soft penalty where it says give-way, nowhere else
            assert (rows.soft[rows.kind == GIVE_WAY] == builder.params.give_way_penalty).all()
        assert (rows.soft[rows.kind != GIVE_WAY] == 0).all()
        np.testing.assert_array_equal(rows.soft, builder.soft_weights(rows.kind))
        y, ry = ref.project(a, rows.A, rows.b, kinds=rows.kind, soft=rows.soft)
        for p in (nat, exa):
            x, rx = p.project(a, rows.A, rows.b, kinds=rows.kind, soft=rows.soft)
            assert rx.status == ry.status
            assert np.abs(x - y).max() <= TOL
            assert rx.active_kinds == ry.active_kinds
        if has and ry.status == "projected" and a[1] > 0 and y[1] > 1e-6:
            bent += 1  # a port turn kept, but less of it: soft, not hard
    assert gw >= 20, gw
    assert bent >= 1


def test_wrapper_uses_soft_give_way_rows_and_matches_the_reference():
    ids = episode_ids("dynamic_water", "train")[:3]
    env = SafetyProjection(NavigationEnv("dynamic_water", dynamics="planar", episodes=ids, max_steps=300))
    ref = SafetyProjector(max_rows=env.builder.max_rows, backend="python")
    pol = AdversarialPolicy()
    n_gw = 0
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        pol.reset(env)
        for _ in range(300):
            cmd = np.asarray(pol.act(obs), dtype=np.float64)
            rows = env.builder.rows(env)
            y, ry = ref.project(cmd, rows.A, rows.b, kinds=rows.kind, soft=rows.soft)
            obs, _, term, trunc, info = env.step(cmd.astype(np.float32))
            rec = env.last_record
            assert rec.status == ry.status == info["safety"]["status"]
            assert np.abs(info["safety"]["a_safe"] - y).max() <= TOL
            assert np.abs(rec.slack - ry.slack).max() <= TOL
            n_gw += bool((rows.kind == GIVE_WAY).any())
            if term or trunc:
                break
    assert n_gw >= 1
    # hard give-way (the old rule) still available
    hard = ConstraintBuilder(give_way_soft=False)
    assert hard.soft_weights(np.array([GIVE_WAY, 0])).tolist() == [0.0, 0.0]
    with pytest.raises(ValueError, match="give_way_penalty"):
        ConstraintBuilder(give_way_penalty=0.0)


@pytest.mark.parametrize("backend", ["native", "python"])
def test_vector_wrapper_soft_rows_match_the_reference_and_stay_out_of_kept_rows(backend):
    from cdhssrl.envs import make_vec
    from cdhssrl.safety import SafetyProjectionVec

    ids = episode_ids("dynamic_water", "train")[:4]
    vec = SafetyProjectionVec(make_vec("dynamic_water", 4, dynamics="planar", episodes=ids, max_steps=300),
                              rows_kept=8, backend=backend)
    refs = [SafetyProjector(max_rows=vec.builder.max_rows, backend="python") for _ in range(4)]
    vec.reset(seed=0)
    rng = np.random.default_rng(3)
    n_gw = 0
    for _ in range(250):
        a = np.c_[np.ones(4), rng.uniform(-1.0, 1.0, 4)]  # full ahead, turning: meets the vessels
        a_vec, rec = vec.project(a)
        kept = vec.kept_rows()
        for i in range(4):
            m = int(vec._count[i])
            A, b, kind = vec._A[i, :m], vec._b[i, :m], vec._kind[i, :m]
            soft = vec.builder.soft_weights(kind)
            y, ry = refs[i].project(a[i], A, b, kinds=kind, soft=soft)
            np.testing.assert_allclose(a_vec[i], y, atol=TOL)
            assert rec.status_names()[i] == ry.status
            assert np.abs(rec.slack[i, :m] - ry.slack).max(initial=0.0) <= TOL
            gw = kind == GIVE_WAY
            if gw.any():
                n_gw += 1
                # the give-way row (0, 1, 0) is soft: never among the kept (hard) rows
                is_gw = (np.abs(kept[i, :, 0]) < 1e-6) & (np.abs(kept[i, :, 1] - 1.0) < 1e-6) \
                    & (np.abs(kept[i, :, 2]) < 1e-6)
                assert not is_gw.any()
        vec.step(a)
    assert n_gw >= 1
