"""Safety projection (cdhssrl.safety.projection) against an independent brute force."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cdhssrl.safety import KINDS, BatchProjector, SafetyProjector, project_torch
from cdhssrl.safety.kinds import KIND_CODES

TOL = 1e-6


# --------------------------------------------------------------------------------------
# Brute force: vertices of the polygon {A a <= b} within the box, then the nearest point
# on any segment between two vertices (the boundary edges are among them, and every such
# segment lies in the convex polygon, so the minimum is the exact distance).
# --------------------------------------------------------------------------------------


def brute_force(a_raw, A, b, lo=(-1, -1), hi=(1, 1)):
    G = np.vstack([A.reshape(-1, 2), [[1, 0], [0, 1], [-1, 0], [0, -1]]])
    h = np.concatenate([b, hi, -np.asarray(lo, float)])
    scale = 1e-9 * (1 + np.abs(h).max())
    if np.all(G @ a_raw - h <= scale):
        return a_raw, 0.0
    verts = []
    for i, j in itertools.combinations(range(len(h)), 2):
        M = G[[i, j]]
        if abs(np.linalg.det(M)) < 1e-12:
            continue
        v = np.linalg.solve(M, h[[i, j]])
        if np.all(G @ v - h <= scale):
            verts.append(v)
    if not verts:
        return None, math.inf
    best, bd = None, math.inf
    for v in verts:
        d = np.linalg.norm(v - a_raw)
        if d < bd:
            best, bd = v, d
    for v, w in itertools.combinations(verts, 2):
        e = w - v
        ee = e @ e
        if ee < 1e-24:
            continue
        t = np.clip((a_raw - v) @ e / ee, 0.0, 1.0)
        p = v + t * e
        d = np.linalg.norm(p - a_raw)
        if d < bd:
            best, bd = p, d
    return best, bd


@st.composite
def problems(draw, feasible_set=True):
    m = draw(st.integers(0, 12))
    fl = st.floats(-1.0, 1.0, allow_nan=False)
    p = np.array([draw(fl), draw(fl)])
    rows, rhs = [], []
    for _ in range(m):
        th = draw(st.floats(0, 2 * math.pi))
        scale = draw(st.floats(0.2, 3.0))
        n = scale * np.array([math.cos(th), math.sin(th)])
        margin = draw(st.floats(0.0, 1.0)) if feasible_set else draw(st.floats(-1.0, 1.0))
        rows.append(n)
        rhs.append(n @ p + margin)
    A = np.array(rows).reshape(m, 2)
    b = np.array(rhs)
    a_raw = np.array([draw(st.floats(-1.5, 1.5)), draw(st.floats(-1.5, 1.5))])
    return a_raw, A, b


@pytest.fixture(scope="module")
def proj():
    return SafetyProjector(max_rows=16)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(problems())
def test_matches_brute_force(proj, prob):
    a_raw, A, b = prob
    a, rec = proj.project(a_raw, A, b)
    ref, d_ref = brute_force(a_raw, A, b)
    assert ref is not None
    assert np.isfinite(a).all()
    if rec.was_safe:
        assert rec.status == "feasible"
        assert a.tobytes() == a_raw.tobytes()
        assert d_ref == 0.0
        return
    assert rec.status == "projected", rec
    assert np.all(A @ a - b <= 1e-6)
    assert np.all(a >= -1 - 1e-9) and np.all(a <= 1 + 1e-9)
    assert abs(np.linalg.norm(a - a_raw) - d_ref) <= 1e-6
    assert rec.max_violation <= 1e-6


def test_feasible_is_bitwise_and_no_solve(proj):
    a_raw = np.array([0.1 + 1e-17, -0.3])
    a, rec = proj.project(a_raw, [[1.0, 0.0]], [0.5])
    assert a.tobytes() == a_raw.tobytes() and a is not a_raw
    assert rec.status == "feasible" and rec.iterations == 0 and rec.solve_time_us == 0.0


def test_simple_projection_and_record():
    p = SafetyProjector(max_rows=4)
    a, rec = p.project([0.5, 0.5], [[1.0, 0.0], [0.0, 1.0]], [0.2, 0.9],
                       kinds=["vessel", "shore"])
    assert np.allclose(a, [0.2, 0.5], atol=1e-12)
    assert rec.status == "projected" and rec.active.tolist() == [True, False]
    assert rec.active_kinds == ("vessel",)
    a, rec = p.project([2.0, 0.5], [[1.0, 1.0]], [3.0], kinds=[KIND_CODES["obstacle"]])
    assert np.allclose(a, [1.0, 0.5]) and rec.box_active.tolist() == [True, False]
    assert rec.active_kinds == ("box",)
    assert KINDS.index("box") == 7
    assert p.counters["projected"] == 2


def contradictory():
    # v <= -0.2 and v >= 0.3 (i.e. -v <= -0.3)
    return np.array([0.5, 0.5]), np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-0.2, -0.3])


def test_contradictory_rows_relax_monotone_in_lambda():
    a_raw, A, b = contradictory()
    viols = []
    for lam in (0.1, 0.5, 1.0, 2.0):
        p = SafetyProjector(max_rows=4, lambda_safe=lam)
        a, rec = p.project(a_raw, A, b)
        assert rec.status == "relaxed"
        assert np.isfinite(a).all() and np.all(np.abs(a) <= 1)
        viols.append(rec.max_violation)
        # closed form of the soft QP: v minimises
        # (v - .5)^2 + lam max(v + .2, 0)^2 + lam max(.3 - v, 0)^2
        v = (0.5 - 0.2 * lam) / (1 + lam)  # only the first row violated
        if v < 0.3:
            v = (0.5 + 0.1 * lam) / (1 + 2 * lam)
        assert abs(a[0] - v) <= 1e-4 and abs(a[1] - 0.5) <= 1e-4
        assert rec.slack.max() > 0
    assert all(x > y for x, y in zip(viols, viols[1:]))


def test_set_lambda_safe_matches_fresh():
    a_raw, A, b = contradictory()
    p = SafetyProjector(max_rows=4, lambda_safe=1.0)
    p.project(a_raw, A, b)
    p.set_lambda_safe(0.2)
    a, _ = p.project(a_raw, A, b)
    b_, _ = SafetyProjector(max_rows=4, lambda_safe=0.2).project(a_raw, A, b)
    assert np.allclose(a, b_, atol=1e-5)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_broken_rows_fall_back(bad):
    p = SafetyProjector(max_rows=4, fallback=(0.0, 0.0))
    a, rec = p.project([0.5, 0.5], [[1.0, bad]], [0.2])
    assert rec.status == "fallback" and rec.reason == "invalid_constraints"
    assert a.tolist() == [0.0, 0.0]
    a, rec = p.project([0.5, 0.5], [[1.0, 0.0]], [bad])
    assert rec.status == "fallback"
    # the fallback is clipped into the box
    a, rec = SafetyProjector(max_rows=2, fallback=(5.0, 0.0)).project([0.0, 0.0], [[1, 0]], [np.nan])
    assert a.tolist() == [1.0, 0.0]


def test_solver_failure_falls_back():
    p = SafetyProjector(max_rows=4, max_iter=1)
    # a stalled hard QP is settled exactly by enumeration ...
    a, rec = p.project([0.9, 0.9], [[1.0, 1.0], [1.0, -1.0]], [0.1, 0.05])
    assert rec.status == "projected" and rec.reason.startswith("enumerated")
    assert np.allclose(a, [0.05, 0.05], atol=1e-12)
    # ... a stalled soft QP falls back
    a, rec = p.project(*contradictory())
    assert rec.status == "fallback" and rec.reason.startswith("solver")
    assert a.tolist() == [0.0, 0.0]


def test_caller_errors():
    p = SafetyProjector(max_rows=2)
    with pytest.raises(ValueError, match="a_raw"):
        p.project([np.nan, 0.0], [[1.0, 0.0]], [0.2])
    with pytest.raises(ValueError, match="lambda_safe"):
        SafetyProjector(lambda_safe=0.0)
    with pytest.raises(ValueError, match="lambda_safe"):
        SafetyProjector(lambda_safe=float("nan"))
    with pytest.raises(ValueError, match="lambda_safe"):
        p.set_lambda_safe(-1.0)
    with pytest.raises(ValueError, match="max_rows"):
        p.project([0.0, 0.0], np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(ValueError, match="lo"):
        SafetyProjector(lo=(1.0, 0.0), hi=(0.0, 1.0))
    with pytest.raises(ValueError, match="A"):
        p.project([0.0, 0.0], np.zeros((2, 3)), np.zeros(2))
    with pytest.raises(ValueError, match="b"):
        p.project([0.0, 0.0], np.zeros((2, 2)), np.zeros(3))
    with pytest.raises(ValueError, match="kinds"):
        p.project([0.0, 0.0], np.zeros((1, 2)), np.ones(1), kinds=["rock"])


def test_empty_rows_clip_to_box():
    p = SafetyProjector(max_rows=4)
    a, rec = p.project([2.0, -3.0], np.zeros((0, 2)), np.zeros(0))
    assert np.allclose(a, [1.0, -1.0], atol=1e-9) and rec.status == "projected"
    a, rec = p.project([0.2, -0.3], [], [])
    assert rec.status == "feasible"
    a, rec = p.project([0.5, 0.5], [[1.0, 0.0]], [0.2], lo=(-0.5, -0.5), hi=(0.1, 0.1))
    assert np.allclose(a, [0.1, 0.1], atol=1e-9)


def test_padded_rows_are_ignored():
    p = SafetyProjector(max_rows=4)
    A = np.array([[1.0, 0.0], [np.nan, np.nan], [0.0, 0.0]])
    b = np.array([0.2, np.nan, -1.0])
    a, rec = p.project([0.5, 0.5], A, b, count=1)
    assert rec.status == "projected" and np.allclose(a, [0.2, 0.5])
    a2, _ = p.project([0.5, 0.5], A, b, mask=[True, False, False])
    assert np.allclose(a, a2)


def _random_problem(rng, m):
    th = rng.uniform(0, 2 * np.pi, m)
    A = np.c_[np.cos(th), np.sin(th)] * rng.uniform(0.5, 2.0, (m, 1))
    p = rng.uniform(-0.5, 0.5, 2)
    b = A @ p + rng.uniform(0.0, 0.5, m)
    if rng.random() < 0.15:  # some contradictory sets
        b[0] = A[0] @ p - 0.5
        A = np.vstack([A, -A[0]])
        b = np.r_[b, -(A[0] @ p) - 0.2]
    return rng.uniform(-1.2, 1.2, 2), A, b


def test_persistent_matches_fresh_and_is_silent(capfd):
    rng = np.random.default_rng(1)
    p = SafetyProjector(max_rows=16)
    statuses = set()
    for _ in range(150):
        a_raw, A, b = _random_problem(rng, int(rng.integers(1, 12)))
        a, rec = p.project(a_raw, A, b)
        f, frec = SafetyProjector(max_rows=16).project(a_raw, A, b)
        assert rec.status == frec.status
        assert np.allclose(a, f, atol=1e-4), (rec, frec)
        statuses.add(rec.status)
    assert {"feasible", "projected", "relaxed"} <= statuses
    out, err = capfd.readouterr()
    assert out == "" and err == ""


@pytest.mark.parametrize("records", ["list", "arrays"])
def test_batch_equals_single(records):
    rng = np.random.default_rng(2)
    n, M = 12, 10
    A = np.zeros((n, M, 2))
    b = np.zeros((n, M))
    counts = np.zeros(n, dtype=np.int64)
    a_raw = np.zeros((n, 2))
    for i in range(n):
        ai, Ai, bi = _random_problem(rng, int(rng.integers(0, 8)))
        k = Ai.shape[0]
        A[i, :k], b[i, :k], counts[i], a_raw[i] = Ai, bi, k, ai
    b[3, counts[3]:] = np.nan  # padding content must not matter
    A[4, 0, 0] = np.nan  # a broken sensor in one member
    counts[4] = max(counts[4], 1)
    bp = BatchProjector(n, max_rows=M)
    out, recs = bp.project(a_raw, A, b, counts=counts, records=records)
    for i in range(n):
        k = counts[i]
        a, rec = SafetyProjector(max_rows=M).project(a_raw[i], A[i, :k], b[i, :k])
        r = recs[i] if records == "list" else recs.record(i)
        assert r.status == rec.status
        assert np.allclose(out[i], a, atol=1e-5)
        assert r.active[:k].tolist() == rec.active.tolist()
        if rec.status == "feasible":
            assert out[i].tobytes() == a_raw[i].tobytes()
    assert recs[4].status == "fallback" if records == "list" else recs.status[4] == 3
    assert sum(bp.counters.values()) == n


def test_batch_errors():
    bp = BatchProjector(2, max_rows=2)
    with pytest.raises(ValueError, match="a_raw"):
        bp.project([[0, 0], [np.nan, 0]], np.zeros((2, 1, 2)), np.ones((2, 1)))
    with pytest.raises(ValueError, match="max_rows"):
        bp.project(np.zeros((2, 2)), np.zeros((2, 3, 2)), np.ones((2, 3)))


# --------------------------------------------------------------------------------------
# project_torch
# --------------------------------------------------------------------------------------

torch = pytest.importorskip("torch")


def test_torch_values_match_osqp():
    rng = np.random.default_rng(3)
    B, M = 64, 8
    A = np.zeros((B, M, 2))
    b = np.zeros((B, M))
    mask = np.zeros((B, M), dtype=bool)
    a_raw = np.zeros((B, 2))
    for i in range(B):
        ai, Ai, bi = _random_problem(rng, int(rng.integers(0, 7)))
        k = Ai.shape[0]
        A[i, :k], b[i, :k], mask[i, :k], a_raw[i] = Ai, bi, True, ai
    out, ok = project_torch(torch.tensor(a_raw), torch.tensor(A), torch.tensor(b),
                            torch.tensor(mask), return_feasible=True)
    p = SafetyProjector(max_rows=M)
    for i in range(B):
        a, rec = p.project(a_raw[i], A[i], b[i], mask=mask[i])
        if rec.status == "relaxed":
            assert not ok[i] and out[i].tolist() == [0.0, 0.0]
        else:
            assert ok[i]
            assert np.allclose(out[i].numpy(), a, atol=1e-7)


def _nondegenerate(rng, kind):
    """An instance whose active set is stable: 'free' (a_raw feasible), 'edge' (one row
    active) or 'vertex' (two rows active), with margins on every other row and strictly
    positive multipliers."""
    while True:
        m = 3
        th = rng.uniform(0, 2 * np.pi, m)
        A = np.c_[np.cos(th), np.sin(th)] * rng.uniform(0.5, 2.0, (m, 1))
        b = rng.uniform(0.1, 0.6, m)
        a_raw = rng.uniform(-0.9, 0.9, 2)
        a, d = brute_force(a_raw, A, b, lo=(-1, -1), hi=(1, 1))
        if a is None:
            continue
        G = np.vstack([A, [[1, 0], [0, 1], [-1, 0], [0, -1]]])
        h = np.r_[b, 1, 1, 1, 1]
        r = G @ a - h
        act = np.flatnonzero(r > -1e-9)
        if np.any((r <= -1e-9) & (r > -5e-2)):
            continue
        want = {"free": 0, "edge": 1, "vertex": 2}[kind]
        if len(act) != want or np.any(act >= m):
            continue
        if want:
            mu = np.linalg.lstsq(G[act].T, a_raw - a, rcond=None)[0]
            if np.any(mu < 5e-2):
                continue
        return a_raw, A, b


def test_torch_gradcheck():
    rng = np.random.default_rng(4)
    insts = [_nondegenerate(rng, k) for k in ("free", "edge", "vertex", "edge", "vertex")]
    a_raw = torch.tensor(np.array([x[0] for x in insts]), requires_grad=True)
    A = torch.tensor(np.array([x[1] for x in insts]), requires_grad=True)
    b = torch.tensor(np.array([x[2] for x in insts]), requires_grad=True)
    assert torch.autograd.gradcheck(lambda x, y, z: project_torch(x, y, z), (a_raw, A, b),
                                    eps=1e-6, atol=1e-6)
    # d a_safe / d a_raw: identity when free, a projector of rank 1 on an edge, 0 at a vertex
    J = torch.autograd.functional.jacobian(lambda x: project_torch(x, A, b), a_raw)
    J = torch.stack([J[i, :, i, :] for i in range(len(insts))])
    assert torch.allclose(J[0], torch.eye(2, dtype=J.dtype))
    assert abs(float(torch.linalg.matrix_rank(J[1])) - 1) == 0
    assert torch.allclose(J[2], torch.zeros(2, 2, dtype=J.dtype), atol=1e-12)


def test_torch_infeasible_and_broken_members_fall_back():
    a_raw, A, b = contradictory()
    At = torch.tensor(np.stack([A, A]))
    bt = torch.tensor(np.stack([b, [1.0, np.nan]]))
    out, ok = project_torch(torch.tensor(np.stack([a_raw, a_raw])), At, bt,
                            fallback=(0.2, 0.0), return_feasible=True)
    assert ok.tolist() == [False, False]
    assert out.tolist() == [[0.2, 0.0], [0.2, 0.0]]
    assert torch.isfinite(out).all()
