"""Safety projection of a normalised command ``a = (v, omega)`` (paper Eq. 18).

``a_safe = argmin |a - a_raw|^2  s.t.  A a <= b,  lo <= a <= hi``

The rows ``A a <= b`` (kinds obstacle, vessel, shore, grounding, stability, give_way,
boundary; see :mod:`cdhssrl.safety.kinds`) come from the constraint builder, at most
``max_rows`` of them. The answer is chosen lexicographically:

1. **feasible** - ``a_raw`` satisfies every row (``A a_raw <= b + tol``) and the box: it
   is returned unchanged (bitwise), no solve.
2. **projected** - otherwise the hard QP above is solved with OSQP; the result satisfies
   every row and is the nearest such point. OSQP's own polishing is off (osqp 1.x prints
   from it); instead an exact closed-form active-set polish is applied: with 2 variables
   the optimum is the projection onto one constraint line or the intersection of two,
   so the candidates built from the rows that are (nearly) tight at the OSQP iterate are
   enumerated and the nearest one that satisfies every row to ~1e-9 is returned when it
   is at least as near as the OSQP iterate (up to the solver tolerance). If no candidate
   qualifies, all rows are enumerated; failing that the OSQP iterate (clipped into the
   box) is returned, which satisfies the rows to the solver tolerance (with soft rows;
   without, no exact candidate means the rows contradict each other: step 3). When OSQP stops
   without a verdict (maximum iterations, e.g. on a sliver-thin feasible set) all
   rows are enumerated: a feasible candidate is the exact optimum (status projected,
   ``reason`` says so); none means the rows contradict each other (step 3).
   **Soft rows** (``soft``: a penalty ``w_i > 0`` per row, the give-way rule by default):
   their slack is free in this step too and costs ``w_i s_i^2`` (its own entry of ``P``,
   apart from ``lambda_safe``), so they bend the answer towards them but never make the
   QP infeasible; the answer is then polished to the mixed QP's exact optimum by its KKT
   conditions (:func:`_polish_mixed`). In step 3 they keep their own penalty.
3. **relaxed** - the hard QP is primal infeasible (contradictory rows): the soft QP
   ``min |a - a_raw|^2 + lambda_safe |s|^2  s.t.  A a <= b + s, s >= 0, lo <= a <= hi``
   is solved (``lambda_safe`` is the paper's safety-projection penalty, Table 7 studies
   0.1 .. 2.0). Smaller ``lambda_safe`` tolerates larger violations.
4. **fallback** - OSQP fails on the soft QP (maximum iterations, numerical trouble), an
   exception is raised inside the solve, or
   the rows hold NaN / inf (a broken sensor or state; reason ``"invalid_constraints"``):
   the fallback command (default ``(0, 0)``: stop and hold heading), clipped into the
   box, is returned. A projection never raises in a training loop for world errors and
   never returns NaN.

Caller errors raise ``ValueError`` naming the argument: ``lambda_safe`` not finite and
positive, ``lo > hi``, wrong shapes, more rows than ``max_rows``, NaN in ``a_raw``
(a policy bug). An empty constraint set (0 rows) is the box alone.

Backends: ``backend="native"`` (the default where the row capacity allows, see
:func:`native_capacity`) runs steps 1-4 in the C++ core (``cdhssrl._core.safety``,
``cpp/src/safety_projection.cpp``): OSQP's embedded solver, generated at build time from
the installed osqp package for this QP's fixed shape (embedded mode 2), with the same
settings, warm starts, statuses, polish and fallback, and the batch
(:class:`BatchProjector`) in one call with the GIL released on a thread pool.
``backend="python"`` is this module's osqp-package path, kept as the reference; tests
check the two agree within 1e-6. The relaxed answer (step 3) is polished exactly too
(:func:`_polish_soft`): the soft QP's optimum from the rows violated at the OSQP iterate,
checked by its KKT conditions, so both backends return the exact optimum rather than
OSQP's 1e-5-accurate iterate (which depends on the warm-start history).

Implementation: one persistent OSQP problem per environment with variables
``z = (a_v, a_omega, s_1 .. s_M)`` for ``M = max_rows`` and constraints

* ``A_i a - s_i <= b_i``                (M rows; unused rows: zero coefficients, u = inf)
* ``lo <= a <= hi``                     (2 rows)
* ``0 <= s_i <= 0`` (hard) or ``0 <= s_i <= inf`` (soft)   (M rows)

so steps 2 and 3 differ only in the slack upper bounds. Each projection only updates
``q``, the a-coefficients of ``A`` (fixed sparsity pattern: an explicit entry for every
row's two coefficients even when zero) and ``l``/``u``; ``P = diag(1, 1, lambda_safe ...)``
changes only in :meth:`SafetyProjector.set_lambda_safe`. OSQP warm-starts from the
previous solution (reset after an infeasible or failed solve). The hot path calls the
osqp 1.x solver object directly (``OSQP._solver``) because the public wrappers cost
more than the solve on this tiny problem; it falls back to the public API when that
object is missing.

:func:`project_torch` is a differentiable exact solver of the hard QP for batches of
torch tensors (BarrierNet baseline, end-to-end training).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import osqp
import scipy.sparse as sp

from .kinds import BOX, KINDS, kind_codes

STATUSES: tuple[str, ...] = ("feasible", "projected", "relaxed", "fallback")
"""Projection statuses; ``BatchRecord.status`` holds their index (``uint8``)."""
FEASIBLE, PROJECTED, RELAXED, FALLBACK = range(4)

_INF = 1e30  # OSQP_INFTY
# OSQP settings of both backends (ProjectorSettings in safety_projection.hpp and the
# build-time workspaces of cmake/osqp_projection_codegen.py hold the same): no Ruiz
# equilibration (the builder normalises the rows, P is the identity on a; scaling redid
# it on every update of A, 12 of the 20 us fixed cost), rho 0.3 fixed (no adaptive rho
# refactorisation mid-solve), termination checked every 10 iterations. Measured in
# docs/benchmarks.md, "OSQP settings of the hard QP".
_OSQP_SCALING = 0
_OSQP_RHO = 0.3
_OSQP_ADAPTIVE_RHO = False
_OSQP_CHECK_TERMINATION = 10
_POLISH_TOL = 1e-9  # feasibility tolerance of a polished candidate (absolute, per row)
_BOX_G = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])  # G a <= (hi, -lo)


# --------------------------------------------------------------------------------------
# Records
# --------------------------------------------------------------------------------------


@dataclass
class ProjectionRecord:
    """What one projection did.

    ``active``/``slack`` have one entry per row passed (unused, padded rows: ``False``/0).
    A row is *active* when it binds: ``A_i a_safe - b_i >= -active_tol`` for status
    projected or relaxed (all ``False`` for feasible and fallback). ``slack`` is
    ``max(A_i a_safe - b_i, 0)`` for status relaxed, else 0. ``max_violation`` is
    ``max(0, max_i A_i a_safe - b_i)`` over the finite used rows. ``box_active`` marks the
    components at a bound (projected / relaxed only). ``active_kinds`` names the kinds of
    the active rows (when ``kinds`` were given) followed by ``"box"`` when a bound binds.
    ``solve_time_us`` is the wall time of the solve stage (0 when none ran),
    ``iterations`` the OSQP iterations (hard + soft), ``reason`` why a fallback happened
    (``"invalid_constraints"``, ``"solver: <OSQP status>"``, ``"solver_error: ..."``).
    """

    status: str
    was_safe: bool
    a_raw: np.ndarray
    a_safe: np.ndarray
    active: np.ndarray
    active_kinds: tuple[str, ...]
    slack: np.ndarray
    max_violation: float
    box_active: np.ndarray
    solve_time_us: float
    iterations: int
    reason: str = ""


@dataclass
class BatchRecord:
    """Struct-of-arrays record of a batch projection (``records="arrays"``).

    Same fields as :class:`ProjectionRecord`, stacked over the ``n`` members; ``status``
    holds codes into :data:`STATUSES`, ``kinds`` the row kind codes (or ``None``),
    ``reason`` a list of strings. :meth:`record` builds one member's
    :class:`ProjectionRecord`.
    """

    status: np.ndarray
    was_safe: np.ndarray
    a_raw: np.ndarray
    a_safe: np.ndarray
    active: np.ndarray
    slack: np.ndarray
    max_violation: np.ndarray
    box_active: np.ndarray
    solve_time_us: np.ndarray
    iterations: np.ndarray
    kinds: np.ndarray | None = None
    reason: list[str] = field(default_factory=list)

    def status_names(self) -> list[str]:
        return [STATUSES[c] for c in self.status]

    def active_kinds(self, i: int) -> tuple[str, ...]:
        return _active_kinds(self.active[i], None if self.kinds is None else self.kinds[i],
                             bool(self.box_active[i].any()))

    def record(self, i: int) -> ProjectionRecord:
        return ProjectionRecord(
            status=STATUSES[self.status[i]],
            was_safe=bool(self.was_safe[i]),
            a_raw=self.a_raw[i].copy(),
            a_safe=self.a_safe[i].copy(),
            active=self.active[i].copy(),
            active_kinds=self.active_kinds(i),
            slack=self.slack[i].copy(),
            max_violation=float(self.max_violation[i]),
            box_active=self.box_active[i].copy(),
            solve_time_us=float(self.solve_time_us[i]),
            iterations=int(self.iterations[i]),
            reason=self.reason[i] if self.reason else "",
        )


def _active_kinds(active: np.ndarray, kinds: np.ndarray | None, box: bool) -> tuple[str, ...]:
    names: list[str] = []
    if kinds is not None and active.any():
        names = [KINDS[k] for k in kinds[active]]
    if box:
        names.append(KINDS[BOX])
    return tuple(names)


# --------------------------------------------------------------------------------------
# Argument checks
# --------------------------------------------------------------------------------------


def _check_lambda(x: Any) -> float:
    try:
        lam = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"lambda_safe: expected a positive finite number, got {x!r}") from None
    if not math.isfinite(lam) or lam <= 0.0:
        raise ValueError(f"lambda_safe: expected a positive finite number, got {x!r}")
    return lam


def _check_vec2(x: Any, name: str) -> np.ndarray:
    try:
        v = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected 2 numbers, got {x!r}") from None
    if v.shape != (2,):
        raise ValueError(f"{name}: expected shape (2,), got {v.shape}")
    return v


def _check_box(lo: Any, hi: Any) -> tuple[np.ndarray, np.ndarray]:
    lo_v, hi_v = _check_vec2(lo, "lo"), _check_vec2(hi, "hi")
    if not (np.isfinite(lo_v).all() and np.isfinite(hi_v).all()):
        raise ValueError(f"lo/hi: must be finite, got lo={lo_v}, hi={hi_v}")
    if (lo_v > hi_v).any():
        raise ValueError(f"lo: must be <= hi componentwise, got lo={lo_v}, hi={hi_v}")
    return lo_v, hi_v


def _check_a_raw(a_raw: Any) -> np.ndarray:
    a = _check_vec2(a_raw, "a_raw")
    if not np.isfinite(a).all():
        raise ValueError(f"a_raw: must be finite (a policy bug?), got {a}")
    return a


# --------------------------------------------------------------------------------------
# Exact 2-D polish
# --------------------------------------------------------------------------------------


def _enumerate_nearest(a_raw: np.ndarray, Gs: np.ndarray, hs: np.ndarray, G: np.ndarray,
                       h: np.ndarray) -> np.ndarray | None:
    """Nearest point to ``a_raw`` among the projections onto the lines of ``Gs a = hs``
    and the intersections of pairs of them that satisfies every row of ``G a <= h``."""
    nn = np.einsum("ij,ij->i", Gs, Gs)
    ok = nn > 1e-24
    t = (Gs @ a_raw - hs) / np.where(ok, nn, 1.0)
    c1 = (a_raw - t[:, None] * Gs)[ok]
    k = Gs.shape[0]
    if k >= 2:
        i, j = np.triu_indices(k, 1)
        gi, gj = Gs[i], Gs[j]
        det = gi[:, 0] * gj[:, 1] - gi[:, 1] * gj[:, 0]
        okp = np.abs(det) > 1e-12 * np.sqrt(nn[i] * nn[j])
        if okp.any():
            d = det[okp]
            gi, gj, hi_, hj = gi[okp], gj[okp], hs[i][okp], hs[j][okp]
            c2 = np.empty((d.size, 2))
            c2[:, 0] = (hi_ * gj[:, 1] - hj * gi[:, 1]) / d
            c2[:, 1] = (gi[:, 0] * hj - gj[:, 0] * hi_) / d
            c1 = np.concatenate((c1, c2))
    if c1.shape[0] == 0:
        return None
    viol = (c1 @ G.T - h).max(axis=1)
    feas = viol <= _POLISH_TOL * (1.0 + np.abs(h).max())
    if not feas.any():
        return None
    d2 = ((c1 - a_raw) ** 2).sum(axis=1)
    d2[~feas] = np.inf
    return c1[int(np.argmin(d2))]


def _small_candidates(a0: float, a1: float, rows: list[tuple[float, float, float]]
                      ) -> list[tuple[float, float]]:
    """Line projections and pairwise intersections for a few rows ``(g0, g1, h)``."""
    out: list[tuple[float, float]] = []
    for g0, g1, hh in rows:
        nn = g0 * g0 + g1 * g1
        if nn > 1e-24:
            t = (g0 * a0 + g1 * a1 - hh) / nn
            out.append((a0 - t * g0, a1 - t * g1))
    k = len(rows)
    for i in range(k):
        g0, g1, hh = rows[i]
        for j in range(i + 1, k):
            f0, f1, ff = rows[j]
            det = g0 * f1 - g1 * f0
            if abs(det) > 1e-12 * math.sqrt((g0 * g0 + g1 * g1) * (f0 * f0 + f1 * f1)):
                out.append(((hh * f1 - ff * g1) / det, (g0 * ff - f0 * hh) / det))
    return out


def _polish(a_raw: np.ndarray, G: np.ndarray, h: np.ndarray, x: np.ndarray, guard: float,
            delta: float) -> np.ndarray | None:
    """Exact optimum of the hard 2-D projection from an approximate one ``x``: the
    candidates of the rows nearly tight at ``x`` first, all rows if that fails."""
    r = G @ x - h
    S = np.flatnonzero(r >= -delta)
    if 0 < S.size <= 6:
        a0, a1 = float(a_raw[0]), float(a_raw[1])
        cands = _small_candidates(a0, a1, [(float(G[i, 0]), float(G[i, 1]), float(h[i]))
                                           for i in S])
        if cands:
            C = np.array(cands)
            viol = (C @ G.T - h).max(axis=1)
            d2 = (C[:, 0] - a0) ** 2 + (C[:, 1] - a1) ** 2
            d2[viol > _POLISH_TOL * (1.0 + np.abs(h).max())] = np.inf
            best = int(np.argmin(d2))
            dx = math.hypot(float(x[0]) - a0, float(x[1]) - a1)
            if math.isfinite(d2[best]) and math.sqrt(d2[best]) <= dx + guard:
                return C[best]
    return _enumerate_nearest(a_raw, G, h, G, h)


def _polish_soft(a_raw: np.ndarray, G: np.ndarray, h: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 lam: float, x: np.ndarray, delta: float) -> np.ndarray | None:
    """Exact optimum of the soft QP ``min |a - a_raw|^2 + lam sum max(0, G a - h)^2`` over
    the box from OSQP's approximate one ``x`` (the native core does the same, step for
    step). The objective is strictly convex and continuously differentiable, so a point
    meeting the box's KKT conditions with the exact gradient is the optimum. Candidates:
    the rows violated at ``x`` (``r > delta``) penalised plus every subset of the nearly
    tight ones (``|r| <= delta``, at most 4), each coordinate near a bound free or fixed
    at it; the first candidate passing the KKT test is returned, ``None`` if none does."""
    a0r, a1r = float(a_raw[0]), float(a_raw[1])
    x0, x1 = float(x[0]), float(x[1])
    rows = [(float(G[i, 0]), float(G[i, 1]), float(h[i])) for i in range(G.shape[0])]
    V, T = [], []
    for i, (g0, g1, hh) in enumerate(rows):
        r = g0 * x0 + g1 * x1 - hh
        if r > delta:
            if len(V) == 64:
                return None
            V.append(i)
        elif r >= -delta:
            if len(T) == 4:
                return None
            T.append(i)
    lo0, lo1, hi0, hi1 = float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])
    opts = []
    for xj, lj, hj in ((x0, lo0, hi0), (x1, lo1, hi1)):
        o = [0]
        if xj <= lj + delta:
            o.append(1)
        if xj >= hj - delta:
            o.append(2)
        opts.append(o)
    for mask in range(1 << len(T)):
        H00, H01, H11, r0, r1 = 1.0, 0.0, 1.0, a0r, a1r
        for i in V + [T[t] for t in range(len(T)) if mask & (1 << t)]:
            g0, g1, hh = rows[i]
            H00 += lam * g0 * g0
            H01 += lam * g0 * g1
            H11 += lam * g1 * g1
            r0 += lam * hh * g0
            r1 += lam * hh * g1
        for f0 in opts[0]:
            for f1 in opts[1]:
                if f0 and f1:
                    c0 = lo0 if f0 == 1 else hi0
                    c1 = lo1 if f1 == 1 else hi1
                elif f0:
                    c0 = lo0 if f0 == 1 else hi0
                    c1 = (r1 - H01 * c0) / H11
                elif f1:
                    c1 = lo1 if f1 == 1 else hi1
                    c0 = (r0 - H01 * c1) / H00
                else:
                    det = H00 * H11 - H01 * H01
                    c0 = (H11 * r0 - H01 * r1) / det
                    c1 = (H00 * r1 - H01 * r0) / det
                if not (math.isfinite(c0) and math.isfinite(c1)):
                    continue
                if c0 < lo0 - 1e-12 or c0 > hi0 + 1e-12 or c1 < lo1 - 1e-12 or c1 > hi1 + 1e-12:
                    continue
                c0 = min(max(c0, lo0), hi0)
                c1 = min(max(c1, lo1), hi1)
                d0, d1 = c0 - a0r, c1 - a1r
                sc = 1.0 + abs(d0) + abs(d1)
                for g0, g1, hh in rows:
                    r = g0 * c0 + g1 * c1 - hh
                    if r > 0.0:
                        d0 += lam * r * g0
                        d1 += lam * r * g1
                        sc += lam * r * (abs(g0) + abs(g1))
                tol = 1e-9 * sc
                ok0 = abs(d0) <= tol if f0 == 0 else (d0 >= -tol if f0 == 1 else d0 <= tol)
                ok1 = abs(d1) <= tol if f1 == 0 else (d1 >= -tol if f1 == 1 else d1 <= tol)
                if ok0 and ok1:
                    return np.array([c0, c1])
    return None


def _polish_mixed(a_raw: np.ndarray, G: np.ndarray, h: np.ndarray, w: np.ndarray,
                  x: np.ndarray | None, delta: float) -> np.ndarray | None:
    """Exact optimum of the mixed 2-D QP over the rows ``(G, h, w)`` (the box faces
    included as hard rows): ``min |a - a_raw|^2 + sum_{w_r > 0} w_r max(0, g_r a - h_r)^2``
    s.t. ``g_r a <= h_r`` where ``w_r == 0`` (the native core does the same, step for step).
    Strictly convex and continuously differentiable, so a point feasible for the hard rows
    that meets the KKT conditions with the exact gradient and non-negative multipliers of
    at most two active hard rows is the optimum. Candidates: the soft rows penalised (those
    violated at ``x``, ``r > delta``, plus every subset of the nearly tight ones, at most 4),
    the hard rows active (none, one or two of those with ``r >= -delta`` at ``x``, at most
    6); ``x=None``: every subset of the soft rows (at most 10), every hard row and pair.
    The first candidate passing the KKT test is returned, ``None`` if none does."""
    a0r, a1r = float(a_raw[0]), float(a_raw[1])
    rows = [(float(G[i, 0]), float(G[i, 1]), float(h[i]), float(w[i])) for i in range(G.shape[0])]
    V: list[int] = []
    T: list[int] = []
    Hs: list[int] = []
    for i, (g0, g1, hh, ww) in enumerate(rows):
        r = g0 * float(x[0]) + g1 * float(x[1]) - hh if x is not None else 0.0
        if ww > 0.0:
            if x is not None and r > delta:
                V.append(i)
            elif x is None or r >= -delta:
                T.append(i)
        elif x is None or r >= -delta:
            Hs.append(i)
    if x is not None and (len(T) > 4 or len(Hs) > 6):
        return None
    if x is None and len(T) > 10:
        return None
    ftol = _POLISH_TOL * (1.0 + max((abs(r[2]) for r in rows), default=0.0))
    nh = len(Hs)
    actives = [(-1, -1)] + [(i, -1) for i in range(nh)] + \
        [(i, j) for i in range(nh) for j in range(i + 1, nh)]
    for mask in range(1 << len(T)):
        H00, H01, H11, r0, r1 = 1.0, 0.0, 1.0, a0r, a1r
        for i in V + [T[t] for t in range(len(T)) if mask & (1 << t)]:
            g0, g1, hh, ww = rows[i]
            H00 += ww * g0 * g0
            H01 += ww * g0 * g1
            H11 += ww * g1 * g1
            r0 += ww * hh * g0
            r1 += ww * hh * g1
        det = H00 * H11 - H01 * H01
        for i, j in actives:
            if i < 0:
                c0 = (H11 * r0 - H01 * r1) / det
                c1 = (H00 * r1 - H01 * r0) / det
            elif j < 0:
                g0, g1, ha, _ = rows[Hs[i]]
                y0, y1 = (H11 * r0 - H01 * r1) / det, (H00 * r1 - H01 * r0) / det
                z0, z1 = (H11 * g0 - H01 * g1) / det, (H00 * g1 - H01 * g0) / det
                gz = g0 * z0 + g1 * z1
                if not gz > 1e-24:
                    continue
                mu = (g0 * y0 + g1 * y1 - ha) / gz
                c0, c1 = y0 - mu * z0, y1 - mu * z1
            else:
                g0, g1, ha, _ = rows[Hs[i]]
                f0, f1, hb, _ = rows[Hs[j]]
                dd = g0 * f1 - g1 * f0
                if not abs(dd) > 1e-12 * math.sqrt((g0 * g0 + g1 * g1) * (f0 * f0 + f1 * f1)):
                    continue
                c0 = (ha * f1 - hb * g1) / dd
                c1 = (g0 * hb - f0 * ha) / dd
            if not (math.isfinite(c0) and math.isfinite(c1)):
                continue
            d0, d1 = c0 - a0r, c1 - a1r
            sc = 1.0 + abs(d0) + abs(d1)
            feas = True
            for g0, g1, hh, ww in rows:
                r = g0 * c0 + g1 * c1 - hh
                if ww > 0.0:
                    if r > 0.0:
                        gn = abs(g0) + abs(g1)
                        d0 += ww * r * g0
                        d1 += ww * r * g1
                        # + the rounding of w r: c is solved through I + w g g^T (condition ~ w)
                        sc += ww * r * gn + 1e-6 * ww * ww * gn * gn * (1.0 + abs(c0) + abs(c1) + abs(hh))
                elif r > ftol:
                    feas = False
                    break
            if not feas:
                continue
            tol = 1e-9 * sc
            if i < 0:
                ok = abs(d0) <= tol and abs(d1) <= tol
            elif j < 0:
                g0, g1 = rows[Hs[i]][0], rows[Hs[i]][1]
                mu = -(d0 * g0 + d1 * g1) / (g0 * g0 + g1 * g1)
                ok = mu >= -tol and abs(d0 + mu * g0) <= tol and abs(d1 + mu * g1) <= tol
            else:
                g0, g1 = rows[Hs[i]][0], rows[Hs[i]][1]
                f0, f1 = rows[Hs[j]][0], rows[Hs[j]][1]
                dd = g0 * f1 - g1 * f0
                mu0 = (-d0 * f1 + d1 * f0) / dd
                mu1 = (-g0 * d1 + g1 * d0) / dd
                ok = mu0 >= -tol and mu1 >= -tol
            if ok:
                return np.array([c0, c1])
    return None


# --------------------------------------------------------------------------------------
# Backends
# --------------------------------------------------------------------------------------

BACKENDS: tuple[str, ...] = ("auto", "native", "python")


def native_capacity() -> int:
    """The largest ``max_rows`` the native backend takes (0 without the native core)."""
    try:
        from .. import _core
    except ImportError:  # pragma: no cover - the package always ships its core
        return 0
    caps = getattr(_core.safety, "PROJECTION_CAPACITIES", None)
    return int(max(caps)) if caps else 0


def _resolve_backend(backend: Any, max_rows: int) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {BACKENDS}, got {backend!r}")
    cap = native_capacity()
    if backend == "auto":
        return "native" if max_rows <= cap else "python"
    if backend == "native" and max_rows > cap:
        raise ValueError(f"max_rows: {max_rows} exceeds the native backend's row capacity {cap} "
                         "(CDHSSRL_OSQP_SHAPES at build time); use backend='python'")
    return str(backend)


# --------------------------------------------------------------------------------------
# Single environment
# --------------------------------------------------------------------------------------


class SafetyProjector:
    """Persistent OSQP safety projection for one environment (see the module docstring).

    ``tol`` is the feasibility tolerance of the fast path (step 1), ``active_tol`` the
    tolerance for calling a row active, ``eps`` OSQP's ``eps_abs`` = ``eps_rel``.
    ``counters`` counts the statuses returned. ``backend``: ``"native"`` (C++ core,
    embedded OSQP), ``"python"`` (the osqp package, the reference) or ``"auto"`` (native
    when ``max_rows <= native_capacity()``, else python); :attr:`backend` holds the one
    in use. ``exact_hard``: step 2 by exact enumeration of the 2-D candidates (the
    answer the OSQP iterate is polished to) instead of OSQP; contradictory rows still go
    to OSQP's soft QP. Same answers and statuses, no ADMM iterations for the hard QP.
    """

    def __init__(self, max_rows: int = 32, lambda_safe: float = 1.0,
                 lo: Sequence[float] = (-1.0, -1.0), hi: Sequence[float] = (1.0, 1.0),
                 fallback: Sequence[float] = (0.0, 0.0), eps: float = 1e-4,
                 max_iter: int = 4000, tol: float = 1e-9, active_tol: float = 1e-6,
                 backend: str = "auto", exact_hard: bool = False) -> None:
        if isinstance(max_rows, bool) or not isinstance(max_rows, (int, np.integer)) \
                or max_rows < 0:
            raise ValueError(f"max_rows: expected a non-negative int, got {max_rows!r}")
        self.max_rows = M = int(max_rows)
        self.lambda_safe = _check_lambda(lambda_safe)
        self.lo, self.hi = _check_box(lo, hi)
        fb = _check_vec2(fallback, "fallback")
        if not np.isfinite(fb).all():
            raise ValueError(f"fallback: must be finite, got {fb}")
        self.fallback = fb
        if not (math.isfinite(eps) and eps > 0):
            raise ValueError(f"eps: expected a positive number, got {eps!r}")
        if int(max_iter) < 1:
            raise ValueError(f"max_iter: expected >= 1, got {max_iter!r}")
        for nm, v in (("tol", tol), ("active_tol", active_tol)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{nm}: expected a non-negative number, got {v!r}")
        self.eps, self.max_iter = float(eps), int(max_iter)
        self.tol, self.active_tol = float(tol), float(active_tol)
        self.counters: dict[str, int] = {s: 0 for s in STATUSES}
        self.exact_hard = bool(exact_hard)
        self.backend = _resolve_backend(backend, M)
        self._native: Any = None
        if self.backend == "native":
            from .. import _core

            self._native = _core.safety.OsqpProjector(
                max_rows=M, lambda_safe=self.lambda_safe, lo=tuple(self.lo), hi=tuple(self.hi),
                fallback=tuple(self.fallback), eps=self.eps, max_iter=self.max_iter, tol=self.tol,
                active_tol=self.active_tol, exact_hard=self.exact_hard)
            return

        n, m = 2 + M, 2 * M + 2
        # A in CSC with an explicit, fixed pattern. Column 0: rows 0..M-1 (a_v coefs) and
        # box row M; column 1: rows 0..M-1 and box row M+1; column 2+i: row i (-1) and
        # slack-bound row M+2+i (+1). Setup values are nonzero so no entry is dropped.
        rows0 = np.r_[np.arange(M), M]
        rows1 = np.r_[np.arange(M), M + 1]
        slack_rows = np.stack([np.arange(M), M + 2 + np.arange(M)], axis=1).ravel()
        indices = np.concatenate([rows0, rows1, slack_rows]).astype(np.int64)
        indptr = np.r_[0, M + 1, 2 * M + 2, 2 * M + 2 + 2 * np.arange(1, M + 1)].astype(np.int64)
        data = np.concatenate([np.ones(M + 1), np.ones(M + 1), np.tile([-1.0, 1.0], M)])
        self._Ax = data.copy()
        self._ix0 = np.arange(M)  # positions of the a_v coefficients of rows 0..M-1
        self._ix1 = M + 1 + np.arange(M)  # positions of the a_omega coefficients
        self._Ax[self._ix0] = 0.0
        self._Ax[self._ix1] = 0.0
        Amat = sp.csc_matrix((data, indices, indptr), shape=(m, n))
        P = sp.csc_matrix((np.r_[1.0, 1.0, np.full(M, self.lambda_safe)],
                           np.arange(n), np.arange(n + 1)), shape=(n, n))
        self._l = np.r_[np.full(M, -_INF), self.lo, np.zeros(M)]
        self._u = np.r_[np.full(M, _INF), self.hi, np.zeros(M)]
        self._q = np.zeros(n)
        self._n, self._m = n, m
        self._solver = osqp.OSQP()
        self._solver.setup(P, self._q, Amat, self._l, self._u, verbose=False,
                           polishing=False, eps_abs=self.eps, eps_rel=self.eps,
                           max_iter=self.max_iter, warm_starting=True, scaling=_OSQP_SCALING,
                           rho=_OSQP_RHO, adaptive_rho=_OSQP_ADAPTIVE_RHO,
                           check_termination=_OSQP_CHECK_TERMINATION)
        self._raw = getattr(self._solver, "_solver", None)
        self._push(Ax=self._Ax)
        self._Px = np.r_[1.0, 1.0, np.full(M, self.lambda_safe)]
        self._box_key = (float(self.lo[0]), float(self.lo[1]), float(self.hi[0]),
                         float(self.hi[1]))
        self._need_reset = False

    # -- OSQP plumbing -------------------------------------------------------------

    def _push(self, q: np.ndarray | None = None, l: np.ndarray | None = None,
              u: np.ndarray | None = None, Ax: np.ndarray | None = None,
              Px: np.ndarray | None = None) -> None:
        if self._raw is not None:
            if q is not None or l is not None or u is not None:
                self._raw.update_data_vec(q=q, l=l, u=u)
            if Ax is not None or Px is not None:
                self._raw.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)
        else:  # pragma: no cover - other osqp layouts
            kw = {k: v for k, v in (("q", q), ("l", l), ("u", u), ("Ax", Ax), ("Px", Px))
                  if v is not None}
            self._solver.update(**kw)

    def _run(self) -> tuple[str, np.ndarray, int]:
        if self._raw is not None:
            self._raw.solve()
            info = self._raw.info
            return info.status, self._raw.solution.x, int(info.iter)
        res = self._solver.solve(raise_error=False)  # pragma: no cover
        return res.info.status, res.x, int(res.info.iter)  # pragma: no cover

    def _warm(self, x: np.ndarray) -> None:
        if self._raw is not None:
            self._raw.warm_start(x, np.zeros(self._m))
        else:  # pragma: no cover
            self._solver.warm_start(x=x, y=np.zeros(self._m))

    def set_lambda_safe(self, x: float) -> None:
        """Change the soft-QP penalty (updates ``P`` in place, no re-setup)."""
        lam = _check_lambda(x)
        if lam != self.lambda_safe:
            self.lambda_safe = lam
            if self._native is not None:
                self._native.set_lambda_safe(lam)
            else:
                self._Px = np.r_[1.0, 1.0, np.full(self.max_rows, lam)]
                self._push(Px=self._Px)

    def reset_counters(self) -> None:
        self.counters = {s: 0 for s in STATUSES}

    # -- core --------------------------------------------------------------------------

    def _solve(self, a_raw: np.ndarray, G: np.ndarray, h: np.ndarray, lo: np.ndarray,
               hi: np.ndarray, w: np.ndarray | None = None) -> tuple[np.ndarray, int, str, int]:
        """Steps 2-4 on the used rows ``G a <= h`` (finite, ``a_raw`` infeasible); ``w``
        the rows' soft penalties (0: hard; ``None``: all hard).
        Returns ``(a, status code, reason, iterations)``."""
        if w is not None and not (w > 0.0).any():
            w = None
        if self._native is not None:
            x, st, reason, it = self._native.solve(a_raw, G, h, lo, hi, w)
            return x, int(st), reason, int(it)
        M, k = self.max_rows, G.shape[0]
        key = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        l_new = None
        if key != self._box_key:
            self._l[M:M + 2] = lo
            self._u[M:M + 2] = hi
            l_new = self._l
            self._box_key = key
        Ax = self._Ax
        Ax[self._ix0[:k]] = G[:, 0]
        Ax[self._ix1[:k]] = G[:, 1]
        Ax[self._ix0[k:]] = 0.0
        Ax[self._ix1[k:]] = 0.0
        u = self._u
        u[:k] = h
        u[k:M] = _INF
        u[M + 2:] = 0.0  # hard
        Px = None
        if w is not None:  # soft rows: slack free with its own penalty in P
            u[M + 2:M + 2 + k][w > 0.0] = _INF
        pv = np.full(M, self.lambda_safe)
        if w is not None:
            pv[:k] = np.where(w > 0.0, w, self.lambda_safe)
        if not np.array_equal(pv, self._Px[2:]):
            self._Px[2:] = pv
            Px = self._Px
        q = self._q
        q[:2] = -a_raw
        iters = 0
        Gb = np.concatenate((G, _BOX_G))
        hb = np.concatenate((h, hi, -lo))
        wb = None if w is None else np.r_[w, np.zeros(4)]
        try:
            self._push(q=q, l=l_new, u=u, Ax=Ax, Px=Px)
            status = "primal infeasible"
            if self.exact_hard and wb is not None:
                c = _polish_mixed(a_raw, Gb, hb, wb, None, 0.0)
                if c is not None:
                    return np.clip(c, lo, hi), PROJECTED, "", iters
            elif self.exact_hard:
                Gb = np.concatenate((G, _BOX_G))
                hb = np.concatenate((h, hi, -lo))
                c = _enumerate_nearest(a_raw, Gb, hb, Gb, hb)
                if c is not None:
                    return np.clip(c, lo, hi), PROJECTED, "", iters
            elif self._need_reset:
                self._warm(np.r_[np.clip(a_raw, lo, hi), np.zeros(M)])
                self._need_reset = False
            if not self.exact_hard:
                status, x, it = self._run()
                iters += it
            if status in ("solved", "solved inaccurate"):
                a = np.clip(x[:2], lo, hi)
                if wb is not None:
                    c = _polish_mixed(a_raw, Gb, hb, wb, a, max(1e-3, 100.0 * self.eps))
                    if c is None:
                        c = _polish_mixed(a_raw, Gb, hb, wb, None, 0.0)
                else:
                    c = _polish(a_raw, Gb, hb, a, guard=100.0 * self.eps + 1e-9,
                                delta=max(1e-3, 100.0 * self.eps))
                if c is not None:
                    return np.clip(c, lo, hi), PROJECTED, "", iters
                hard = np.ones(k, dtype=bool) if w is None else ~(w > 0.0)
                viol = max(0.0, float((G[hard] @ a - h[hard]).max())) if hard.any() else 0.0
                # no exact candidate: without soft rows the enumeration was exhaustive, the
                # hard rows contradict each other (to 1e-9): relaxed (native: the same)
                if wb is not None and (status == "solved" or viol <= 10.0 * self.eps):
                    return a, PROJECTED, "", iters
                status = "primal infeasible"  # an inaccurate answer that violates: relax
            if status not in ("primal infeasible", "primal infeasible inaccurate"):
                # OSQP stalled (typically a sliver-thin feasible set). Exhaustive
                # enumeration decides exactly: a feasible candidate is the optimum.
                self._need_reset = True
                c = _polish_mixed(a_raw, Gb, hb, wb, None, 0.0) if wb is not None \
                    else _enumerate_nearest(a_raw, Gb, hb, Gb, hb)
                if c is not None:
                    return np.clip(c, lo, hi), PROJECTED, f"enumerated after: {status}", iters
            # Soft QP: same problem, slack upper bounds +inf.
            u[M + 2:] = _INF
            self._push(u=u)
            a0 = np.clip(a_raw, lo, hi)
            s0 = np.zeros(M)
            if k:
                s0[:k] = np.maximum(G @ a0 - h, 0.0)
            self._warm(np.r_[a0, s0])
            status, x, it = self._run()
            iters += it
            if status in ("solved", "solved inaccurate") and np.isfinite(x[:2]).all():
                a = np.clip(x[:2], lo, hi)
                if wb is not None:
                    # every row penalised: soft rows by their own weight, the others by lambda_safe
                    wb[:k] = np.where(w > 0.0, w, self.lambda_safe)
                    c = _polish_mixed(a_raw, Gb, hb, wb, a, max(1e-3, 100.0 * self.eps))
                    if c is not None:
                        c = np.clip(c, lo, hi)
                else:
                    c = _polish_soft(a_raw, G, h, lo, hi, self.lambda_safe, a,
                                     max(1e-3, 100.0 * self.eps))
                return (a if c is None else c), RELAXED, "", iters
            self._need_reset = True
            return self._fallback(lo, hi), FALLBACK, f"solver: {status} (soft QP)", iters
        except Exception as exc:  # noqa: BLE001 - never raise in a training loop
            self._need_reset = True
            return self._fallback(lo, hi), FALLBACK, f"solver_error: {exc}", iters

    def _fallback(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        return np.clip(self.fallback, lo, hi)

    def _rows(self, A: Any, b: Any, count: Any, mask: Any) -> tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray | None]:
        A_ = np.asarray(A, dtype=np.float64)
        b_ = np.asarray(b, dtype=np.float64)
        if A_.size == 0 and A_.ndim <= 2 and b_.size == 0:
            A_ = A_.reshape(0, 2)
            b_ = b_.reshape(0)
        if A_.ndim != 2 or A_.shape[1] != 2:
            raise ValueError(f"A: expected shape (m, 2), got {A_.shape}")
        m = A_.shape[0]
        if b_.shape != (m,):
            raise ValueError(f"b: expected shape ({m},), got {b_.shape}")
        if m > self.max_rows:
            raise ValueError(f"A: {m} rows exceed max_rows={self.max_rows}")
        used = None
        if count is not None and mask is not None:
            raise ValueError("count/mask: give at most one of them")
        if count is not None:
            c = int(count)
            if not 0 <= c <= m:
                raise ValueError(f"count: expected 0..{m}, got {count!r}")
            if c < m:
                used = np.zeros(m, dtype=bool)
                used[:c] = True
        elif mask is not None:
            used = np.asarray(mask, dtype=bool)
            if used.shape != (m,):
                raise ValueError(f"mask: expected shape ({m},), got {used.shape}")
        return A_, b_, used

    def project(self, a_raw: Any, A: Any, b: Any, kinds: Any = None, lo: Any = None,
                hi: Any = None, *, count: int | None = None,
                mask: Any = None, soft: Any = None) -> tuple[np.ndarray, ProjectionRecord]:
        """Safe action for ``a_raw`` under the rows ``A a <= b`` and the box.

        ``A`` is ``(m, 2)``, ``b`` ``(m,)`` with ``m <= max_rows``; ``count`` (the first
        rows are used) or ``mask`` (bool per row) marks padded rows as unused. ``kinds``
        are names or codes per row. ``lo``/``hi`` override the box for this call.
        ``soft`` ``(m,)``: 0 for a hard row, else a soft row's penalty ``w``: the row adds
        ``w max(0, A_i a - b_i)^2`` to the objective instead of constraining (it never
        makes the QP infeasible; its violation is reported as slack, not in
        ``max_violation``); a negative or non-finite ``w`` is an invalid row (fallback).
        Returns ``(a_safe, record)``; ``a_safe`` is a new float64 array of shape (2,).
        """
        a = _check_a_raw(a_raw)
        A_, b_, used = self._rows(A, b, count, mask)
        m = A_.shape[0]
        w_ = None
        if soft is not None:
            w_ = np.asarray(soft, dtype=np.float64)
            if w_.shape != (m,):
                raise ValueError(f"soft: expected shape ({m},), got {w_.shape}")
        kc = None if kinds is None else kind_codes(kinds, m)
        if lo is None and hi is None:
            lo_v, hi_v = self.lo, self.hi
        else:
            lo_v, hi_v = _check_box(self.lo if lo is None else lo, self.hi if hi is None else hi)
        if self._native is not None:
            # Checks, fast path, solve and the record's fields in one native call.
            out, st, iters, dt, reason, active, slack, maxv, box = self._native.project_record(
                a, A_, b_, None if used is None else used.view(np.uint8), lo_v, hi_v, w_)
            self.counters[STATUSES[st]] += 1
            if st == FEASIBLE:
                return out, ProjectionRecord(
                    status="feasible", was_safe=True, a_raw=a, a_safe=out.copy(), active=active,
                    active_kinds=(), slack=slack, max_violation=maxv, box_active=box,
                    solve_time_us=0.0, iterations=0)
            return out, ProjectionRecord(
                status=STATUSES[st], was_safe=False, a_raw=a, a_safe=out.copy(), active=active,
                active_kinds=_active_kinds(active, kc, bool(box.any())), slack=slack,
                max_violation=maxv, box_active=box, solve_time_us=dt, iterations=iters,
                reason=reason)
        G, h = (A_, b_) if used is None else (A_[used], b_[used])
        w = None if w_ is None else (w_ if used is None else w_[used])

        if not (np.isfinite(G).all() and np.isfinite(h).all()) or \
                (w is not None and not (np.isfinite(w).all() and (w >= 0.0).all())):
            out = self._fallback(lo_v, hi_v)
            return out, self._record(FALLBACK, False, a, out, A_, b_, used, kc, lo_v, hi_v,
                                     0.0, 0, "invalid_constraints", w_)
        r = G @ a - h
        rmax = float(r.max()) if r.size else -math.inf
        if rmax <= self.tol and lo_v[0] <= a[0] <= hi_v[0] and lo_v[1] <= a[1] <= hi_v[1]:
            out = a.copy()
            self.counters["feasible"] += 1
            return out, ProjectionRecord(
                status="feasible", was_safe=True, a_raw=a, a_safe=out.copy(),
                active=np.zeros(m, dtype=bool), active_kinds=(), slack=np.zeros(m),
                max_violation=max(0.0, rmax), box_active=np.zeros(2, dtype=bool),
                solve_time_us=0.0, iterations=0)
        t0 = time.perf_counter()
        out, st, reason, iters = self._solve(a, G, h, lo_v, hi_v, w)
        dt = (time.perf_counter() - t0) * 1e6
        return out, self._record(st, False, a, out, A_, b_, used, kc, lo_v, hi_v, dt, iters,
                                 reason, w_)

    def _record(self, st: int, was_safe: bool, a: np.ndarray, out: np.ndarray, A: np.ndarray,
                b: np.ndarray, used: np.ndarray | None, kc: np.ndarray | None, lo: np.ndarray,
                hi: np.ndarray, dt: float, iters: int, reason: str,
                soft: np.ndarray | None = None) -> ProjectionRecord:
        self.counters[STATUSES[st]] += 1
        return self._make_record(st, was_safe, a, out, A, b, used, kc, lo, hi, dt, iters, reason,
                                 soft)

    def _make_record(self, st: int, was_safe: bool, a: np.ndarray, out: np.ndarray, A: np.ndarray,
                     b: np.ndarray, used: np.ndarray | None, kc: np.ndarray | None, lo: np.ndarray,
                     hi: np.ndarray, dt: float, iters: int, reason: str,
                     soft: np.ndarray | None = None) -> ProjectionRecord:
        m = A.shape[0]
        with np.errstate(invalid="ignore"):
            r = A @ out - b if m else np.zeros(0)
        ok = np.isfinite(r)
        if used is not None:
            ok &= used
        rv = np.where(ok, r, -np.inf)
        sft = np.zeros(m, dtype=bool) if soft is None else np.asarray(soft) > 0.0
        rh = np.where(sft, -np.inf, rv)  # a soft row's violation is slack, not a violation
        max_violation = max(0.0, float(rh.max())) if m else 0.0
        if st in (PROJECTED, RELAXED):
            active = rv >= -self.active_tol
            box_active = (out <= lo + self.active_tol) | (out >= hi - self.active_tol)
        else:
            active = np.zeros(m, dtype=bool)
            box_active = np.zeros(2, dtype=bool)
        slack = np.maximum(rv, 0.0) if st == RELAXED else \
            (np.where(sft, np.maximum(rv, 0.0), 0.0) if st == PROJECTED else np.zeros(m))
        return ProjectionRecord(
            status=STATUSES[st], was_safe=was_safe, a_raw=a, a_safe=out.copy(), active=active,
            active_kinds=_active_kinds(active, kc, bool(box_active.any())), slack=slack,
            max_violation=max_violation, box_active=box_active, solve_time_us=dt,
            iterations=iters, reason=reason)


# --------------------------------------------------------------------------------------
# Batch
# --------------------------------------------------------------------------------------


class BatchProjector:
    """``n`` persistent :class:`SafetyProjector` s (one per environment) behind a
    vectorised feasibility check: only the members whose raw action is unsafe call OSQP.
    Keyword arguments are those of :class:`SafetyProjector`. Native backend: the whole
    batch is one call with the GIL released on a pool of ``threads`` native threads
    (default ``min(n, 2)``, as :class:`cdhssrl.envs.BatchVecEnv`)."""

    def __init__(self, n: int, threads: int | None = None, **kwargs: Any) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n: expected a positive int, got {n!r}")
        self.n = int(n)
        if threads is None:  # as BatchVecEnv's native pool: 2 (this machine's cores)
            import os

            threads = min(self.n, 2, os.cpu_count() or 1)
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
            raise ValueError(f"threads: expected a positive int, got {threads!r}")
        self.threads = int(threads)
        # One member validates the arguments and resolves the backend.
        p0 = SafetyProjector(**kwargs)
        self.backend = p0.backend
        self._native: Any = None
        if self.backend == "native":
            from .. import _core

            self._native = _core.safety.BatchOsqpProjector(
                self.n, max_rows=p0.max_rows, lambda_safe=p0.lambda_safe, lo=tuple(p0.lo),
                hi=tuple(p0.hi), fallback=tuple(p0.fallback), eps=p0.eps, max_iter=p0.max_iter,
                tol=p0.tol, active_tol=p0.active_tol, exact_hard=p0.exact_hard, threads=self.threads)
            #: the per-member projectors (python backend only; the native members live in C++)
            self.projectors: list[SafetyProjector] = []
        else:
            self.projectors = [p0] + [SafetyProjector(**kwargs) for _ in range(self.n - 1)]
        self._lambda = p0.lambda_safe
        self.max_rows, self.lo, self.hi = p0.max_rows, p0.lo, p0.hi
        self.tol, self.active_tol, self.fallback = p0.tol, p0.active_tol, p0.fallback
        self.counters: dict[str, int] = {s: 0 for s in STATUSES}

    @property
    def lambda_safe(self) -> float:
        return self._lambda

    def set_lambda_safe(self, x: float) -> None:
        lam = _check_lambda(x)
        self._lambda = lam
        if self._native is not None:
            self._native.set_lambda_safe(lam)
        for p in self.projectors:
            p.set_lambda_safe(lam)

    def reset_counters(self) -> None:
        self.counters = {s: 0 for s in STATUSES}

    def project(self, a_raw: Any, A: Any, b: Any, counts: Any = None, mask: Any = None,
                kinds: Any = None, lo: Any = None, hi: Any = None,
                records: str = "list", soft: Any = None) -> tuple[np.ndarray, Any]:
        """Project ``a_raw`` ``(n, 2)`` under ``A`` ``(n, M, 2)``, ``b`` ``(n, M)``.

        ``counts`` ``(n,)`` (first rows used) or ``mask`` ``(n, M)`` bool marks the used
        rows (default: all); ``kinds`` ``(n, M)`` codes. ``lo``/``hi``: ``(2,)`` for the
        whole batch. ``records="list"`` gives a list of :class:`ProjectionRecord`,
        ``"arrays"`` one :class:`BatchRecord` (cheaper). ``soft`` ``(n, M)``: the rows'
        soft penalties (0: hard; see :meth:`SafetyProjector.project`). Feasible members
        get their raw action back bitwise and ``solve_time_us = 0``.
        """
        n = self.n
        a = np.asarray(a_raw, dtype=np.float64)
        if a.shape != (n, 2):
            raise ValueError(f"a_raw: expected shape ({n}, 2), got {a.shape}")
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
            raise ValueError(f"a_raw: non-finite actions at members {bad.tolist()} "
                             "(a policy bug?)")
        A_ = np.asarray(A, dtype=np.float64)
        b_ = np.asarray(b, dtype=np.float64)
        if A_.ndim != 3 or A_.shape[0] != n or A_.shape[2] != 2:
            raise ValueError(f"A: expected shape ({n}, M, 2), got {A_.shape}")
        M = A_.shape[1]
        if M > self.max_rows:
            raise ValueError(f"A: {M} rows exceed max_rows={self.max_rows}")
        if b_.shape != (n, M):
            raise ValueError(f"b: expected shape ({n}, {M}), got {b_.shape}")
        if counts is not None and mask is not None:
            raise ValueError("counts/mask: give at most one of them")
        if counts is not None:
            c = np.asarray(counts)
            if c.shape != (n,) or c.dtype.kind not in "iu" or (c < 0).any() or (c > M).any():
                raise ValueError(f"counts: expected {n} ints in 0..{M}")
            used = np.arange(M)[None, :] < c[:, None]
        elif mask is not None:
            used = np.asarray(mask, dtype=bool)
            if used.shape != (n, M):
                raise ValueError(f"mask: expected shape ({n}, {M}), got {used.shape}")
        else:
            used = np.ones((n, M), dtype=bool)
        kc = None
        if kinds is not None:
            kc = np.asarray(kinds)
            if kc.shape != (n, M):
                raise ValueError(f"kinds: expected shape ({n}, {M}), got {kc.shape}")
            if kc.dtype.kind not in "iu" or (kc.size and (kc.min() < 0 or kc.max() >= len(KINDS))):
                raise ValueError(f"kinds: expected codes in 0..{len(KINDS) - 1}")
            kc = kc.astype(np.uint8)
        if lo is None and hi is None:
            lo_v, hi_v = self.lo, self.hi
        else:
            lo_v, hi_v = _check_box(self.lo if lo is None else lo, self.hi if hi is None else hi)
        w_ = None
        if soft is not None:
            w_ = np.ascontiguousarray(soft, dtype=np.float64)
            if w_.shape != (n, M):
                raise ValueError(f"soft: expected shape ({n}, {M}), got {w_.shape}")

        # Vectorised step 1 (and the invalid-row check).
        finite = np.isfinite(A_).all(axis=2) & np.isfinite(b_)
        if w_ is not None:
            finite &= np.isfinite(w_) & (w_ >= 0.0)
        invalid = (used & ~finite).any(axis=1)
        with np.errstate(invalid="ignore", over="ignore"):
            r = np.einsum("nmk,nk->nm", A_, a) - b_
        rv = np.where(used & finite, r, -np.inf)
        rmax = rv.max(axis=1) if M else np.full(n, -np.inf)
        in_box = ((a >= lo_v) & (a <= hi_v)).all(axis=1)
        safe = (rmax <= self.tol) & in_box & ~invalid

        if self._native is not None:
            out, status, iters, times, reason = self._native.project(
                a, A_, b_, used.view(np.uint8) if used.flags.c_contiguous else used.astype(np.uint8),
                lo_v, hi_v, w_)
            safe = status == FEASIBLE
            for st in range(4):
                cnt = int((status == st).sum())
                if cnt:
                    self.counters[STATUSES[st]] += cnt
            return self._records(a, A_, b_, used, finite, kc, lo_v, hi_v, out, status, safe, iters,
                                 times, reason, records, w_)

        out = a.copy()
        status = np.zeros(n, dtype=np.uint8)
        iters = np.zeros(n, dtype=np.int64)
        times = np.zeros(n)
        reason = [""] * n
        fb = np.clip(self.fallback, lo_v, hi_v)
        for i in np.flatnonzero(invalid):
            out[i] = fb
            status[i] = FALLBACK
            reason[i] = "invalid_constraints"
        for i in np.flatnonzero(~safe & ~invalid):
            u = used[i]
            G, h = A_[i][u], b_[i][u]
            t0 = time.perf_counter()
            x, st, why, it = self.projectors[i]._solve(a[i], G, h, lo_v, hi_v,
                                                        None if w_ is None else w_[i][u])
            times[i] = (time.perf_counter() - t0) * 1e6
            out[i], status[i], reason[i], iters[i] = x, st, why, it
        for st in range(4):
            cnt = int((status == st).sum())
            if cnt:
                self.counters[STATUSES[st]] += cnt
                # keep the members' own counters in step too
        for i in range(n):
            self.projectors[i].counters[STATUSES[status[i]]] += 1
        return self._records(a, A_, b_, used, finite, kc, lo_v, hi_v, out, status, safe, iters,
                             times, reason, records, w_)

    def _records(self, a: np.ndarray, A_: np.ndarray, b_: np.ndarray, used: np.ndarray,
                 finite: np.ndarray, kc: np.ndarray | None, lo_v: np.ndarray, hi_v: np.ndarray,
                 out: np.ndarray, status: np.ndarray, safe: np.ndarray, iters: np.ndarray,
                 times: np.ndarray, reason: list[str], records: str,
                 soft: np.ndarray | None = None) -> tuple[np.ndarray, Any]:
        n, M = a.shape[0], A_.shape[1]
        # Records (vectorised).
        solved = (status == PROJECTED) | (status == RELAXED)
        with np.errstate(invalid="ignore", over="ignore"):
            ro = np.einsum("nmk,nk->nm", A_, out) - b_
        rvo = np.where(used & finite, ro, -np.inf)
        sft = np.zeros((n, M), dtype=bool) if soft is None else soft > 0.0
        maxv = np.maximum(np.where(sft, -np.inf, rvo).max(axis=1), 0.0) if M else np.zeros(n)
        active = (rvo >= -self.active_tol) & solved[:, None]
        box_active = ((out <= lo_v + self.active_tol) | (out >= hi_v - self.active_tol)) \
            & solved[:, None]
        slack = np.where((status == RELAXED)[:, None] | (sft & (status == PROJECTED)[:, None]),
                         np.maximum(rvo, 0.0), 0.0)
        rec = BatchRecord(status=status, was_safe=safe, a_raw=a, a_safe=out.copy(),
                          active=active, slack=slack, max_violation=maxv,
                          box_active=box_active, solve_time_us=times, iterations=iters,
                          kinds=kc, reason=reason)
        if records == "arrays":
            return out, rec
        if records != "list":
            raise ValueError(f"records: expected 'list' or 'arrays', got {records!r}")
        return out, [rec.record(i) for i in range(n)]


# --------------------------------------------------------------------------------------
# Differentiable exact projection (torch)
# --------------------------------------------------------------------------------------


def project_torch(a_raw: Any, A: Any, b: Any, mask: Any = None, lo: Any = (-1.0, -1.0),
                  hi: Any = (1.0, 1.0), *, fallback: Any = (0.0, 0.0), tol: float | None = None,
                  return_feasible: bool = False) -> Any:
    """Exact, differentiable solution of the hard QP for a batch of torch tensors.

    ``a_raw`` ``(B, 2)``, ``A`` ``(B, M, 2)``, ``b`` ``(B, M)``, ``mask`` ``(B, M)`` bool
    (used rows; default all), ``lo``/``hi`` ``(2,)`` or ``(B, 2)``. With 2 variables the
    optimum is ``a_raw`` (if feasible), the projection onto one constraint line, or the
    intersection of two (the 4 box faces are rows too): all candidates are built in closed
    form in a batched way and the feasible one nearest ``a_raw`` is kept (feasibility
    within ``tol * (1 + |b|)``, default 1e-9 in float64, 1e-5 otherwise). Gradients flow
    through the chosen candidate's closed form (w.r.t. ``a_raw``, ``A``, ``b``, ``lo``,
    ``hi``); they are those of the exact solution wherever the active set is locally
    constant. Members with no feasible candidate (contradictory rows, or non-finite rows)
    get the fallback action clipped into the box, with zero gradient; pass
    ``return_feasible=True`` to also get the ``(B,)`` bool tensor of solved members.
    """
    import torch

    a_raw = torch.as_tensor(a_raw)
    dtype, dev = a_raw.dtype, a_raw.device
    if not dtype.is_floating_point:
        a_raw = a_raw.to(torch.get_default_dtype())
        dtype = a_raw.dtype
    A = torch.as_tensor(A, dtype=dtype, device=dev)
    b = torch.as_tensor(b, dtype=dtype, device=dev)
    if a_raw.ndim != 2 or a_raw.shape[1] != 2:
        raise ValueError(f"a_raw: expected shape (B, 2), got {tuple(a_raw.shape)}")
    B = a_raw.shape[0]
    if A.ndim != 3 or A.shape[0] != B or A.shape[2] != 2:
        raise ValueError(f"A: expected shape ({B}, M, 2), got {tuple(A.shape)}")
    M = A.shape[1]
    if tuple(b.shape) != (B, M):
        raise ValueError(f"b: expected shape ({B}, {M}), got {tuple(b.shape)}")
    if mask is None:
        mask = torch.ones(B, M, dtype=torch.bool, device=dev)
    else:
        mask = torch.as_tensor(mask, dtype=torch.bool, device=dev)
        if tuple(mask.shape) != (B, M):
            raise ValueError(f"mask: expected shape ({B}, {M}), got {tuple(mask.shape)}")
    lo_t = torch.as_tensor(lo, dtype=dtype, device=dev).expand(B, 2)
    hi_t = torch.as_tensor(hi, dtype=dtype, device=dev).expand(B, 2)
    if bool((lo_t > hi_t).any()):
        raise ValueError("lo: must be <= hi componentwise")
    if tol is None:
        tol = 1e-9 if dtype == torch.float64 else 1e-5

    box_G = torch.tensor([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]], dtype=dtype,
                         device=dev).expand(B, 4, 2)
    G = torch.cat([A, box_G], dim=1)  # (B, K, 2)
    h = torch.cat([b, hi_t, -lo_t], dim=1)  # (B, K)
    finite_row = torch.isfinite(G).all(-1) & torch.isfinite(h)
    valid = torch.cat([mask, torch.ones(B, 4, dtype=torch.bool, device=dev)], dim=1)
    broken = (valid & ~finite_row).any(1)
    # Unused (or broken) rows become 0 a <= 1: always satisfied, never a candidate.
    G = torch.where(valid[..., None] & finite_row[..., None], G, torch.zeros_like(G))
    h = torch.where(valid & finite_row, h, torch.ones_like(h))
    K = G.shape[1]

    nn = (G * G).sum(-1)  # (B, K)
    okl = valid & (nn > 1e-24)
    t = ((G * a_raw[:, None, :]).sum(-1) - h) / torch.where(okl, nn, torch.ones_like(nn))
    c1 = a_raw[:, None, :] - t[..., None] * G  # (B, K, 2)
    ii, jj = torch.triu_indices(K, K, 1, device=dev)
    gi, gj, hi_, hj = G[:, ii], G[:, jj], h[:, ii], h[:, jj]
    det = gi[..., 0] * gj[..., 1] - gi[..., 1] * gj[..., 0]
    okp = okl[:, ii] & okl[:, jj] & (det.abs() > 1e-12 * torch.sqrt(nn[:, ii] * nn[:, jj]))
    det_s = torch.where(okp, det, torch.ones_like(det))
    c2 = torch.stack([(hi_ * gj[..., 1] - hj * gi[..., 1]) / det_s,
                      (gi[..., 0] * hj - gj[..., 0] * hi_) / det_s], dim=-1)
    C = torch.cat([a_raw[:, None, :], c1, c2], dim=1)  # (B, 1 + K + K(K-1)/2, 2)
    okc = torch.cat([torch.ones(B, 1, dtype=torch.bool, device=dev), okl, okp], dim=1)

    with torch.no_grad():
        Cd, Gd, hd = C.detach(), G.detach(), h.detach()
        viol = (torch.einsum("bck,bmk->bcm", Cd, Gd) - hd[:, None, :]
                - tol * (1.0 + hd.abs())[:, None, :]).amax(-1)
        feas = okc & (viol <= 0) & torch.isfinite(Cd).all(-1)
        d2 = ((Cd - a_raw.detach()[:, None, :]) ** 2).sum(-1)
        d2 = torch.where(feas, d2, torch.full_like(d2, math.inf))
        best = d2.argmin(1)
        solved = feas.any(1) & ~broken
    out = C.gather(1, best[:, None, None].expand(B, 1, 2))[:, 0]
    fb = torch.as_tensor(fallback, dtype=dtype, device=dev).expand(B, 2)
    fb = torch.minimum(torch.maximum(fb, lo_t.detach()), hi_t.detach())
    out = torch.where(solved[:, None], out, fb)
    return (out, solved) if return_feasible else out
