"""Real maps and user worlds as benchmark worlds, and time limits that fit the plan.

Worlds
    Besides the names they know (``"procedural"``; ``"sandisland"`` for crossdomain), the
    environments take ``world=``

    - a :class:`Heightmap` (or the dict ``{"heightmap": PATH, "resolution": .., "z_min":
      .., "z_max": .., "water_level": ..}``): a greyscale PNG heightmap
      (:mod:`cdhssrl.datasets.heightmap`; resolution in m per pixel, the elevations of
      pixel 0 and of the largest pixel value, the water surface);
    - a :class:`~cdhssrl.world.Terrain`;
    - a BARN ``.npz`` path (the layout of the shipped ``barn_dev50.npz``, e.g. the full
      300-world set) or a BARN Gazebo ``.world`` file (land benchmark only; the
      challenge's start and goal).

    On a heightmap or a terrain, every episode id samples a start and a goal of the
    benchmark's task kind (crossdomain: the cross-domain tasks; water and dynamic_water:
    ``water_nav``; land: ``land_nav``) from a seed of the id, with the real-map rules
    below; a BARN source has one episode per world. The world is read and checked when
    the environment is built: an unreadable file, a world without the water or the land
    its task needs, or a BARN file without cylinders is a ``ValueError`` naming the file
    and what is missing.

Task rules on real maps (Sand Island and user heightmaps / terrains)
    Start and goal :data:`REAL_MAP_DISTANCE` (25-60 m) apart (at most 0.3 / 0.9 of the
    map's shorter side on small maps), and the plan at most :data:`MAX_DETOUR` (1.5)
    times the straight distance and at most :data:`MAX_DETOUR` x the largest distance
    long. Sand Island's shore is a 1-3 m step (lethal) along most of its length, so a
    goal a few metres inland used to need a plan swimming to the one climbable landing
    and back (120-660 m for straight distances of 25-60 m); those pairs are now redrawn.
    A map that admits no task under these rules in :data:`REAL_MAP_ATTEMPTS` x
    :data:`REAL_MAP_TRIES` draws raises a ``ValueError`` saying so, with the rejection
    counts.
    With ``task="mixed"`` (the default) an id whose kind in the cycle water_to_land,
    land_to_water, multi_transition the map does not admit (a probe draw finds none) takes
    the next kind it does (:func:`mixed_task`): Sand Island cycles water_to_land,
    land_to_water, water_to_land.

Time limits (``time_limit=``)
    ``"fixed"``: ``max_steps`` (default :data:`cdhssrl.envs.navigation.DEFAULT_MAX_STEPS`).
    ``"plan"`` (or a :class:`PlanTimeLimit`): per episode,
    ``clip(factor x T_nominal, floor, ceiling)`` seconds, where ``T_nominal`` is the
    episode's plan at the nominal speed of each domain it crosses
    (:data:`NOMINAL_SPEED`) plus one reconfiguration (``RobotParams.reconfig_time``,
    1.5 s) per domain change. Defaults factor 3, floor 30 s, ceiling 600 s. BARN's own
    rule scores the traversal time against multiples of the optimal time (clipped to
    2-8 x ``t_opt``, :func:`cdhssrl.datasets.barn.barn_score`); our nominal speeds are
    the robot's top speeds, so ``T_nominal`` is a lower bound that no controller beats,
    and 3 x leaves room for corners, the slow transition zone and the climb out of the
    water. The floor keeps short land plans (BARN: ~10 m, 7 s nominal) at BARN's 30 s
    fixed limit, and the ceiling bounds the longest real-map plans (90 m of swimming:
    196 s nominal) to 10 minutes. ``"plan"`` is the default on real maps (Sand Island,
    user worlds); the procedural benchmarks and the shipped BARN worlds keep their fixed
    limits unless ``time_limit="plan"``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from ..world import DOMAIN_NAMES, LAND, TRANSITION, WATER, Terrain

__all__ = [
    "Heightmap",
    "MAX_DETOUR",
    "NOMINAL_SPEED",
    "PlanTimeLimit",
    "REAL_MAP_DISTANCE",
    "UserWorld",
    "nominal_time",
    "parse_world",
]

#: Nominal speed (m/s) per domain (water, transition, land): measured in
#: docs/architecture.md, "Mode" table: the swim speed in water mode (0.459 m/s, the
#: paddle law's thrust/damping equilibrium), the transition mode's 1.0 m/s belt cap, and
#: the 1.5 m/s land speed (v_max).
NOMINAL_SPEED = {WATER: 0.459, TRANSITION: 1.0, LAND: 1.5}
#: Largest ratio plan length / straight start-goal distance of a task on a real map.
MAX_DETOUR = 1.5
#: Start-goal distance range (m) of a task on a real map (Sand Island's, since v0).
REAL_MAP_DISTANCE = (25.0, 60.0)
#: World redraws x start-goal pairs tried per redraw before a real map is declared to
#: admit no task of the kind asked.
REAL_MAP_ATTEMPTS = 8
REAL_MAP_TRIES = 200
#: Episode ids of a heightmap or terrain world (as the procedural benchmarks).
USER_POOL_SIZE = 1000


@dataclass(frozen=True)
class PlanTimeLimit:
    """A time limit from the plan: ``clip(factor x T_nominal, floor, ceiling)`` seconds."""

    factor: float = 3.0
    floor: float = 30.0
    ceiling: float = 600.0

    def __post_init__(self) -> None:
        for name in ("factor", "floor", "ceiling"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"time_limit: {name} must be a positive number of seconds (factor: a ratio), "
                                 f"got {v!r}")
        if self.ceiling < self.floor:
            raise ValueError(f"time_limit: ceiling {self.ceiling} s is below the floor {self.floor} s")

    def seconds(self, nominal_s: float) -> float:
        return float(min(max(self.factor * float(nominal_s), self.floor), self.ceiling))

    def steps(self, nominal_s: float, dt: float) -> int:
        """The limit in control steps of ``dt`` seconds."""
        return max(1, int(math.ceil(self.seconds(nominal_s) / dt - 1e-9)))


def nominal_time(costmap: Any, cells: np.ndarray, reconfig_time: float = 1.5) -> float:
    """Seconds a plan takes at the nominal speed of each domain it crosses.

    Each segment between consecutive cells counts half at the speed of each end cell's
    domain (:data:`NOMINAL_SPEED`); each change of domain along the plan adds one
    reconfiguration (``reconfig_time``): the automatic mode rule switches there.

    Example:
        >>> import numpy as np
        >>> from cdhssrl.world import Terrain
        >>> from cdhssrl.costmap import build_cost_map
        >>> cm = build_cost_map(Terrain(np.full((3, 10), -2.0), resolution=1.0))  # deep water
        >>> round(nominal_time(cm, np.array([[1, i] for i in range(10)])), 2)  # 9 m swim
        19.61
    """
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(c) < 2:
        return 0.0
    res = float(costmap.geometry.resolution)
    dom = np.asarray(costmap.domain)[c[:, 0], c[:, 1]].astype(np.int64)
    inv = np.array([1.0 / NOMINAL_SPEED[d] for d in (WATER, TRANSITION, LAND)])
    seg = np.hypot(*np.diff(c, axis=0).T) * res
    t = float((seg * 0.5 * (inv[dom[:-1]] + inv[dom[1:]])).sum())
    return t + float(reconfig_time) * int(np.count_nonzero(np.diff(dom)))


def resolve_time_limit(time_limit: Any, max_steps: int | None, world: Any) -> PlanTimeLimit | None:
    """The environment's time-limit rule: a :class:`PlanTimeLimit`, or None for the fixed one."""
    if time_limit is None:
        real = world == "sandisland" or isinstance(world, UserWorld)
        return PlanTimeLimit() if real and max_steps is None else None
    if isinstance(time_limit, PlanTimeLimit):
        rule: PlanTimeLimit | None = time_limit
    elif time_limit == "plan":
        rule = PlanTimeLimit()
    elif time_limit == "fixed":
        rule = None
    else:
        raise ValueError(f"time_limit: expected 'plan', 'fixed', a PlanTimeLimit or None, got {time_limit!r}")
    if rule is not None and max_steps is not None:
        raise ValueError("max_steps: a fixed limit in steps; it cannot go with time_limit='plan' "
                         "(use time_limit='fixed' or leave max_steps out)")
    return rule


# --------------------------------------------------------------------------- worlds


@dataclass(frozen=True)
class Heightmap:
    """A PNG heightmap world: ``z = z_min + (z_max - z_min) v / vmax`` on ``resolution`` m cells."""

    path: str
    resolution: float
    z_min: float
    z_max: float
    water_level: float = 0.0


@dataclass(frozen=True)
class UserWorld:
    """A world given by the user (hashable: the episode cache keys on it).

    ``kind`` is ``heightmap``, ``terrain`` or ``barn``; ``source`` names it (a file, or
    the terrain's identity).
    """

    kind: str
    source: str
    heightmap: Heightmap | None = None
    terrain: Any = field(default=None, compare=False, hash=False, repr=False)

    @property
    def label(self) -> str:
        return self.source if self.kind != "terrain" else "the Terrain given as world"


def _heightmap_from_dict(d: dict) -> Heightmap:
    keys = {"heightmap", "resolution", "z_min", "z_max", "water_level"}
    unknown = set(d) - keys
    missing = {"heightmap", "resolution", "z_min", "z_max"} - set(d)
    if unknown or missing:
        raise ValueError(f"world: a heightmap dict takes keys {sorted(keys)} (water_level optional); "
                         + (f"unknown {sorted(unknown)}" if unknown else f"missing {sorted(missing)}"))
    return Heightmap(os.fspath(d["heightmap"]), d["resolution"], d["z_min"], d["z_max"], d.get("water_level", 0.0))


def parse_world(world: Any, benchmark: str) -> str | UserWorld:
    """Validates ``world=`` for a benchmark; returns the name or a :class:`UserWorld`.

    Loads the world once (cached) and checks it, so that bad input fails here.
    """
    if isinstance(world, str) and world in ("procedural", "sandisland"):
        if world == "sandisland" and benchmark != "crossdomain":
            raise ValueError("world: 'sandisland' is a crossdomain world; for the other benchmarks pass its "
                             "heightmap as a Heightmap (cdhssrl.datasets.sandisland for the numbers)")
        return world
    if isinstance(world, dict):
        world = _heightmap_from_dict(world)
    if isinstance(world, Heightmap):
        uw = UserWorld("heightmap", os.path.abspath(os.fspath(world.path)), world)
    elif isinstance(world, Terrain):
        uw = UserWorld("terrain", f"Terrain at {id(world):#x}", terrain=world)
    elif isinstance(world, (str, os.PathLike)):
        p = os.fspath(world)
        ext = os.path.splitext(p)[1].lower()
        if ext == ".png":
            raise ValueError(f"world: {p} is a PNG heightmap; give its resolution, z range and water level: "
                             "world={'heightmap': PATH, 'resolution': M_PER_PIXEL, 'z_min': Z0, 'z_max': Z1, "
                             "'water_level': W} or cdhssrl.envs.worlds.Heightmap(...)")
        if ext not in (".npz", ".world"):
            raise ValueError(f"world: expected 'procedural', 'sandisland', a Heightmap, a Terrain, a BARN .npz "
                             f"or a BARN .world file, got {world!r}")
        uw = UserWorld("barn", os.path.abspath(p))
    else:
        raise ValueError(f"world: expected 'procedural', 'sandisland', a Heightmap, a Terrain, a BARN .npz "
                         f"or a BARN .world file, got {type(world).__name__}")
    if uw.kind == "barn" and benchmark != "land":
        raise ValueError(f"world: {uw.source} is a BARN world: use it with the land benchmark "
                         f"(cdhssrl/LandNav-v0), not {benchmark}")
    _check_world(uw, benchmark)
    return uw


def _needed_domains(benchmark: str) -> tuple[int, ...]:
    return {"crossdomain": (WATER, LAND), "water": (WATER,), "dynamic_water": (WATER,), "land": (LAND,)}[benchmark]


def _check_world(uw: UserWorld, benchmark: str) -> None:
    if uw.kind == "barn":
        barn_worlds(uw)
        return
    _, cm = user_scene(uw)
    usable = np.asarray(cm.lethal) == 0
    for d in _needed_domains(benchmark):
        if not (usable & (np.asarray(cm.domain) == d)).any():
            what = {WATER: "water (depth above the float depth at the water level)",
                    LAND: "dry land (ground above the water level)"}[d]
            task = "cross-domain tasks" if benchmark == "crossdomain" else f"{benchmark} benchmark"
            wl = uw.heightmap.water_level if uw.heightmap is not None else uw.terrain.water_level
            raise ValueError(f"world: {uw.label} has no non-lethal {DOMAIN_NAMES[d]} cell for the {task}: "
                             f"no {what} at water level {wl} m")


@lru_cache(maxsize=8)
def user_scene(uw: UserWorld) -> tuple[Any, Any]:
    """``(Scene, CostMap)`` of a heightmap or terrain world (cached; the border walled off
    in the cost map as on the procedural worlds)."""
    from ..costmap import build_cost_map
    from ..scenarios import Scene
    from .episodes import _wall_off_border

    if uw.kind == "heightmap":
        h = uw.heightmap
        assert h is not None
        terrain = Terrain.from_heightmap(h.path, resolution=h.resolution, z_min=h.z_min, z_max=h.z_max,
                                         water_level=h.water_level)
        name = os.path.basename(h.path)
    else:
        terrain, name = uw.terrain, "user terrain"
    scene = Scene.from_terrain(terrain, name=name, kind="user")
    cm = build_cost_map(scene.terrain)
    _wall_off_border(cm)
    return scene, cm


@lru_cache(maxsize=1)
def sandisland_scene() -> tuple[Any, Any]:
    """``(Scene, CostMap)`` of the shipped Sand Island map (cached)."""
    from ..costmap import build_cost_map
    from ..datasets import sandisland
    from ..scenarios import Scene
    from .episodes import _wall_off_border

    scene = Scene.from_terrain(sandisland.load(), name="Sand Island", kind="sandisland")
    cm = build_cost_map(scene.terrain)
    _wall_off_border(cm)
    return scene, cm


@lru_cache(maxsize=4)
def barn_worlds(uw: UserWorld) -> tuple[Any, ...]:
    """The BARN worlds of a ``.npz`` (every record) or ``.world`` file (one), checked."""
    from ..datasets import barn

    p = uw.source
    if p.lower().endswith(".world"):
        try:
            return (barn.load_world(p),)
        except ValueError as exc:
            msg = str(exc)
            raise ValueError(f"world: {msg}" if msg.startswith(p) else f"world: {p}: {msg}") from exc
    try:
        recs = barn.load_npz(p)
    except ValueError as exc:
        raise ValueError(f"world: {exc}") from exc
    if not recs:
        raise ValueError(f"world: {p} holds no BARN world")
    out = []
    for rec in recs.values():
        if not rec.grid.any():
            raise ValueError(f"world: {p}: BARN world {rec.world_index} has no cylinders (an empty grid)")
        out.append(rec.world())
    return tuple(out)


def pool_size(opts: Any) -> int:
    """Number of episode ids of an environment's world options."""
    from .episodes import POOL_SIZE

    w = opts.world
    if isinstance(w, UserWorld):
        return len(barn_worlds(w)) if w.kind == "barn" else USER_POOL_SIZE
    return POOL_SIZE[opts.benchmark]


def split_ids_for(opts: Any, split: str) -> np.ndarray:
    """Episode ids of a split: ``id % 10`` 0-7 train, 8 val, 9 test; a pool of fewer than
    10 ids (e.g. a single BARN ``.world`` file) has every id in every split."""
    n = pool_size(opts)
    ids = np.arange(n)
    if n < 10:
        return ids
    r = ids % 10
    return ids[{"train": r < 8, "val": r == 8, "test": r == 9}[split]]


#: Seed of the probe that decides whether a real map admits a task kind (for ``mixed``).
PROBE_SEED = 0


@lru_cache(maxsize=32)
def admits(world: Any, task: str) -> bool:
    """Whether a real map (``"sandisland"`` or a :class:`UserWorld`) admits a task kind:
    a probe draw under the real-map rules from :data:`PROBE_SEED` finds one (cached)."""
    scene, cm = sandisland_scene() if world == "sandisland" else user_scene(world)
    try:
        real_map_task(scene, cm, task, PROBE_SEED, "")
    except ValueError:
        return False
    return True


def mixed_task(world: Any, episode: int) -> str:
    """The task of an id under ``task="mixed"`` on a real map: the id's kind in the cycle
    water_to_land, land_to_water, multi_transition, or the next kind the map admits
    (:func:`admits`). Sand Island admits no multi_transition task: a plan over land
    and back would need two landings on one shore, and the two on its western shore lie
    180 m apart."""
    from .episodes import CROSSDOMAIN_TASKS

    n = len(CROSSDOMAIN_TASKS)
    for k in range(n):
        task = CROSSDOMAIN_TASKS[(episode + k) % n]
        if admits(world, task):
            return task
    label = "Sand Island" if world == "sandisland" else world.label
    raise ValueError(f"world: {label} admits no cross-domain task (water_to_land, land_to_water, multi_transition) "
                     f"under the real-map rules (cdhssrl.envs.worlds)")


def real_map_task(scene: Any, cm: Any, task: str, seed: int, label: str) -> Any:
    """A task on a real map under the real-map rules (see the module docstring)."""
    from .. import scenarios
    from .episodes import START_CLEARANCE

    side = min(cm.geometry.ny, cm.geometry.nx) * cm.geometry.resolution
    lo, hi = REAL_MAP_DISTANCE
    min_d = min(lo, 0.3 * side)
    max_d = max(min_d, min(hi, 0.9 * side))
    margin = min(5.0, 0.2 * side)
    reasons: list[str] = []
    for attempt in range(REAL_MAP_ATTEMPTS):
        s = seed if attempt == 0 else int(np.random.SeedSequence([seed, attempt]).generate_state(1)[0])
        try:
            return scenarios.sample_task(scene, task, seed=s % (2**31), costmap=cm, min_distance=min_d,
                                         max_distance=max_d, max_tries=REAL_MAP_TRIES, margin=margin,
                                         clearance=START_CLEARANCE, max_detour=MAX_DETOUR,
                                         max_length=MAX_DETOUR * max_d)
        except ValueError as exc:
            if "has no non-lethal" in str(exc):
                raise ValueError(f"world: {label} admits no {task} task: {exc}") from exc
            reasons.append(str(exc))
    detail = reasons[-1].split("(", 1)[1].split(")", 1)[0] if reasons and "(" in reasons[-1] else ""
    raise ValueError(
        f"world: {label} admits no {task} task with start and goal {min_d:.0f}-{max_d:.0f} m apart whose plan is "
        f"at most {MAX_DETOUR:g} x the straight distance and {MAX_DETOUR * max_d:.0f} m long "
        f"({REAL_MAP_ATTEMPTS} x {REAL_MAP_TRIES} pairs tried; last rejections: {detail})")
