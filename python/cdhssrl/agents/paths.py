"""Waypoint paths on the cost map, their evolutionary operators, and the path tracker.

Shared by the evolutionary baselines (HEA-PPO, IMTCMO). Everything is vectorised over a
population in numpy: a population is ``(P, K, 2)`` world coordinates, ``K`` waypoints
from the start (index 0) to the goal (index ``K - 1``); every operator changes only the
interior ``1 .. K-2``, so the endpoints stay where they are.

:class:`PathProblem` scores a population on an episode's cost map
(``env.spec_.costmap``: the fused cost ``G``, the lethal mask, the domain layer): each
segment is sampled every ``sample_spacing`` metres and per path it returns

- objectives ``(length [m], cost = integral of G ds [m], energy = integral of e(domain) ds)``;
  ``e`` is the time per metre at the domain's nominal speed (water 1 / 0.46, transition
  1 / 0.5, land 1 / 1.5 s/m: the environment's ``nominal_speed_*``, docs/architecture.md),
  so energy is the time at full command, i.e. the sum of ``|a|^2 dt`` the metric EC counts;
- constraint violations ``(lethal length [m], max(0, energy - budget))``; the budget is
  ``energy_budget`` times the energy of the straight line from start to goal.

:class:`PathTracker` is the shared tracking controller
(:class:`~cdhssrl.controllers.ReferenceController`: regulated pure pursuit, speed
schedule, footprint window, vessel avoidance, the environment's mode switch) following a
given path instead of the environment's plan: densified to one point per cell and passed
through the reference's clearance smoother, as the reference does with its own plan.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..controllers import ReferenceController

__all__ = ["OPERATORS", "PathProblem", "PathTracker", "apply_operator", "crowding_distance", "densify",
           "initial_population", "knee_point", "nondominated_ranks", "tournament"]

#: Seconds per metre at the nominal speed of each domain (water, transition, land).
ENERGY_PER_METRE = (1.0 / 0.46, 1.0 / 0.5, 1.0 / 1.5)


class PathProblem:
    """Objectives and constraint violations of waypoint paths on one map (module docstring).

    Args:
        G, lethal, domain: ``(ny, nx)`` layers of the cost map.
        resolution, x0, y0: the grid geometry (cell ``(iy, ix)`` covers
            ``x0 + ix res .. x0 + (ix + 1) res``).
        start, goal: ``(2,)`` world points.
        energy_budget: the budget as a multiple of the straight line's energy (> 0).
        sample_spacing: metres between samples along a segment.
    """

    def __init__(self, G: np.ndarray, lethal: np.ndarray, domain: np.ndarray, resolution: float, x0: float,
                 y0: float, start: Any, goal: Any, *, energy_budget: float = 1.5,
                 sample_spacing: float | None = None) -> None:
        self.G = np.asarray(G, dtype=np.float64)
        self.lethal = np.asarray(lethal, dtype=bool)
        self.domain = np.asarray(domain, dtype=np.int64)
        if self.G.shape != self.lethal.shape or self.G.shape != self.domain.shape or self.G.ndim != 2:
            raise ValueError(f"G, lethal, domain: expected equal 2-D shapes, got {self.G.shape}, "
                             f"{self.lethal.shape}, {self.domain.shape}")
        if not energy_budget > 0:
            raise ValueError(f"energy_budget: expected a positive value, got {energy_budget!r}")
        self.res, self.x0, self.y0 = float(resolution), float(x0), float(y0)
        self.start = np.asarray(start, dtype=np.float64)[:2]
        self.goal = np.asarray(goal, dtype=np.float64)[:2]
        self.spacing = float(sample_spacing if sample_spacing is not None else 0.5 * self.res)
        self.e = np.asarray(ENERGY_PER_METRE)
        ny, nx = self.G.shape
        self.lo = np.array([self.x0, self.y0])
        self.hi = np.array([self.x0 + nx * self.res, self.y0 + ny * self.res])
        line = np.stack([self.start, self.goal])[None]
        self.straight_energy = float(self._integrals(line)[2][0])
        self.budget = float(energy_budget) * max(self.straight_energy, 1e-9)

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> PathProblem:
        """The problem of a reset :class:`~cdhssrl.envs.NavigationEnv`: its cost map, the
        robot's position now and the episode's goal."""
        base = getattr(env, "unwrapped", env)
        spec = base.spec_
        cm = spec.costmap
        g = cm.geometry
        x, y, _ = base.robot_pose
        return cls(np.asarray(cm.G), np.asarray(cm.lethal) != 0, np.asarray(cm.domain), g.resolution, g.x0, g.y0,
                   (x, y), spec.goal, **kwargs)

    def clip(self, pop: np.ndarray) -> np.ndarray:
        """Waypoints clipped into the map (in place; returns ``pop``)."""
        eps = 1e-6
        np.clip(pop, self.lo + eps, self.hi - eps, out=pop)
        return pop

    def _integrals(self, pop: np.ndarray) -> tuple[np.ndarray, ...]:
        P, K, _ = pop.shape
        seg = np.diff(pop, axis=1)  # (P, K-1, 2)
        L = np.hypot(seg[..., 0], seg[..., 1])  # (P, K-1)
        S = max(int(np.ceil(L.max() / self.spacing)) if L.size else 1, 1)
        t = (np.arange(S) + 0.5) / S  # midpoints of S equal pieces per segment
        pts = pop[:, :-1, None, :] + seg[:, :, None, :] * t[None, None, :, None]  # (P, K-1, S, 2)
        ds = (L / S)[:, :, None]
        ix = np.floor((pts[..., 0] - self.x0) / self.res).astype(np.int64)
        iy = np.floor((pts[..., 1] - self.y0) / self.res).astype(np.int64)
        ny, nx = self.G.shape
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        ixc, iyc = np.clip(ix, 0, nx - 1), np.clip(iy, 0, ny - 1)
        cost = np.where(inside, self.G[iyc, ixc], 1.0)
        bad = ~inside | self.lethal[iyc, ixc]
        en = self.e[self.domain[iyc, ixc]]
        length = L.sum(1)
        return length, (cost * ds).sum((1, 2)), (en * ds).sum((1, 2)), (bad * ds).sum((1, 2))

    def evaluate(self, pop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``pop (P, K, 2)`` -> objectives ``(P, 3)`` (length, cost, energy) and violations
        ``(P, 2)`` (lethal length, energy over budget)."""
        pop = np.asarray(pop, dtype=np.float64)
        if pop.ndim != 3 or pop.shape[2] != 2 or pop.shape[1] < 2:
            raise ValueError(f"pop: expected shape (P, K >= 2, 2), got {pop.shape}")
        length, cost, energy, bad = self._integrals(pop)
        f = np.stack([length, cost, energy], 1)
        cv = np.stack([bad, np.maximum(energy - self.budget, 0.0)], 1)
        return f, cv

    def total_violation(self, cv: np.ndarray) -> np.ndarray:
        """One number per path: lethal metres plus the energy excess in land-metres."""
        return cv[:, 0] + cv[:, 1] / self.e[2]


def initial_population(problem: PathProblem, size: int, n_waypoints: int, sigma: float,
                       rng: np.random.Generator) -> np.ndarray:
    """``size`` paths of ``n_waypoints`` points: the straight line from start to goal
    (member 0) and copies with Gaussian noise (std ``sigma`` metres) on the interior."""
    if size < 1 or n_waypoints < 2:
        raise ValueError(f"size, n_waypoints: expected >= 1 and >= 2, got {size!r}, {n_waypoints!r}")
    t = np.linspace(0.0, 1.0, n_waypoints)[:, None]
    line = problem.start[None] + t * (problem.goal - problem.start)[None]
    pop = np.repeat(line[None], size, axis=0)
    pop[1:, 1:-1] += rng.normal(0.0, sigma, (size - 1, n_waypoints - 2, 2))
    return problem.clip(pop)


# ---------------------------------------------------------------------- operators
def _mutate(pop: np.ndarray, rng: np.random.Generator, sigma: float, rate: float) -> np.ndarray:
    out = pop.copy()
    P, K, _ = pop.shape
    hit = rng.random((P, K - 2)) < rate
    hit[np.arange(P), rng.integers(0, max(K - 2, 1), P)] = True  # at least one waypoint moves
    out[:, 1:-1] += hit[..., None] * rng.normal(0.0, sigma, (P, K - 2, 2))
    return out


def _crossover(pop: np.ndarray, mates: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One-point crossover of the interiors: child = pop[:c] + mates[c:]."""
    P, K, _ = pop.shape
    cut = rng.integers(1, K - 1, P)[:, None]
    take = np.arange(K)[None, :] >= cut
    return np.where(take[..., None], mates, pop)


def _smooth(pop: np.ndarray, weight: float = 0.5) -> np.ndarray:
    out = pop.copy()
    mid = 0.5 * (pop[:, :-2] + pop[:, 2:])
    out[:, 1:-1] += weight * (mid - pop[:, 1:-1])
    return out


def _differential(pop: np.ndarray, rng: np.random.Generator, scale: float = 0.5) -> np.ndarray:
    P = pop.shape[0]
    a, b = rng.integers(0, P, P), rng.integers(0, P, P)
    out = pop.copy()
    out[:, 1:-1] += scale * (pop[a, 1:-1] - pop[b, 1:-1])
    return out


def _shortcut(pop: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Waypoints between two random ones put on the straight line between them."""
    P, K, _ = pop.shape
    out = pop.copy()
    i = rng.integers(0, K - 1, P)
    j = np.minimum(i + rng.integers(2, max(K // 2, 2) + 1, P), K - 1)
    k = np.arange(K)[None, :]
    inside = (k > i[:, None]) & (k < j[:, None])
    t = ((k - i[:, None]) / np.maximum(j - i, 1)[:, None])[..., None]
    line = pop[np.arange(P), i][:, None] + t * (pop[np.arange(P), j] - pop[np.arange(P), i])[:, None]
    return np.where(inside[..., None], line, out)


def _reset_point(pop: np.ndarray, rng: np.random.Generator, sigma: float) -> np.ndarray:
    """One interior waypoint per path moved to its neighbours' midpoint plus wide noise."""
    P, K, _ = pop.shape
    out = pop.copy()
    r = np.arange(P)
    i = rng.integers(1, K - 1, P)
    out[r, i] = 0.5 * (pop[r, i - 1] + pop[r, i + 1]) + rng.normal(0.0, 3.0 * sigma, (P, 2))
    return out


#: The operator library (index -> name) the hyper-heuristic chooses from.
OPERATORS = ("gaussian_mutation", "crossover", "smoothing", "differential", "shortcut", "reset_point")


def apply_operator(op: int | str, parents: np.ndarray, mates: np.ndarray, rng: np.random.Generator,
                   sigma: float, rate: float = 0.3) -> np.ndarray:
    """Offspring ``(P, K, 2)`` of ``parents`` (and ``mates`` for the crossover) by operator
    ``op`` (an index into :data:`OPERATORS` or its name); endpoints are copied unchanged.

    Raises:
        ValueError: an unknown operator.
    """
    name = OPERATORS[op] if isinstance(op, (int, np.integer)) and 0 <= op < len(OPERATORS) else op
    if parents.shape[1] < 3:
        return parents.copy()  # no interior waypoint to change
    if name == "gaussian_mutation":
        out = _mutate(parents, rng, sigma, rate)
    elif name == "crossover":
        out = _crossover(parents, mates, rng)
    elif name == "smoothing":
        out = _smooth(parents)
    elif name == "differential":
        out = _differential(parents, rng)
    elif name == "shortcut":
        out = _shortcut(parents, rng)
    elif name == "reset_point":
        out = _reset_point(parents, rng, sigma)
    else:
        raise ValueError(f"op: unknown operator {op!r}; known: {', '.join(OPERATORS)}")
    out[:, 0], out[:, -1] = parents[:, 0], parents[:, -1]
    return out


# ---------------------------------------------------------------------- selection
def tournament(score: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """``k`` binary-tournament winners (indices) by ``score`` (smaller is better)."""
    a, b = rng.integers(0, len(score), k), rng.integers(0, len(score), k)
    return np.where(score[a] <= score[b], a, b)


def nondominated_ranks(f: np.ndarray, cv: np.ndarray | None = None, eps: float = 0.0) -> np.ndarray:
    """Pareto ranks (0 = first front) of objectives ``f (P, M)`` (minimised) under
    constrained domination (Deb 2000): with violations ``cv (P,)``, a path within ``eps``
    of feasibility beats one beyond it, and of two beyond it the smaller violation wins."""
    P = len(f)
    if cv is None:
        cv = np.zeros(P)
    over = np.maximum(cv - eps, 0.0)
    le = (f[:, None, :] <= f[None, :, :]).all(2)
    lt = (f[:, None, :] < f[None, :, :]).any(2)
    dom_f = le & lt
    feas = over <= 0
    dom = np.where(feas[:, None] & feas[None, :], dom_f,
                   np.where(feas[:, None] & ~feas[None, :], True,
                            np.where(~feas[:, None] & ~feas[None, :], over[:, None] < over[None, :], False)))
    np.fill_diagonal(dom, False)
    ranks = np.full(P, -1)
    n_dom = dom.sum(0)  # how many dominate j
    r = 0
    left = np.ones(P, dtype=bool)
    while left.any():
        front = left & (n_dom == 0)
        if not front.any():  # cannot happen for a strict partial order; guard anyway
            front = left
        ranks[front] = r
        left &= ~front
        n_dom = n_dom - dom[front].sum(0)
        r += 1
    return ranks


def crowding_distance(f: np.ndarray) -> np.ndarray:
    """NSGA-II crowding distance of one front ``f (P, M)`` (extremes: infinity)."""
    P, M = f.shape
    d = np.zeros(P)
    if P <= 2:
        return np.full(P, np.inf)
    for m in range(M):
        o = np.argsort(f[:, m], kind="stable")
        span = f[o[-1], m] - f[o[0], m]
        d[o[0]] = d[o[-1]] = np.inf
        if span > 0:
            d[o[1:-1]] += (f[o[2:], m] - f[o[:-2], m]) / span
    return d


def nsga2_select(f: np.ndarray, cv: np.ndarray, size: int, eps: float = 0.0) -> np.ndarray:
    """Indices of ``size`` survivors: by constrained-domination rank, then crowding."""
    ranks = nondominated_ranks(f, cv, eps)
    keep: list[int] = []
    for r in range(int(ranks.max()) + 1):
        idx = np.flatnonzero(ranks == r)
        if len(keep) + len(idx) <= size:
            keep.extend(idx.tolist())
        else:
            cd = crowding_distance(f[idx])
            keep.extend(idx[np.argsort(-cd, kind="stable")[: size - len(keep)]].tolist())
        if len(keep) >= size:
            break
    return np.asarray(keep, dtype=np.int64)


def knee_point(f: np.ndarray) -> int:
    """The knee of a front ``f (P, M)``: the member nearest the ideal point after
    normalising each objective to [0, 1] over the front."""
    lo, hi = f.min(0), f.max(0)
    z = (f - lo) / np.where(hi > lo, hi - lo, 1.0)
    return int(np.argmin(np.linalg.norm(z, axis=1)))


# ---------------------------------------------------------------------- tracking
class PathTracker(ReferenceController):
    """The shared tracking controller following a given path (module docstring).

    ``reset(env)`` binds it; :meth:`set_path` gives the path (``(K, 2)`` world points)
    it tracks until the next :meth:`set_path`. It reads the robot's pose, the map and the
    vessels like the reference controller does (docs/baselines.md)."""

    def __init__(self, **overrides: Any) -> None:
        super().__init__(**overrides)
        self._path: np.ndarray | None = None

    def reset(self, env: Any) -> None:
        self._path = None
        super().reset(env)

    def set_path(self, path: np.ndarray) -> None:
        p = np.asarray(path, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.isfinite(p).all():
            raise ValueError(f"path: expected a finite (K >= 2, 2) array, got shape {p.shape}")
        self._path = p
        self._plan_src = None  # re-read on the next act
        if self.env is not None:
            self._sync_plan()

    def _sync_plan(self) -> None:
        if self._path is None:
            return super()._sync_plan()  # until a path is given: the environment's plan
        if self._plan_src is self._path:
            return
        plan = densify(self._path, self._res)
        if len(plan) > 2 and len(self._obs_xy):
            plan = self._smooth(plan)  # the reference's clearance smoother, as on its own plans
        self._plan = plan
        seg = np.hypot(*np.diff(plan, axis=0).T)
        self._cum = np.concatenate([[0.0], np.cumsum(seg)])
        self._s = 0.0
        self._plan_src = self._path
        self._plan_clear = self._clearance(self._plan)


def densify(path: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline ``path (K, 2)`` with points at most ``spacing`` apart along every
    segment (the original vertices kept)."""
    p = np.asarray(path, dtype=np.float64)
    out = [p[:1]]
    for a, b in zip(p[:-1], p[1:]):
        k = max(int(np.ceil(np.hypot(*(b - a)) / spacing)), 1)
        t = np.arange(1, k + 1)[:, None] / k
        out.append(a + t * (b - a))
    return np.concatenate(out)
