"""Episode specifications: which world, start, goal and vessels an episode id stands for.

Every benchmark has a pool of episode ids. An id decides everything about its episode
(world seed, task, start, goal, vessels), so an episode is reproducible by its id alone,
and the ids split 80/10/10 into train, val and test by ``id % 10`` (0-7 train, 8 val,
9 test). The procedural benchmarks have 1000 ids (100 test episodes: the paper's 100
trials per scenario); the BARN benchmark has the 50 shipped worlds (40/5/5). Starts keep
:data:`START_CLEARANCE` from obstacle cells and, at t = 0, from vessels, so no episode
begins in collision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from ..costmap import CostMap, build_cost_map
from ..world import LAND, TRANSITION, WATER, Terrain

BENCHMARKS = ("crossdomain", "water", "dynamic_water", "land")
SPLITS = ("train", "val", "test")
CROSSDOMAIN_TASKS = ("water_to_land", "land_to_water", "multi_transition")
#: Scene kinds used for each cross-domain task (cycled over the episode ids).
TASK_KINDS = {
    "water_to_land": ("coast", "island", "river", "lake"),
    "land_to_water": ("coast", "island", "river", "lake"),
    "multi_transition": ("lagoon",),
}
POOL_SIZE = {"crossdomain": 1000, "water": 1000, "dynamic_water": 1000, "land": 50}
#: Least distance (m) from a procedural start or goal to any obstacle cell (and, during
#: the first seconds, to a vessel's disc): the preset hull's circumscribed radius (half
#: the hull diagonal, 0.327 m), so that the robot fits there at any heading
#: and no episode starts in collision (a start beside a pier used to collide on the
#: first step).
def _circumscribed_radius() -> float:
    from ..sim import RobotParams

    rp = RobotParams()
    return math.hypot(0.5 * rp.hull_length, 0.5 * rp.hull_width)


START_CLEARANCE = _circumscribed_radius()


def split_of(episode: int) -> str:
    """The split an episode id belongs to: ``id % 10`` 0-7 train, 8 val, 9 test."""
    r = episode % 10
    return "train" if r < 8 else ("val" if r == 8 else "test")


def split_ids(benchmark: str, split: str) -> np.ndarray:
    """The episode ids of a benchmark's split."""
    ids = np.arange(POOL_SIZE[benchmark])
    r = ids % 10
    mask = {"train": r < 8, "val": r == 8, "test": r == 9}[split]
    return ids[mask]


@dataclass
class EpisodeSpec:
    """Everything that defines one episode."""

    benchmark: str
    episode: int
    task: str
    name: str
    terrain: Terrain
    costmap: CostMap
    start: tuple[float, float]
    goal: tuple[float, float]
    vessels: list[Any] = field(default_factory=list)
    optimal_length: float | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    #: Seconds the task's plan takes at the nominal speed of each domain it crosses, plus
    #: the reconfigurations (:func:`cdhssrl.envs.worlds.nominal_time`): the base of the
    #: plan-derived time limit.
    nominal_time: float | None = None


@dataclass(frozen=True)
class WorldOptions:
    """The world-shaping options of an environment (hashable, so specs can be cached)."""

    benchmark: str
    task: str | None
    world: Any  # "procedural", "sandisland" or a cdhssrl.envs.worlds.UserWorld
    size: tuple[int, int]
    resolution: float
    obstacle_density: float | None
    vessels: int
    vessel_speed: tuple[float, float]
    waterscenes_root: str | None = None
    mvtd_root: str | None = None


def world_seed(benchmark: str, episode: int) -> int:
    """The world seed of an episode: a hash of the benchmark and the id."""
    bi = BENCHMARKS.index(benchmark)
    return int(np.random.SeedSequence([20261212, bi, int(episode)]).generate_state(1)[0])


def _task_for(opts: WorldOptions, episode: int) -> str:
    if opts.benchmark == "crossdomain":
        if opts.task in (None, "mixed"):
            return CROSSDOMAIN_TASKS[episode % 3]
        return opts.task
    return "land_nav" if opts.benchmark == "land" else "water_nav"


_WORLD_ATTEMPTS = 8


@lru_cache(maxsize=16)
def episode_spec(opts: WorldOptions, episode: int) -> EpisodeSpec:
    """Builds (and caches) the specification of an episode id."""
    from .. import scenarios
    from . import worlds

    n_pool = worlds.pool_size(opts)
    if not 0 <= episode < n_pool:
        raise ValueError(f"episode: id {episode} outside 0..{n_pool - 1}")
    seed = world_seed(opts.benchmark, episode)
    task = _task_for(opts, episode)
    user = opts.world if isinstance(opts.world, worlds.UserWorld) else None
    if opts.benchmark == "land" and (user is None or user.kind == "barn"):
        from ..datasets import barn

        bw = barn.load_npz_world(episode) if user is None else worlds.barn_worlds(user)[episode]
        cm = build_cost_map(bw.terrain)
        return _barn_spec(episode, task, bw, cm)
    if user is not None or opts.world == "sandisland":
        # Real maps: one cached scene and cost map, a task per id under the real-map rules
        # (start-goal distance, detour ratio and plan length: cdhssrl.envs.worlds).
        scene, cm = worlds.user_scene(user) if user is not None else worlds.sandisland_scene()
        label = user.label if user is not None else "Sand Island"
        if opts.benchmark == "crossdomain" and opts.task in (None, "mixed"):
            task = worlds.mixed_task(opts.world, episode)
        t = worlds.real_map_task(scene, cm, task, seed, label)
        vessels = (_crossing_vessels(t, cm, seed, opts.vessels, opts.vessel_speed)
                   if opts.benchmark == "dynamic_water" and opts.vessels > 0 else [])
        return EpisodeSpec(opts.benchmark, episode, task, f"{scene.name} #{episode}", scene.terrain, cm,
                           tuple(t.start), tuple(t.goal), vessels, float(t.length),
                           {"kind": scene.kind, "world_seed": seed, "domains": list(t.domains),
                            "straight_distance": math.dist(t.start, t.goal)},
                           nominal_time=worlds.nominal_time(cm, t.path))
    extra: dict[str, Any] = {}
    if opts.obstacle_density is not None:
        extra["rock_density"] = float(opts.obstacle_density)
    # A few generated worlds admit no task of the kind asked (e.g. a coast whose piers cut
    # the water off); those ids redraw the world from a seed derived from (seed, attempt),
    # deterministically, so every id has an episode. Attempt 0 is the plain world seed.
    base_seed = seed
    for attempt in range(_WORLD_ATTEMPTS):
        seed = base_seed if attempt == 0 else int(np.random.SeedSequence([base_seed, attempt]).generate_state(1)[0])
        if opts.benchmark == "crossdomain":
            kinds = TASK_KINDS[task]
            kind = kinds[(episode // 3) % len(kinds)]
        elif opts.waterscenes_root is not None:
            kind = "waterscenes"
        else:
            kind = "coast"
            # Water-surface scenes: open water with rocks (buoys), piers and a shore.
            extra.setdefault("rock_density", 0.01)
            extra.setdefault("piers", 3)
            extra.setdefault("shore_position", 0.25)
        if kind == "waterscenes":
            from .dataset_worlds import waterscenes_frames, waterscenes_scene

            frames = waterscenes_frames(opts.waterscenes_root)
            scene = waterscenes_scene(opts.waterscenes_root, frames[episode % len(frames)], opts.resolution)
        else:
            scene = scenarios.generate(kind, size=opts.size, resolution=opts.resolution, seed=seed % (2**31),
                                       **extra)
        min_d = None
        max_d = None
        cm = build_cost_map(scene.terrain)
        _wall_off_border(cm)
        try:
            t = scenarios.sample_task(scene, task, seed=seed % (2**31), costmap=cm, min_distance=min_d,
                                      max_distance=max_d, max_tries=200, clearance=START_CLEARANCE)
        except ValueError:
            if attempt == _WORLD_ATTEMPTS - 1:
                raise
            continue
        break
    vessels: list[Any] = []
    if opts.benchmark == "dynamic_water" and opts.vessels > 0:
        if opts.mvtd_root is not None:
            from .dataset_worlds import mvtd_vessels

            g = cm.geometry
            cells = np.asarray(t.path)
            plan_xy = np.column_stack([g.x0 + (cells[:, 1] + 0.5) * g.resolution,
                                       g.y0 + (cells[:, 0] + 0.5) * g.resolution])
            vessels = mvtd_vessels(opts.mvtd_root, plan_xy, seed, opts.vessels)
        else:
            vessels = _crossing_vessels(t, cm, seed, opts.vessels, opts.vessel_speed)
    return EpisodeSpec(opts.benchmark, episode, task, f"{scene.name} #{episode}", scene.terrain, cm,
                       tuple(t.start), tuple(t.goal), vessels, float(t.length),
                       {"kind": scene.kind, "world_seed": seed, "domains": list(t.domains)},
                       nominal_time=worlds.nominal_time(cm, t.path))


def _barn_spec(episode: int, task: str, bw: Any, cm: CostMap) -> EpisodeSpec:
    """A BARN world's episode: the challenge's start and goal; the nominal time of an A* plan
    on our cost map (all land at 1.5 m/s), or of the reference path where none is found."""
    from ..planning import astar
    from . import worlds

    plan = astar(cm, tuple(bw.start), tuple(bw.goal))
    nominal = (worlds.nominal_time(cm, np.asarray(plan.cells, dtype=np.int64).reshape(-1, 2)) if plan.found
               else (bw.path_length if bw.path_xy is not None else math.dist(bw.start, bw.goal))
               / worlds.NOMINAL_SPEED[LAND])
    optimal = float(bw.path_length) if bw.path_xy is not None else (float(plan.length) if plan.found else None)
    meta: dict[str, Any] = {"barn_world": None if bw.world_index is None else int(bw.world_index)}
    if "source" in bw.meta:
        meta["source"] = bw.meta["source"]
    return EpisodeSpec("land", episode, task, bw.name, bw.terrain, cm, tuple(bw.start), tuple(bw.goal),
                       optimal_length=optimal, meta=meta, nominal_time=float(nominal))


#: A vessel keeps at least its radius + START_CLEARANCE + VESSEL_START_MARGIN (m) from the
#: robot's start during the first VESSEL_START_TIME seconds (redrawn up to _VESSEL_TRIES times).
VESSEL_START_TIME = 5.0
VESSEL_START_MARGIN = 0.5
_VESSEL_TRIES = 20


def _wall_off_border(cm: CostMap) -> None:
    """Marks the outermost ring of cells as obstacles in the cost map (not in the world).

    Leaving the cell-centre extent ends an episode as a collision (ODE has no ground
    beyond it), so a plan along the border row, whose cell centres lie on that extent,
    could not be followed: the smallest tracking error left the map (4 of the 100 water
    test episodes planned along it around a pier's end). The cost map holds its own copy
    of the terrain, so the simulator's collision geometry is unchanged.
    """
    g = cm.geometry
    ring = np.zeros((g.ny, g.nx), dtype=bool)
    ring[0, :] = ring[-1, :] = ring[:, 0] = ring[:, -1] = True
    cm.set_obstacles(np.flatnonzero(ring), 1)


def _crossing_vessels(task: Any, cm: CostMap, seed: int, n: int, speed: tuple[float, float]) -> list[Any]:
    """Vessels on straight courses that cross the planned path about when the robot does.

    Each vessel aims at a point 30-80 % along the plan, arriving there at the time a robot
    at 0.5 m/s would (the preset's swimming speed), from a random side.
    """
    from ..sim import VesselSpec

    rng = np.random.default_rng(seed ^ 0x5EED)
    sx, sy = float(task.start[0]), float(task.start[1])
    geom = cm.geometry
    cells = np.asarray(task.path)
    xy = np.column_stack([geom.x0 + (cells[:, 1] + 0.5) * geom.resolution,
                          geom.y0 + (cells[:, 0] + 0.5) * geom.resolution])
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    out = []
    for _ in range(n):
        for _attempt in range(_VESSEL_TRIES):
            frac = rng.uniform(0.3, 0.8)
            i = int(np.searchsorted(s, frac * s[-1]))
            px, py = xy[min(i, len(xy) - 1)]
            v = float(rng.uniform(*speed))
            t_arrive = s[min(i, len(s) - 1)] / 0.5
            heading = float(rng.uniform(-math.pi, math.pi))
            radius = float(rng.uniform(0.8, 1.5))
            x0 = px - v * t_arrive * math.cos(heading)
            y0 = py - v * t_arrive * math.sin(heading)
            # A vessel must not start on (or run over within VESSEL_START_TIME) the robot at
            # rest at its start: that episode would be lost before the first action.
            t = np.linspace(0.0, VESSEL_START_TIME, 41)
            gap = np.hypot(x0 + v * t * math.cos(heading) - sx, y0 + v * t * math.sin(heading) - sy)
            if float(gap.min()) >= radius + START_CLEARANCE + VESSEL_START_MARGIN:
                break
        out.append(VesselSpec.line(x0, y0, heading, v, radius))
    return out


def start_mode(cm: CostMap, xy: tuple[float, float]) -> int:
    """The mode that suits the domain at a point (water, transition, land codes coincide)."""
    g = cm.geometry
    ix = min(max(int((xy[0] - g.x0) // g.resolution), 0), g.nx - 1)
    iy = min(max(int((xy[1] - g.y0) // g.resolution), 0), g.ny - 1)
    d = int(cm.domain[iy, ix])
    assert d in (WATER, TRANSITION, LAND)
    return d
