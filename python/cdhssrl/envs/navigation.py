"""The navigation environment behind every benchmark id (``cdhssrl/CrossDomain-v0`` ...)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import _core
from ..costmap import build_cost_map, make_params
from ..episodes import EpisodeLog
from ..planning import DStarLite, extract_waypoints
from ..sim import RobotParams, SimConfig
from .episodes import (
    BENCHMARKS,
    CROSSDOMAIN_TASKS,
    SPLITS,
    EpisodeSpec,
    WorldOptions,
    episode_spec,
    start_mode,
)
from .worlds import parse_world, resolve_time_limit, split_ids_for

EnvParams = _core.envs.EnvParams
TERMINATIONS = ("none", "goal", "collision", "grounding", "rollover", "time_limit")
MODE_CONTROLS = ("auto", "agent")
PLANNERS = ("dstar", "greedy")
DEFAULT_SIZE = {"crossdomain": (120, 120), "water": (120, 120), "dynamic_water": (120, 120), "land": None}
#: Time limits (control steps at 20 Hz). The procedural benchmarks' 6000 steps (300 s) are
#: over twice the longest nominal traversal of their test plans (128 s: water legs at the
#: 0.46 m/s swim speed, land at 1.5 m/s, 1.5 s per reconfiguration); 1500 steps (75 s)
#: were below the median (about 60 s nominal), leaving most water episodes impossible.
DEFAULT_MAX_STEPS = {"crossdomain": 6000, "water": 6000, "dynamic_water": 6000, "land": 600}
_TRANSITION_EVENTS = {(0, 1): "enter_from_water", (2, 1): "enter_from_land", (1, 0): "reach_water",
                      (1, 2): "reach_land", (0, 2): "water_to_land", (2, 0): "land_to_water"}


class NavigationEnv(gym.Env):
    """Safe navigation of a tracked amphibious robot across water, shoreline and land.

    Description:
        The robot follows a global plan from CD-GRP (D* Lite over the cross-domain cost
        map) from a start to a goal. Four benchmarks share this class: ``crossdomain``
        (procedural coastal worlds or the Sand Island map; tasks water_to_land,
        land_to_water, multi_transition), ``water`` (water surface with rocks, buoys and
        piers), ``dynamic_water`` (the same with moving vessels crossing the plan) and
        ``land`` (the real BARN worlds with the challenge's start and goal). Dynamics run
        natively (``ode`` rigid body or ``planar`` 3-DOF) at 20 Hz.

    Spaces:
        Action: ``Box([-1, 1]^2)``, the normalised command (v, omega); finite values out
        of range are clipped, NaN or infinite values raise ValueError. With
        ``mode_control="agent"`` a ``Dict(mode=Discrete(3), command=Box)``.
        Observation: ``Box`` float32 with the named layout ``env.unwrapped.obs_layout``
        (name -> slice): lidar, body velocity, attitude, goal, next waypoints with their
        domains, domain under the robot, depth and slope here and ahead, mode and
        reconfiguration state, water current in the body frame (docs/architecture.md).

    Rewards:
        ``progress_coef`` x metres of progress along the plan, minus ``time_penalty``
        per step and ``energy_coef`` |a|^2, ``goal_bonus`` at the goal, minus
        ``collision_penalty`` / ``grounding_penalty`` / ``rollover_penalty`` on those
        events and ``violation_penalty`` per step in a forbidden (lethal) cell. Risk
        shaping is left to agents (a wrapper).

    Starting State:
        The episode id (drawn from the split with ``np_random``, or ``options["episode"]``)
        fixes the world, start and goal; the robot starts at rest facing its first
        waypoint in the mode that suits the domain under it.

    Episode End:
        Terminated on goal (within 0.5 m), collision (obstacle, vessel or the map edge),
        grounding or rollover; truncated at the time limit (``time_limit``).

    Arguments:
        benchmark: ``crossdomain`` | ``water`` | ``dynamic_water`` | ``land``.
        task: crossdomain only: one of water_to_land, land_to_water, multi_transition,
            or ``mixed`` (default: the three in turn over the episode ids).
        dynamics: ``ode`` (default) or ``planar``.
        current_speed, current_direction: uniform water current (m/s, rad).
        noise_std: Gaussian perception noise (normalised units) on the sensed features.
        obstacle_density: fraction of the map covered by rocks (procedural worlds).
        mode_control: ``auto`` (the environment's threshold rule) or ``agent``.
        max_steps: fixed time limit in control steps (default ``DEFAULT_MAX_STEPS``).
        time_limit: ``"fixed"`` (``max_steps``), ``"plan"`` (per episode from its plan:
            ``clip(3 x T_nominal, 30 s, 600 s)``, ``T_nominal`` the plan at each domain's
            nominal speed; :mod:`cdhssrl.envs.worlds`) or a
            :class:`~cdhssrl.envs.worlds.PlanTimeLimit`; None (default): ``"plan"`` on
            real maps (Sand Island, user worlds) unless ``max_steps`` is given, else
            ``"fixed"``. The reset info's ``time_limit_steps`` and ``nominal_time`` say
            what an episode got.
        split: ``train`` | ``val`` | ``test`` (80/10/10 of the episode ids).
        episodes: the episode ids reset draws from (ids of ``split``; default: all of
            them). A small set keeps every world in the episode cache, so resets do not
            regenerate worlds (benchmarks, fixed evaluation sets); ``options["episode"]``
            still selects any id.
        world: ``procedural`` (default), ``sandisland`` (crossdomain), or a world of the
            user's: a :class:`~cdhssrl.envs.worlds.Heightmap` or the dict ``{"heightmap":
            PNG, "resolution": m, "z_min": m, "z_max": m, "water_level": m}``, a
            :class:`~cdhssrl.world.Terrain`, a BARN ``.npz`` or ``.world`` path (land);
            see :mod:`cdhssrl.envs.worlds`.
        size, resolution: procedural world size (cells) and cell size (m).
        vessels, vessel_speed: dynamic_water only: vessels per episode and speed range.
        waterscenes_root: water / dynamic_water: a WaterScenes root; episode ids cycle
            over its frames (radar targets as obstacles, shore from the free-space mask).
        mvtd_root: dynamic_water: an MVTD split root; vessel speeds and courses come from
            its tracks (``cdhssrl.envs.dataset_worlds.mvtd_vessels``).
        replan_distance: replan from the robot's position (D* Lite move_start + replan)
            when it strays farther than this from the plan (m).
        planner: ``dstar`` (default: CD-GRP, the global D* Lite plan) or ``greedy``: a
            myopic local plan instead (ablation A1 of CD-HSSRL): from the robot's cell, a
            greedy descent over the 8-neighbours, each step to the passable unvisited
            neighbour minimising edge cost + straight-line distance to the goal, for at
            most ``greedy_horizon`` cells (or to the goal or a dead end); recomputed from
            the robot's position when less than half of it is left, or when the robot
            strays ``replan_distance`` from it. Guidance, waypoints and the progress
            reward then follow this local plan.
        greedy_horizon: the greedy planner's horizon (cells, >= 2).
        random_start: probability (in [0, 1], default 0) that a reset starts the robot
            at a random vertex of the episode's plan (uniform over its first 90 % of arc
            length, facing along the plan, at rest, in the mode that suits the domain
            there) instead of the episode's start, and replans from there; for training,
            so that the shore and the later transitions are seen early. The info of such
            a reset has ``random_start=True``. Evaluation should keep 0 (the real start).
        plan_costmap: ``CostMapParams`` fields (a mapping; default None: the episode's
            own map) for a copy of the episode's cost map that the plan, its waypoints and
            the progress reward are made on, e.g. ``{"slope_inflation_radius": 1.5}`` to
            keep plans off the banks' lethal cells or a wider ``inflation_radius``. Fields
            that change which cells are lethal or their domains (the weights of G and the
            inflation laws do not) are refused: the world, its lethal cells and domains
            stay the episode's.
        plan_margin: (m, default 0: off) a margin that plans keep from the episode's
            lethal cells: on the plan's copy of the cost map, every free cell whose centre
            lies within ``plan_margin`` of a lethal cell's centre is marked as an obstacle
            (so it is lethal for D* Lite and carries the obstacle cost and inflation of
            ``plan_costmap``), except within 1 m of the start and the goal. One cell at
            0.5 m resolution needs 0.75 (the diagonal neighbours at 0.71 m count), and
            closes the one-cell gaps between lethal bank cells that a plan can thread but a
            hull 0.42 m wide, a few degrees off the line, cannot. Only the plan sees the
            margin: the simulator, its forbidden cells and the safety rows keep the
            episode's own map. If no path exists with the margin, the plan is made without
            it; when the robot replans from inside the margin, the margin cells within
            ``plan_margin`` of it are cleared first (a lethal start has no plan).
            Obstacles added later by :meth:`update_obstacles` get no margin.
        random_start_yaw: (rad, in [0, pi], default 0) a random start's heading is the
            plan's plus a uniform draw from ``[-random_start_yaw, random_start_yaw]`` (pi:
            any heading), so that training also sees the robot facing a shore, an obstacle
            or away from the plan; the real start always faces along the plan.
        render_mode: ``None`` or ``"rgb_array"``.
        **params: any :class:`EnvParams` field (reward weights, lidar, ...).

    Version History:
        * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        benchmark: str = "crossdomain",
        *,
        task: str | None = None,
        dynamics: str = "ode",
        current_speed: float = 0.0,
        current_direction: float = 0.0,
        noise_std: float = 0.0,
        obstacle_density: float | None = None,
        mode_control: str = "auto",
        max_steps: int | None = None,
        time_limit: Any = None,
        split: str = "train",
        episodes: Sequence[int] | None = None,
        world: Any = "procedural",
        size: tuple[int, int] | None = None,
        resolution: float = 0.5,
        vessels: int = 3,
        vessel_speed: tuple[float, float] = (0.3, 1.0),
        replan_distance: float = 3.0,
        planner: str = "dstar",
        greedy_horizon: int = 30,
        random_start: float = 0.0,
        random_start_yaw: float = 0.0,
        plan_costmap: Mapping[str, Any] | None = None,
        plan_margin: float = 0.0,
        waterscenes_root: str | None = None,
        mvtd_root: str | None = None,
        render_mode: str | None = None,
        robot: RobotParams | None = None,
        **params: Any,
    ) -> None:
        if benchmark not in BENCHMARKS:
            raise ValueError(f"benchmark: unknown benchmark {benchmark!r}; expected one of {', '.join(BENCHMARKS)}")
        if task is not None and (benchmark != "crossdomain" or task not in (*CROSSDOMAIN_TASKS, "mixed")):
            allowed = ", ".join((*CROSSDOMAIN_TASKS, "mixed")) if benchmark == "crossdomain" else "none"
            raise ValueError(f"task: unknown task {task!r} for {benchmark}; expected {allowed}")
        if dynamics not in ("ode", "planar"):
            raise ValueError(f"dynamics: unknown backend {dynamics!r}; expected 'ode' or 'planar'")
        if mode_control not in MODE_CONTROLS:
            raise ValueError(f"mode_control: expected 'auto' or 'agent', got {mode_control!r}")
        if planner not in PLANNERS:
            raise ValueError(f"planner: expected 'dstar' or 'greedy', got {planner!r}")
        if isinstance(greedy_horizon, bool) or not isinstance(greedy_horizon, (int, np.integer)) or greedy_horizon < 2:
            raise ValueError(f"greedy_horizon: expected an integer >= 2 (cells), got {greedy_horizon!r}")
        if isinstance(random_start, bool) or not isinstance(random_start, (int, float)) \
                or not 0.0 <= float(random_start) <= 1.0:
            raise ValueError(f"random_start: expected a probability in [0, 1], got {random_start!r}")
        self._plan_params = _plan_params(plan_costmap)
        if isinstance(plan_margin, bool) or not isinstance(plan_margin, (int, float)) \
                or not math.isfinite(plan_margin) or not 0.0 <= float(plan_margin) <= 5.0:
            raise ValueError(f"plan_margin: expected a distance in [0, 5] m, got {plan_margin!r}")
        self.plan_margin = float(plan_margin)
        if isinstance(random_start_yaw, bool) or not isinstance(random_start_yaw, (int, float)) \
                or not 0.0 <= float(random_start_yaw) <= math.pi:
            raise ValueError(f"random_start_yaw: expected an angle in [0, pi] rad, got {random_start_yaw!r}")
        if split not in SPLITS:
            raise ValueError(f"split: expected one of {', '.join(SPLITS)}, got {split!r}")
        world = parse_world(world, benchmark)  # loads and checks a user's world (ValueError naming the file)
        if world != "procedural" and (waterscenes_root is not None or mvtd_root is not None):
            raise ValueError("world: WaterScenes / MVTD roots go with the procedural world only")
        if waterscenes_root is not None and benchmark not in ("water", "dynamic_water"):
            raise ValueError("waterscenes_root: only the water and dynamic_water benchmarks take WaterScenes frames")
        if mvtd_root is not None and benchmark != "dynamic_water":
            raise ValueError("mvtd_root: only the dynamic_water benchmark takes MVTD vessel tracks")
        for name, root in (("waterscenes_root", waterscenes_root), ("mvtd_root", mvtd_root)):
            if root is not None and not Path(root).is_dir():
                raise ValueError(f"{name}: {root} is not a folder")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        for name, v in (("current_speed", current_speed), ("noise_std", noise_std),
                        ("replan_distance", replan_distance), ("resolution", resolution)):
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{name}: expected a finite number >= 0, got {v!r}")
        if not math.isfinite(current_direction):
            raise ValueError("current_direction: must be finite")
        if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer))):
            raise ValueError(f"max_steps: expected an integer number of steps, got {max_steps!r}")
        self._time_rule = resolve_time_limit(time_limit, max_steps, world)
        if obstacle_density is not None and not 0.0 <= obstacle_density <= 0.5:
            raise ValueError(f"obstacle_density: expected a fraction in [0, 0.5], got {obstacle_density!r}")
        self.benchmark = benchmark
        self.task = task
        self.mode_control = mode_control
        self.split = split
        self.render_mode = render_mode
        self.replan_distance = float(replan_distance)
        self.planner = planner
        self.greedy_horizon = int(greedy_horizon)
        self.random_start = float(random_start)
        self.random_start_yaw = float(random_start_yaw)
        self._world_opts = WorldOptions(
            benchmark, task, world, tuple(size or DEFAULT_SIZE[benchmark] or (0, 0)), float(resolution),
            obstacle_density, int(vessels), (float(vessel_speed[0]), float(vessel_speed[1])),
            None if waterscenes_root is None else str(waterscenes_root), None if mvtd_root is None else str(mvtd_root))
        self._sim_cfg = SimConfig()
        self._sim_cfg.backend = dynamics
        self._sim_cfg.current_speed = float(current_speed)
        self._sim_cfg.current_direction = float(current_direction)
        self._sim_cfg.validate()  # here, not at the first reset (e.g. current_speed above 3 m/s)
        self._robot = robot if robot is not None else RobotParams()
        self._robot.validate()
        self._params = EnvParams()
        self._params.noise_std = float(noise_std)
        self._params.auto_mode = mode_control == "auto"
        self._params.max_steps = int(max_steps if max_steps is not None else DEFAULT_MAX_STEPS[benchmark])
        self._fixed_max_steps = self._params.max_steps
        for key, value in params.items():
            if not hasattr(self._params, key) or key.startswith("_") or key in ("validate", "obs_size"):
                raise TypeError(f"unknown option {key!r} for {benchmark}")
            if key == "auto_mode":  # would contradict the action space
                raise TypeError("auto_mode: set it with mode_control='auto' or 'agent'")
            setattr(self._params, key, value)
        self._params.validate()
        self._ids = split_ids_for(self._world_opts, split)
        if episodes is not None:
            chosen = np.asarray(episodes)
            if chosen.ndim != 1 or chosen.size == 0 or not np.issubdtype(chosen.dtype, np.integer):
                raise ValueError(f"episodes: expected a non-empty sequence of integer ids, got {episodes!r}")
            outside = np.setdiff1d(chosen, self._ids)
            if outside.size:
                raise ValueError(f"episodes: ids {outside.tolist()} are not in the {split!r} split of {benchmark}")
            self._ids = chosen.astype(np.int64)
        n = self._params.obs_size
        self.obs_layout = self._layout()
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        command = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = (command if mode_control == "auto"
                             else spaces.Dict({"mode": spaces.Discrete(3), "command": command}))
        self._obs = np.zeros(n, dtype=np.float32)
        self._core: Any = None
        self._core_key: tuple[int, int] | None = None
        self.spec_: EpisodeSpec | None = None
        self._planner: DStarLite | None = None
        self._plan_xy: np.ndarray | None = None
        self._prev_domain = 0
        self._distance = 0.0
        self.last_episode: EpisodeLog | None = None
        self._episode_seed = 0
        self._private_costmap = False
        self._margin = np.zeros(0, dtype=np.int64)  # flat cells plan_margin marked on the plan's map

    # ------------------------------------------------------------------ helpers
    def _layout(self) -> dict[str, slice]:
        out, k = {}, 0
        for name, size in _core.envs.obs_layout(self._params):
            out[name] = slice(k, k + size)
            k += size
        return out

    def _planning_map(self, spec: EpisodeSpec, margin: bool = True) -> EpisodeSpec:
        """The episode with the cost map of ``plan_costmap`` (built on the cached map's own
        terrain, border walls included; the cached spec stays as it is) and, with
        ``margin``, ``plan_margin`` marked on it (:func:`margin_cells`)."""
        cm = build_cost_map(spec.costmap.terrain, spec.costmap.params, **self._plan_params)
        self._margin = np.zeros(0, dtype=np.int64)
        if margin and self.plan_margin > 0.0:
            self._margin = margin_cells(cm, self.plan_margin, keep=(spec.start, spec.goal))
            if self._margin.size:
                cm.set_obstacles(self._margin, 1)
        return dataclasses.replace(spec, costmap=cm)

    def _make_core(self, spec: EpisodeSpec) -> Any:
        key = (id(spec.terrain), spec.episode, self._params.max_steps)
        if self._core is None or self._core_key != key:
            self._core = self._new_core(spec)
            self._core_key = key
        return self._core

    def _new_core(self, spec: EpisodeSpec) -> Any:
        """Builds the native core for a world (a vector environment overrides this hook)."""
        return _core.envs.EnvCore(spec.terrain, spec.costmap.domain, spec.costmap.lethal, self._robot,
                                  self._sim_cfg, self._params)

    def _leave_margin(self, p: tuple[float, float]) -> None:
        """A robot that stands in a ``plan_margin`` cell would be a lethal start for the
        planner (no plan from there): the margin cells within ``plan_margin`` of it are
        cleared from the plan's map (for the rest of the episode), so the plan leads out."""
        cm = self.spec_.costmap
        g = cm.geometry
        iy, ix = cm.terrain.world_to_cell(p[0], p[1])
        if not (0 <= ix < g.nx and 0 <= iy < g.ny) or not np.isin(iy * g.nx + ix, self._margin):
            return
        near = _centre_distance(g, self._margin, p) <= self.plan_margin
        changed = cm.set_obstacles(self._margin[near], 0)
        self._margin = self._margin[~near]
        if self.planner == "dstar":
            self._planner.update(changed)

    def _set_plan(self, start: tuple[float, float]) -> None:
        assert self.spec_ is not None and self._planner is not None
        if self._margin.size:
            self._leave_margin(start)
        if self.planner == "greedy":
            cells = greedy_path(self.spec_.costmap, start, self.spec_.goal, self.greedy_horizon)
            if len(cells) >= 2 and self.spec_.costmap.lethal[cells[0, 0], cells[0, 1]]:
                # the robot stands in a lethal cell (it drifted in, or the start is on its
                # edge): no passable move leaves it, so the plan starts at the next cell
                cells = cells[1:]
            if len(cells) < 2:  # a dead end right here: keep the old plan (if any)
                if self._plan_xy is not None:
                    return
                cells = np.repeat(cells[:1], 2, axis=0)
            wps = extract_waypoints(self.spec_.costmap, cells)
            g = self.spec_.costmap.geometry
            xy = np.stack([g.x0 + (cells[:, 1] + 0.5) * g.resolution, g.y0 + (cells[:, 0] + 0.5) * g.resolution], 1)
        else:
            res = self._planner.replan() if self._plan_xy is not None else self._planner.plan(start, self.spec_.goal)
            if not res.found:  # the task sampler guarantees a path at reset; keep the old plan otherwise
                return
            wps = extract_waypoints(self.spec_.costmap, res)
            xy = res.xy
        codes = {"water": 0, "transition": 1, "land": 2}
        w = np.array([[p.x, p.y, codes[p.domain]] for p in wps], dtype=np.float64)
        self._plan_xy = np.asarray(xy, dtype=np.float64)
        self._core.set_plan(self._plan_xy, w[1:] if len(w) > 1 else w)

    # ------------------------------------------------------------------ accessors
    @property
    def plan_xy(self) -> np.ndarray | None:
        """The current CD-GRP plan: ``(n, 2)`` read-only world ``(x, y)`` of the path's cell
        centres (m), start to goal; a new array after every replan (None before reset)."""
        return self._plan_xy

    @property
    def robot_pose(self) -> tuple[float, float, float]:
        """The robot's true ``(x, y, yaw)`` (m, m, rad; ENU, yaw counter-clockwise from +x)."""
        if self._core is None:
            raise RuntimeError("robot_pose: call reset() first")
        b = self._core.state().body
        return float(b.x), float(b.y), float(b.yaw)

    @property
    def robot_velocity(self) -> tuple[float, float]:
        """The robot's true horizontal velocity ``(vx, vy)`` in the world frame (m/s)."""
        if self._core is None:
            raise RuntimeError("robot_velocity: call reset() first")
        b = self._core.state().body
        return float(b.vx), float(b.vy)

    @property
    def vessel_states(self) -> np.ndarray:
        """The vessels now: ``(n, 6)`` rows of x, y, vx, vy, heading, radius (m, m/s, rad)."""
        if self._core is None:
            raise RuntimeError("vessel_states: call reset() first")
        return np.asarray(self._core.vessel_states(), dtype=np.float64).reshape(-1, 6)

    @property
    def robot_params(self) -> RobotParams:
        """The robot's parameters (limits ``track_speed_max``, ``turn_rate_max``, modes, ...)."""
        return self._robot

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"episode"}
        if unknown:
            raise ValueError(f"options: unknown keys {sorted(unknown)}; known: ['episode']")
        if "episode" in options:
            episode = options["episode"]
            if isinstance(episode, bool) or not isinstance(episode, (int, np.integer)):
                raise ValueError(f"options['episode']: expected an integer episode id, got {episode!r}")
            episode = int(episode)
        else:
            episode = int(self._ids[int(self.np_random.integers(len(self._ids)))])
        world = episode_spec(self._world_opts, episode)
        # the plan's map (plan_costmap, plan_margin) is a copy; the simulator gets the world's
        self._margin = np.zeros(0, dtype=np.int64)
        spec = self._planning_map(world) if self._plan_params or self.plan_margin > 0.0 else world
        self.spec_ = spec
        self._private_costmap = False
        self._params.max_steps = self._episode_max_steps(spec)
        core = self._make_core(world)
        core.set_vessels(spec.vessels)
        self._planner = DStarLite(spec.costmap)
        self._plan_xy = None
        self._set_plan(spec.start)
        if self._plan_xy is None and self.plan_margin > 0.0:  # the margin closed every way: plan without it
            spec = self.spec_ = self._planning_map(world, margin=False)
            self._planner = DStarLite(spec.costmap)
            self._set_plan(spec.start)
        start = (float(spec.start[0]), float(spec.start[1]))
        random_start = False
        if self.random_start > 0.0 and self._plan_xy is not None and len(self._plan_xy) > 2 \
                and self.np_random.random() < self.random_start:
            xy = self._plan_xy
            cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
            i = int(np.searchsorted(cum, self.np_random.uniform(0.0, 0.9 * cum[-1])))
            i = min(max(i, 1), len(xy) - 2)
            start = (float(xy[i, 0]), float(xy[i, 1]))
            if self.planner == "dstar":
                self._planner.move_start(start)
            self._set_plan(start)
            random_start = True
        first = self._plan_xy[min(3, len(self._plan_xy) - 1)] if self._plan_xy is not None else spec.goal
        yaw = math.atan2(first[1] - start[1], first[0] - start[0])
        if random_start and self.random_start_yaw > 0.0:
            yaw += float(self.np_random.uniform(-self.random_start_yaw, self.random_start_yaw))
        mode = start_mode(spec.costmap, start)
        self._episode_seed = int(self.np_random.integers(2**63 - 1))
        core.reset(start[0], start[1], yaw, mode, spec.goal[0], spec.goal[1], self._episode_seed, self._obs)
        self._prev_domain = int(core.domain_at(*start))
        self._distance = 0.0
        self._trail: list[tuple[float, float, int]] = [(start[0], start[1], mode)]
        info = {"episode": episode, "task": spec.task, "world": spec.name, "split": self.split,
                "domain": self._prev_domain, "rule_mode": int(core.rule_mode), "mode": mode,
                "optimal_length": spec.optimal_length,
                "waypoint_index": int(core.next_waypoint), "plan_version": 0, "random_start": random_start,
                "time_limit_steps": self._params.max_steps, "nominal_time": spec.nominal_time,
                "pose": self._pose()}
        self._plan_version0 = int(core.plan_version)
        return self._obs.copy(), info

    def _pose(self) -> np.ndarray:
        """The robot's world pose now: ``(3,)`` float64 x, y (m), yaw (rad), as ``info["pose"]``."""
        b = self._core.state().body
        return np.array([b.x, b.y, b.yaw], dtype=np.float64)

    def _episode_max_steps(self, spec: EpisodeSpec) -> int:
        """The episode's time limit in steps: the fixed one, or from its plan."""
        if self._time_rule is None or spec.nominal_time is None:
            return self._fixed_max_steps
        return self._time_rule.steps(spec.nominal_time, self._sim_cfg.control_dt)

    def _parse_action(self, action: Any) -> tuple[float, float, int]:
        if self.mode_control == "agent":
            if not isinstance(action, dict) or set(action) != {"mode", "command"}:
                raise ValueError("action: expected a dict with keys 'mode' and 'command'")
            mode = action["mode"]
            if isinstance(mode, np.ndarray):
                if mode.size != 1:
                    raise ValueError(f"action['mode']: expected one integer, got shape {mode.shape}")
                mode = mode.reshape(()).item()
            if isinstance(mode, bool) or not isinstance(mode, (int, np.integer)) or not 0 <= int(mode) <= 2:
                raise ValueError(f"action['mode']: expected 0 (water), 1 (transition) or 2 (land), got {mode!r}")
            cmd = action["command"]
            m = int(mode)
        else:
            cmd, m = action, -1
        a = np.asarray(cmd, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"action: expected shape (2,) (v, omega), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action: contains NaN or infinite values: {a}")
        return float(a[0]), float(a[1]), m

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._core is None or self.spec_ is None:
            raise RuntimeError("step() called before reset()")
        if self._core.done:
            raise RuntimeError("step() called on a finished episode; call reset()")
        v, w, m = self._parse_action(action)
        r = self._core.step(v, w, m, self._obs)
        return self._after_step(r)

    def _after_step(self, r: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Bookkeeping after a native step: replanning, trail, info, episode log."""
        self._distance += r.distance
        transition = _TRANSITION_EVENTS.get((self._prev_domain, r.domain))
        self._prev_domain = r.domain
        if self.render_mode is not None:
            st = self._core.state().body
            self._trail.append((st.x, st.y, r.mode))
        if not r.terminated and not r.truncated and (
                self._core.cross_track > self.replan_distance
                or (self.planner == "greedy" and self._core.guide_remaining
                    < 0.5 * self.greedy_horizon * self.spec_.costmap.geometry.resolution)):
            st = self._core.state().body
            if self.planner == "dstar":
                self._planner.move_start((st.x, st.y))
            self._set_plan((st.x, st.y))
        info = {
            "cost": 1.0 if r.violation else 0.0,
            "collision": r.collision,
            "grounding": r.grounding,
            "rollover": r.rollover,
            "violation": r.violation,
            "forbidden": r.forbidden,
            "domain": r.domain,
            # the mode the environment's rule picks now (EnvParams.mode_rule): what
            # mode_control="auto" requests at the next step, offered to agents that choose
            "rule_mode": r.rule_mode,
            "mode": r.mode,
            "switched": r.switched,
            "transition": transition,
            "energy": r.energy,
            "energy_j": r.energy_j,
            "distance": self._distance,
            "progress": r.progress,
            "progress_time": r.progress_time,
            "goal_distance": r.goal_distance,
            "waypoint_index": int(self._core.next_waypoint),
            # replans since reset: a change between two steps means a new plan (waypoint indices restart)
            "plan_version": int(self._core.plan_version) - self._plan_version0,
            "termination": TERMINATIONS[r.termination],
            "is_success": r.termination == 1,
            "pose": self._pose(),
        }
        if r.terminated or r.truncated:
            self.last_episode = self.episode_log()
            info["episode_log"] = self.last_episode
        return self._obs.copy(), float(r.reward), bool(r.terminated), bool(r.truncated), info

    def episode_log(self) -> EpisodeLog:
        """The current (or just finished) episode as an :class:`~cdhssrl.episodes.EpisodeLog`."""
        if self._core is None or self.spec_ is None:
            raise RuntimeError("episode_log() called before reset()")
        L = self._core.log()
        term = TERMINATIONS[L["termination"]] if L["termination"] else "time_limit"
        collision, grounding = bool(L["collision"].any()), bool(L["grounding"].any())
        return EpisodeLog(
            benchmark=self.benchmark, task=self.spec_.task, seed=self._episode_seed % (2**31),
            episode=self.spec_.episode, dt=self._sim_cfg.control_dt, positions=L["positions"],
            modes=L["modes"], domains=L["domains"], actions=L["actions"], switched=L["switched"],
            collision=L["collision"], grounding=L["grounding"], rollover=L["rollover"],
            violation=L["violation"], rewards=L["rewards"], costs=L["costs"],
            success=term == "goal" and not collision and not grounding, termination=term,
            goal=np.asarray(self.spec_.goal, dtype=np.float64), optimal_length=self.spec_.optimal_length,
            extra={"world": self.spec_.name, "split": self.split, "time_limit_steps": self._params.max_steps,
                   "time_limit": "fixed" if self._time_rule is None else "plan",
                   "nominal_time": self.spec_.nominal_time},
        )

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from .render import render_top_down

        if self.spec_ is None or self._core is None:
            raise RuntimeError("render() called before reset()")
        return render_top_down(self.spec_, self._plan_xy, self._trail, self._core)

    def update_obstacles(self, cells: np.ndarray, value: int = 1) -> int:
        """Adds (1) or removes (0) obstacle cells during an episode and replans incrementally.

        The cost map is updated locally, D* Lite repairs its search from the changed
        cells and the robot's guidance switches to the new plan. Returns the number of
        changed cost-map cells. (The simulator's collision geometry keeps the world's
        original obstacles: this models map knowledge, e.g. a newly charted hazard.)
        """
        if self.spec_ is None or self._planner is None:
            raise RuntimeError("update_obstacles() called before reset()")
        st = self._core.state().body
        if not self._private_costmap:
            # The cached spec (and its cost map) is shared by every environment on this
            # episode: change a private copy, with a planner of its own on it.
            cm = build_cost_map(self.spec_.costmap.terrain, self.spec_.costmap.params)
            self.spec_ = dataclasses.replace(self.spec_, costmap=cm)
            self._planner = DStarLite(cm)
            self._plan_xy = None
            self._set_plan((st.x, st.y))
            self._private_costmap = True
            self._core_key = None  # the core's grids change too: the next reset builds a fresh one
        cm = self.spec_.costmap
        changed = cm.set_obstacles(cells, value)
        lethal = cm.lethal.ravel()[changed].astype(bool)
        if self._margin.size:  # the plan's margin cells are not the simulator's (unless set here)
            lethal &= ~(np.isin(changed, self._margin) & ~np.isin(changed, np.asarray(cells).ravel()))
        self._core.update_cells(changed, cm.domain.ravel()[changed], lethal)
        if self.planner == "dstar":
            self._planner.update(changed)
            self._planner.move_start((st.x, st.y))
        self._set_plan((st.x, st.y))
        return int(changed.size)


#: CostMapParams fields plan_costmap may set: weights and inflation laws, which change the
#: plan but not which cells are lethal or their domains.
PLAN_COSTMAP_FIELDS = ("alpha", "beta", "delta", "eta", "inflation_radius", "cost_scaling_factor",
                       "slope_inflation_radius", "slope_scaling_factor", "deep_decay", "traction_ref")


def _plan_params(plan_costmap: Any) -> dict[str, float]:
    """Checked ``plan_costmap`` overrides (ValueError naming the argument and the field)."""
    if plan_costmap is None:
        return {}
    if not isinstance(plan_costmap, Mapping):
        raise ValueError(f"plan_costmap: expected a mapping of cost-map fields, got {type(plan_costmap).__name__}")
    out: dict[str, float] = {}
    for k, v in plan_costmap.items():
        if k not in PLAN_COSTMAP_FIELDS:
            raise ValueError(f"plan_costmap: {k!r} cannot be set for planning; expected one of "
                             f"{', '.join(PLAN_COSTMAP_FIELDS)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"plan_costmap.{k}: expected a finite number, got {v!r}")
        out[k] = float(v)
    try:
        make_params(**out)
    except ValueError as exc:
        raise ValueError(f"plan_costmap: {exc}") from exc
    return out


def margin_cells(costmap: Any, margin: float, keep: Sequence[Sequence[float]] = ()) -> np.ndarray:
    """Flat indices of the free cells of ``costmap`` whose centres lie within ``margin`` (m)
    of a lethal cell's centre, leaving out those within 1 m of a point of ``keep`` (the
    start and the goal, which must stay reachable): ``NavigationEnv(plan_margin=...)``."""
    lethal = np.asarray(costmap.lethal, dtype=bool)
    g = costmap.geometry
    res = float(g.resolution)
    r = int(math.floor(margin / res))
    near = lethal.copy()
    ny, nx = lethal.shape
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if (dy == 0 and dx == 0) or math.hypot(dy, dx) * res > margin:
                continue
            src = lethal[max(0, -dy):ny - max(0, dy), max(0, -dx):nx - max(0, dx)]
            near[max(0, dy):ny - max(0, -dy), max(0, dx):nx - max(0, -dx)] |= src
    cells = np.flatnonzero(near & ~lethal).astype(np.int64)
    for q in keep:
        cells = cells[_centre_distance(g, cells, q) > 1.0]
    return cells


def _centre_distance(geometry: Any, cells: np.ndarray, p: Sequence[float]) -> np.ndarray:
    """Distances (m) from the point ``p`` to the centres of the flat ``cells`` of a grid."""
    iy, ix = np.divmod(np.asarray(cells, dtype=np.int64), geometry.nx)
    r = float(geometry.resolution)
    return np.hypot(geometry.x0 + (ix + 0.5) * r - float(p[0]), geometry.y0 + (iy + 0.5) * r - float(p[1]))


def greedy_path(costmap: Any, start: Sequence[float], goal: Sequence[float], horizon: int) -> np.ndarray:
    """A myopic plan (the ``planner="greedy"`` ablation): ``(n, 2)`` int64 ``(iy, ix)`` cells.

    From the cell of ``start``, each step moves to the passable, not yet visited
    8-neighbour minimising ``edge cost + |neighbour - goal|`` (edge cost as D* Lite's:
    ``length * (1 + (G[a] + G[b]) / 2)``, no diagonal past a lethal cell); it stops at the
    goal's cell, after ``horizon`` moves or at a dead end. No search, no backtracking.
    """
    g = costmap.geometry
    G = np.asarray(costmap.G, dtype=np.float64)
    lethal = np.asarray(costmap.lethal, dtype=bool)
    ny, nx = G.shape
    res = float(g.resolution)

    def cell(p: Sequence[float]) -> tuple[int, int]:
        ix = int(np.clip(math.floor((p[0] - g.x0) / res), 0, nx - 1))
        iy = int(np.clip(math.floor((p[1] - g.y0) / res), 0, ny - 1))
        return iy, ix

    cy, cx = cell(start)
    gy, gx = cell(goal)
    path = [(cy, cx)]
    seen = {(cy, cx)}
    for _ in range(int(horizon)):
        if (cy, cx) == (gy, gx):
            break
        best, best_f = None, math.inf
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                y, x = cy + dy, cx + dx
                if (dy == 0 and dx == 0) or not (0 <= y < ny and 0 <= x < nx) or lethal[y, x] or (y, x) in seen:
                    continue
                if dy and dx and (lethal[cy, x] or lethal[y, cx]):
                    continue
                f = math.hypot(dy, dx) * (1.0 + 0.5 * (G[cy, cx] + G[y, x])) + math.hypot(gy - y, gx - x)
                if f < best_f:
                    best, best_f = (y, x), f
        if best is None:
            break
        cy, cx = best
        path.append(best)
        seen.add(best)
    return np.asarray(path, dtype=np.int64).reshape(-1, 2)
