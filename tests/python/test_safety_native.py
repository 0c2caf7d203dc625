"""The native safety projection (embedded OSQP in the C++ core) against the Python
reference backend (the osqp package), on random problems and on states recorded from
the benchmarks' episodes."""

from __future__ import annotations

import numpy as np
import pytest

from cdhssrl import _core
from cdhssrl.envs.navigation import NavigationEnv
from cdhssrl.evaluation import episode_ids
from cdhssrl.safety import (
    STATUSES,
    AdversarialPolicy,
    BatchProjector,
    ConstraintBuilder,
    RandomPolicy,
    SafetyProjection,
    SafetyProjector,
)
from cdhssrl.safety.projection import native_capacity

TOL = 1e-6


def _random_problem(rng, m):
    th = rng.uniform(0, 2 * np.pi, m)
    A = np.c_[np.cos(th), np.sin(th)] * rng.uniform(0.3, 3.0, (m, 1))
    p = rng.uniform(-0.6, 0.6, 2)
    b = A @ p + rng.uniform(0.0, 0.6, m)
    if m and rng.random() < 0.3:  # contradictory rows: the relaxed QP
        b[0] = A[0] @ p - rng.uniform(0.1, 0.8)
        A = np.vstack([A, -A[0] * rng.uniform(0.5, 2.0)])
        b = np.r_[b, -(A[-1] @ p) - rng.uniform(0.1, 0.5)]
    return rng.uniform(-1.3, 1.3, 2), A, b


def test_native_is_the_default_and_covers_the_default_rows():
    assert native_capacity() >= ConstraintBuilder().max_rows
    assert SafetyProjector(max_rows=ConstraintBuilder().max_rows).backend == "native"
    assert SafetyProjector(max_rows=native_capacity() + 1).backend == "python"
    with pytest.raises(ValueError, match="max_rows"):
        SafetyProjector(max_rows=native_capacity() + 1, backend="native")
    with pytest.raises(ValueError, match="backend"):
        SafetyProjector(backend="cuda")


@pytest.mark.parametrize("exact_hard", [False, True])
@pytest.mark.parametrize("M", [4, 16, 33, 20])  # 20: padded into a larger workspace
def test_native_equals_python_on_random_problems(M, exact_hard):
    rng = np.random.default_rng(100 + M)
    # exact_hard against the reference's OSQP hard QP: the same answers and statuses
    nat = SafetyProjector(max_rows=M, backend="native", exact_hard=exact_hard)
    ref = SafetyProjector(max_rows=M, backend="python")
    seen = set()
    for _ in range(1500):
        a_raw, A, b = _random_problem(rng, int(rng.integers(0, min(M, 12) - 1)))
        x, rx = nat.project(a_raw, A, b)
        y, ry = ref.project(a_raw, A, b)
        assert rx.status == ry.status, (a_raw, A, b, rx, ry)
        assert np.abs(x - y).max() <= TOL, (rx, ry)
        assert rx.active.tolist() == ry.active.tolist()
        if rx.status == "feasible":
            assert x.tobytes() == a_raw.tobytes()
        seen.add(rx.status)
    assert {"feasible", "projected", "relaxed"} <= seen
    assert nat.counters == ref.counters


def test_relaxed_answer_is_the_exact_soft_optimum():
    # v <= -0.2 and v >= 0.3: min (v - .5)^2 + lam (v + .2)^2 (only the first violated)
    for lam in (0.1, 0.5, 1.0, 2.0):
        for backend in ("native", "python"):
            p = SafetyProjector(max_rows=4, lambda_safe=lam, backend=backend)
            a, rec = p.project([0.5, 0.5], [[1.0, 0.0], [-1.0, 0.0]], [-0.2, -0.3])
            v = (0.5 - 0.2 * lam) / (1 + lam)
            if v < 0.3:
                v = (0.5 + 0.1 * lam) / (1 + 2 * lam)
            assert rec.status == "relaxed"
            assert abs(a[0] - v) <= 1e-9 and abs(a[1] - 0.5) <= 1e-9, (backend, lam, a, v)


def test_set_lambda_safe_native_matches_python():
    a_raw, A, b = np.array([0.5, 0.5]), np.array([[1.0, 0.2], [-1.0, 0.1]]), np.array([-0.2, -0.3])
    for lam in (0.3, 1.7):
        n = SafetyProjector(max_rows=4, backend="native")
        n.project(a_raw, A, b)
        n.set_lambda_safe(lam)
        r = SafetyProjector(max_rows=4, lambda_safe=lam, backend="python")
        x, rx = n.project(a_raw, A, b)
        y, ry = r.project(a_raw, A, b)
        assert rx.status == ry.status == "relaxed"
        assert np.abs(x - y).max() <= TOL


def test_native_bad_input_same_as_python():
    for backend in ("native", "python"):
        p = SafetyProjector(max_rows=4, fallback=(5.0, 0.0), backend=backend)
        a, rec = p.project([0.5, 0.5], [[1.0, np.nan]], [0.2])
        assert rec.status == "fallback" and rec.reason == "invalid_constraints"
        assert a.tolist() == [1.0, 0.0]  # the fallback clipped into the box
        with pytest.raises(ValueError, match="a_raw"):
            p.project([np.inf, 0.0], [[1.0, 0.0]], [0.2])
        with pytest.raises(ValueError, match="lambda_safe"):
            p.set_lambda_safe(0.0)
        with pytest.raises(ValueError, match="lambda_safe"):
            SafetyProjector(max_rows=4, lambda_safe=-1.0, backend=backend)
        with pytest.raises(ValueError, match="max_rows"):
            p.project([0.0, 0.0], np.zeros((5, 2)), np.zeros(5))
        # a stalled solve: enumeration for the hard QP, fallback for the soft one
        q = SafetyProjector(max_rows=4, max_iter=1, backend=backend)
        a, rec = q.project([0.9, 0.9], [[1.0, 1.0], [1.0, -1.0]], [0.1, 0.05])
        assert rec.status == "projected" and rec.reason.startswith("enumerated after: ")
        a, rec = q.project([0.5, 0.5], [[1.0, 0.0], [-1.0, 0.0]], [-0.2, -0.3])
        assert rec.status == "fallback" and rec.reason.startswith("solver: ")
    with pytest.raises(ValueError, match="lambda_safe"):
        _core.safety.OsqpProjector(max_rows=4, lambda_safe=float("nan"))


@pytest.mark.parametrize("threads", [1, 2])
def test_native_batch_equals_python_members(threads):
    rng = np.random.default_rng(7)
    n, M = 40, 12
    A = np.zeros((n, M, 2))
    b = np.full((n, M), np.nan)  # padding content must not matter
    counts = np.zeros(n, dtype=np.int64)
    a_raw = np.zeros((n, 2))
    for i in range(n):
        ai, Ai, bi = _random_problem(rng, int(rng.integers(0, 9)))
        k = Ai.shape[0]
        A[i, :k], b[i, :k], counts[i], a_raw[i] = Ai, bi, k, ai
    A[5, 0, 1] = np.inf
    counts[5] = max(counts[5], 1)
    bn = BatchProjector(n, max_rows=M, backend="native", threads=threads)
    bp = BatchProjector(n, max_rows=M, backend="python")
    for rep in range(3):  # warm starts carry over
        x, rx = bn.project(a_raw, A, b, counts=counts, records="arrays")
        y, ry = bp.project(a_raw, A, b, counts=counts, records="arrays")
        assert rx.status.tolist() == ry.status.tolist()
        assert np.abs(x - y).max() <= TOL
        assert (rx.active == ry.active).all() and rx.reason == ry.reason
        assert (rx.was_safe == ry.was_safe).all()
        a_raw = a_raw + rng.normal(0, 0.05, a_raw.shape)
    assert rx.status[5] == STATUSES.index("fallback") and rx.reason[5] == "invalid_constraints"
    assert bn.counters == bp.counters
    with pytest.raises(ValueError, match="a_raw"):
        bn.project(a_raw[:-1], A, b)
    with pytest.raises(ValueError, match="b"):
        bn.project(a_raw, A, b[:, :-1])


def _record_states(bench, policy, steps, seed):
    """(rows, a_raw) pairs along a planar episode of a policy on a benchmark."""
    env = NavigationEnv(bench, dynamics="planar", episodes=episode_ids(bench, "train")[:3], max_steps=steps)
    builder = ConstraintBuilder()
    obs, _ = env.reset(seed=seed)
    policy.reset(env)
    out = []
    for _ in range(steps):
        a = np.asarray(policy.act(obs), dtype=np.float64).reshape(-1)[:2]
        out.append((builder.rows(env), np.clip(a, -1.5, 1.5)))
        obs, _, term, trunc, _ = env.step(a.astype(np.float32))
        if term or trunc:
            break
    return out


def test_native_equals_python_on_recorded_states():
    states = []
    for bench, seed in (("water", 0), ("crossdomain", 1), ("dynamic_water", 2), ("land", 3)):
        states += _record_states(bench, AdversarialPolicy(), 250, seed)
        states += _record_states(bench, RandomPolicy(seed=seed), 250, seed)
    assert len(states) >= 1000
    M = ConstraintBuilder().max_rows
    nat = SafetyProjector(max_rows=M, backend="native")
    exa = SafetyProjector(max_rows=M, backend="native", exact_hard=True)
    pex = SafetyProjector(max_rows=M, backend="python", exact_hard=True)
    ref = SafetyProjector(max_rows=M, backend="python")
    rng = np.random.default_rng(0)
    solved = 0
    for rows, a in states:
        for cmd in (a, rng.uniform(-1.0, 1.0, 2)):
            y, ry = ref.project(cmd, rows.A, rows.b, kinds=rows.kind, soft=rows.soft)
            for p in (nat, exa, pex):
                x, rx = p.project(cmd, rows.A, rows.b, kinds=rows.kind, soft=rows.soft)
                assert rx.status == ry.status
                assert np.abs(x - y).max() <= TOL
                assert rx.active_kinds == ry.active_kinds
            solved += ry.status != "feasible"
    assert solved >= 100


def test_wrapper_one_call_equals_rows_plus_reference():
    ids = episode_ids("water", "train")[:2]
    env = SafetyProjection(NavigationEnv("water", dynamics="planar", episodes=ids, max_steps=300))
    assert env.projector.backend == "native"
    env.reset(seed=0)
    ref = SafetyProjector(max_rows=env.builder.max_rows, backend="python")
    pol = AdversarialPolicy()
    pol.reset(env)
    obs = None
    statuses = set()
    for _ in range(200):
        cmd = np.asarray(pol.act(obs), dtype=np.float64)
        rows = env.builder.rows(env)
        y, ry = ref.project(cmd, rows.A, rows.b, kinds=rows.kind, soft=rows.soft)
        obs, _, term, trunc, info = env.step(cmd.astype(np.float32))
        rec = env.last_record
        assert rec.status == ry.status == info["safety"]["status"]
        assert np.abs(info["safety"]["a_safe"] - y).max() <= TOL
        assert info["safety"]["active_kinds"] == list(ry.active_kinds) == list(rec.active_kinds)
        assert rec.active.tolist() == ry.active.tolist()
        statuses.add(rec.status)
        if term or trunc:
            break
    assert "projected" in statuses
