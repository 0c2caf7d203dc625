"""Cross-domain navigation tasks: a start and a goal under domain constraints.

Task kinds (domains from the cost map: 0 water, 1 transition, 2 land):

- ``water_to_land``: start in water, goal on land.
- ``land_to_water``: start on land, goal in water.
- ``multi_transition``: start and goal in water, and the planned path crosses land
  (its domain sequence runs water -> ... land ... -> water).
- ``water_nav``: start, goal and the whole planned path in water (the water-surface
  benchmarks).
- ``land_nav``: start, goal and the whole planned path on land.

Start and goal are never lethal, keep ``margin`` metres from the map edges, keep
``clearance`` metres from every obstacle cell (so that a robot of that circumscribed radius
fits there at any heading) and lie at least ``min_distance`` metres apart. Every task is *reachable*: :func:`sample_task`
plans it with :func:`cdhssrl.planning.astar` and keeps it only when a path exists and
its domains satisfy the task; the path comes with the task.

On real maps a reachable pair can still be a poor task: on Sand Island the shore is
lethal along most of its length, so a goal a few metres inland can need a plan that swims
to the one climbable landing and back, several times the straight distance. ``max_detour``
(plan length / straight start-goal distance) and ``max_length`` (m) reject such pairs;
the environments set them for real maps (:mod:`cdhssrl.envs.worlds`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..morphology import component_sizes, label
from ..world import DOMAIN_NAMES, LAND, WATER
from .generator import Scene, generate

if TYPE_CHECKING:
    from ..costmap import CostMap

__all__ = ["TASKS", "Task", "default_scene", "obstacle_clearance", "sample_task"]

TASKS = ("water_to_land", "land_to_water", "multi_transition", "water_nav", "land_nav")


@dataclass
class Task:
    """A sampled task.

    Attributes:
        start, goal: world positions (m), cell centres.
        task: the task kind.
        domains: the planned path's domains with repeats collapsed, e.g.
            ``("water", "transition", "land")``.
        start_cell, goal_cell: ``(iy, ix)`` cells.
        path: ``(n, 2)`` int64 ``(iy, ix)`` cells of the planned path.
        length: the planned path's length (m).
        seed: the sampling seed.

    Change logs:
        - 0.1.0: initial version.
    """

    start: tuple[float, float]
    goal: tuple[float, float]
    task: str
    domains: tuple[str, ...]
    start_cell: tuple[int, int] = (0, 0)
    goal_cell: tuple[int, int] = (0, 0)
    path: np.ndarray | None = None
    length: float = 0.0
    seed: int = 0


def _collapse(doms: np.ndarray) -> np.ndarray:
    if doms.size == 0:
        return doms
    keep = np.concatenate([[True], doms[1:] != doms[:-1]])
    return doms[keep]


def _satisfies(task: str, seq: np.ndarray) -> bool:
    if seq.size == 0:
        return False
    if task == "water_to_land":
        return bool(seq[0] == WATER and seq[-1] == LAND)
    if task == "land_to_water":
        return bool(seq[0] == LAND and seq[-1] == WATER)
    if task == "water_nav":
        return bool((seq == WATER).all())
    if task == "land_nav":
        return bool((seq == LAND).all())
    return bool(seq[0] == WATER and seq[-1] == WATER and (seq == LAND).any())


def obstacle_clearance(obstacles: np.ndarray, resolution: float, cap: float) -> np.ndarray:
    """Distance (m) from each cell centre to the nearest point of an obstacle cell, capped.

    Exact for the square cells within ``cap`` (an obstacle cell's own centre reads 0);
    cells farther than ``cap`` from every obstacle read ``cap``.
    """
    obs = np.asarray(obstacles) != 0
    ny, nx = obs.shape
    out = np.full((ny, nx), float(cap))
    r = int(math.ceil(cap / resolution)) + 1
    padded = np.zeros((ny + 2 * r, nx + 2 * r), dtype=bool)
    padded[r:r + ny, r:r + nx] = obs
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            d = math.hypot(max(abs(dx) - 0.5, 0.0), max(abs(dy) - 0.5, 0.0)) * resolution
            if d >= cap:
                continue
            shifted = padded[r + dy:r + dy + ny, r + dx:r + dx + nx]
            np.minimum(out, np.where(shifted, d, cap), out=out)
    return out


def _number(name: str, v: Any, *, positive: bool = False) -> float:
    numeric = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
    if not numeric or not math.isfinite(v) or v < 0 or (positive and v == 0):
        what = "positive" if positive else "non-negative"
        raise ValueError(f"{name}: expected a {what} number, got {v!r}")
    return float(v)


def sample_task(
    scene: Scene | Any,
    task: str = "multi_transition",
    *,
    seed: int = 0,
    costmap: CostMap | None = None,
    min_distance: float | None = None,
    max_tries: int = 100,
    margin: float = 5.0,
    max_distance: float | None = None,
    clearance: float = 0.0,
    max_detour: float | None = None,
    max_length: float | None = None,
) -> Task:
    """Draws a reachable start and goal for a task on a scene.

    Args:
        scene: a :class:`Scene` (or a bare terrain, wrapped with :meth:`Scene.from_terrain`).
        task: one of :data:`TASKS` (see the module docstring).
        seed: non-negative seed of ``np.random.default_rng``.
        costmap: the cost map to sample and plan on (default: ``build_cost_map(terrain)``).
        min_distance: least start-goal distance (m); None means 30 % of the map's
            shorter side.
        max_tries: start-goal pairs to try (each planned once).
        margin: least distance (m) from the map edges.
        max_distance: largest start-goal distance (m); None means no limit.
        clearance: least distance (m) from the start and goal cell centres to the
            nearest point of any obstacle cell (0: only non-lethal); pass the robot's
            circumscribed radius so that it fits there at any heading.
        max_detour: largest ratio of the planned path's length to the straight
            start-goal distance (>= 1); None means no limit.
        max_length: largest planned path length (m); None means no limit.

    Returns:
        The :class:`Task`, with its planned path.

    Raises:
        ValueError: a bad argument (named), a domain the task needs is missing, or no
            valid reachable task within ``max_tries``.

    Example:
        >>> scene = generate("coast", size=(80, 80), resolution=0.5, seed=2, piers=0)
        >>> t = sample_task(scene, "water_to_land", seed=0)
        >>> t.domains[0], t.domains[-1]
        ('water', 'land')
    """
    from ..costmap import build_cost_map
    from ..planning import astar

    if task not in TASKS:
        raise ValueError(f"task: unknown task {task!r}; expected one of {', '.join(TASKS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    if isinstance(max_tries, bool) or not isinstance(max_tries, (int, np.integer)) or max_tries < 1:
        raise ValueError(f"max_tries: expected a positive integer, got {max_tries!r}")
    if not isinstance(scene, Scene):
        scene = Scene.from_terrain(scene)
    terrain = scene.terrain
    cm = build_cost_map(terrain) if costmap is None else costmap
    ny, nx = terrain.shape
    if tuple(cm.domain.shape) != (ny, nx):
        raise ValueError(
            f"costmap: shape {cm.domain.shape} does not match the terrain {terrain.shape}"
        )
    res = terrain.resolution
    x0, y0 = terrain.origin
    side = min(ny, nx) * res
    min_d = 0.3 * side if min_distance is None else _number("min_distance", min_distance)
    max_d = math.inf if max_distance is None else _number("max_distance", max_distance, positive=True)
    if max_d < min_d:
        raise ValueError(f"max_distance: {max_d} m is below min_distance {min_d} m")
    clear = _number("clearance", clearance)
    detour = math.inf if max_detour is None else _number("max_detour", max_detour, positive=True)
    if detour < 1.0:
        raise ValueError(f"max_detour: a plan is never shorter than the straight distance; expected >= 1, "
                         f"got {max_detour!r}")
    max_len = math.inf if max_length is None else _number("max_length", max_length, positive=True)
    m = int(math.ceil(_number("margin", margin) / res))
    if 2 * m >= min(ny, nx):
        raise ValueError(f"margin: {margin} m leaves no cell on a {ny} x {nx} map at {res} m")

    dom = cm.domain
    ok = cm.lethal == 0
    inner = np.zeros((ny, nx), dtype=bool)
    inner[m : ny - m, m : nx - m] = True
    ok &= inner
    if clear > 0:
        ok &= obstacle_clearance(terrain.obstacles, res, clear) >= clear
    start_dom = LAND if task in ("land_to_water", "land_nav") else WATER
    goal_dom = WATER if task in ("land_to_water", "multi_transition", "water_nav") else LAND
    start_pool = np.flatnonzero(ok & (dom == start_dom))
    goal_pool = np.flatnonzero(ok & (dom == goal_dom))
    for what, pool, d in (("start", start_pool, start_dom), ("goal", goal_pool, goal_dom)):
        if pool.size == 0:
            raise ValueError(
                f"sample_task: {scene.name} has no non-lethal {DOMAIN_NAMES[d]} cell for the "
                f"{task} {what} (margin {margin} m)"
            )

    # multi_transition: prefer start and goal in different water bodies (8-connected,
    # as the planner moves), since a path between two bodies has to leave the water.
    comp = None
    if task == "multi_transition":
        lab, n = label(dom == WATER, connectivity=8)
        if n >= 2:
            sizes = component_sizes(lab, n)
            big = np.flatnonzero(sizes >= max(4, 0.01 * sizes.max())) + 1
            if big.size >= 2:
                comp = lab.ravel()

    rng = np.random.default_rng(int(seed))
    cx = x0 + (np.arange(nx) + 0.5) * res
    cy = y0 + (np.arange(ny) + 0.5) * res
    reasons: dict[str, int] = {}
    for _ in range(int(max_tries)):
        s = int(start_pool[rng.integers(start_pool.size)])
        sy, sx = divmod(s, nx)
        gy, gx = np.divmod(goal_pool, nx)
        dist = np.hypot((gy - sy) * res, (gx - sx) * res)
        far = (dist >= min_d) & (dist <= min(max_d, max_len))  # a plan is never shorter than the line
        if comp is not None:
            far &= comp[goal_pool] != comp[s]
        cands = goal_pool[far]
        if cands.size == 0:
            reasons["no goal far enough"] = reasons.get("no goal far enough", 0) + 1
            continue
        g = int(cands[rng.integers(cands.size)])
        gy1, gx1 = divmod(g, nx)
        start_xy = (float(cx[sx]), float(cy[sy]))
        goal_xy = (float(cx[gx1]), float(cy[gy1]))
        plan = astar(cm, start_xy, goal_xy)
        if not plan.found:
            reasons["unreachable"] = reasons.get("unreachable", 0) + 1
            continue
        cells = np.asarray(plan.cells, dtype=np.int64).reshape(-1, 2)
        seq = _collapse(dom[cells[:, 0], cells[:, 1]])
        if not _satisfies(task, seq):
            reasons["path misses the domains"] = reasons.get("path misses the domains", 0) + 1
            continue
        straight = math.hypot(goal_xy[0] - start_xy[0], goal_xy[1] - start_xy[1])
        if plan.length > detour * straight:
            key = f"plan over {detour:g} x the straight distance"
            reasons[key] = reasons.get(key, 0) + 1
            continue
        if plan.length > max_len:
            key = f"plan longer than {max_len:g} m"
            reasons[key] = reasons.get(key, 0) + 1
            continue
        return Task(
            start=start_xy, goal=goal_xy, task=task,
            domains=tuple(DOMAIN_NAMES[d] for d in seq), start_cell=(sy, sx),
            goal_cell=(gy1, gx1), path=cells, length=float(plan.length), seed=int(seed),
        )
    detail = ", ".join(f"{k}: {v}" for k, v in reasons.items())
    raise ValueError(
        f"sample_task: no valid {task} task on {scene.name} in {max_tries} tries ({detail}); "
        f"try another seed, a smaller min_distance ({min_d:.1f} m) or more max_tries"
    )


def default_scene(seed: int = 0) -> tuple[Scene, Task]:
    """The demo world: a 200 x 200 lagoon at 0.5 m and a multi_transition task on it.

    Returns:
        ``(scene, task)``: :func:`generate` ``("lagoon", size=(200, 200), resolution=0.5,
        seed=seed)`` and :func:`sample_task` ``(scene, "multi_transition", seed=seed)``.
    """
    scene = generate("lagoon", size=(200, 200), resolution=0.5, seed=seed)
    return scene, sample_task(scene, "multi_transition", seed=seed)
