"""Conformance and contract tests for the gymnasium environments (cdhssrl.envs).

Every registered id goes through gymnasium's and Stable-Baselines3's checkers and two
same-seed rollouts that must be bitwise identical (gymnasium's own tests/envs/test_envs.py
does the same), on both dynamics backends. The rest checks the environment contract of
docs/DESIGN.md: the observation layout and what its fields carry, the options, the info
keys and terminations, the episode log, bad input, rendering, and a short PPO run.

Speed: a new episode costs about 0.1 s of world generation, so the tests pin a few
episode ids (``options={"episode": id}``), which the spec cache then serves; ODE
rollouts stay short. The hand-made worlds at the end drive the native EnvCore directly.
"""

from __future__ import annotations

import math
import struct
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import cdhssrl.envs
from cdhssrl import _core
from cdhssrl.costmap import build_cost_map
from cdhssrl.envs import IDS, NavigationEnv, split_ids, split_of
from cdhssrl.envs.episodes import POOL_SIZE
from cdhssrl.episodes import EpisodeLog, load_npz, save_npz
from cdhssrl.metrics import compute_metrics
from cdhssrl.sim import RobotParams, SimConfig
from cdhssrl.world import Terrain

BACKENDS = ("planar", "ode")
ALL_IDS = tuple(IDS)
#: Info keys of the environment contract (docs/DESIGN.md) and the extras the env adds.
CONTRACT_KEYS = {"cost", "collision", "grounding", "rollover", "violation", "domain", "mode", "switched",
                 "transition", "energy", "distance"}
EXTRA_KEYS = {"forbidden", "energy_j", "progress", "goal_distance", "termination", "is_success"}
TRANSITIONS = {None, "enter_from_water", "enter_from_land", "reach_water", "reach_land", "water_to_land",
               "land_to_water"}
# Pinned episodes (ids into the train split, served from the spec cache after first use).
#: crossdomain land_to_water: the waypoint follower reaches the goal (planar and ode).
GOAL_EPISODE = 850
#: crossdomain multi_transition (water-land-water): the follower reaches the goal (planar).
MULTI_EPISODE = 850
#: crossdomain water_to_land: the follower grounds on the shore (planar).
GROUNDING_EPISODE = 842
#: BARN world: driving straight ahead hits a cylinder.
BARN_EPISODE = 1
#: WaterNav: starts in water.
WATER_EPISODE = 0


def make(env_id: str = "cdhssrl/CrossDomain-v0", **kwargs: Any) -> NavigationEnv:
    """The unwrapped environment of a registered id (checkers want the bare env)."""
    kwargs.setdefault("dynamics", "planar")
    return gym.make(env_id, **kwargs).unwrapped  # type: ignore[return-value]


def follow(obs: np.ndarray, layout: dict[str, slice]) -> np.ndarray:
    """A pure-pursuit policy on the observation's first waypoint (forward, left)."""
    w = obs[layout["waypoints"]]
    ang = math.atan2(float(w[1]), float(w[0]))
    return np.array([np.clip(1.0 - abs(ang), 0.2, 1.0), np.clip(2.0 * ang, -1.0, 1.0)], dtype=np.float32)


def run_follower(env: NavigationEnv, episode: int, seed: int = 0) -> tuple[list, dict, dict]:
    """Runs the follower to the episode's end; returns the steps, the reset info and the last info."""
    obs, info0 = env.reset(seed=seed, options={"episode": episode})
    steps = []
    while True:
        a = follow(obs, env.obs_layout)
        obs, r, term, trunc, info = env.step(a)
        steps.append((a, obs, r, term, trunc, info))
        if term or trunc:
            return steps, info0, info


def actions_from(seed: int, n: int) -> np.ndarray:
    """A fixed action sequence: mostly forward, turning, some values out of range."""
    rng = np.random.default_rng(seed)
    a = np.column_stack([rng.uniform(-0.3, 1.2, n), rng.uniform(-1.2, 1.2, n)])
    return a.astype(np.float32)


def rollout(env: gym.Env, seed: int, n: int, *, options: dict | None = None,
            action_seed: int | None = None) -> list[tuple]:
    """n steps of a fixed action sequence (from action_seed, default seed) after a reset
    with seed; resets (unseeded) after an episode ends."""
    acts = actions_from(seed if action_seed is None else action_seed, n)
    obs, info = env.reset(seed=seed, options=options)
    out: list[tuple] = [(obs, info)]
    for a in acts:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info))
        if term or trunc:
            out.append(env.reset())
    return out


def bits_equal(a: Any, b: Any) -> bool:
    """Bitwise equality of nested results (arrays by bytes, floats by their bits)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(bits_equal(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(bits_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        if a.dtype == object:
            return isinstance(b, np.ndarray) and a.shape == b.shape and all(bits_equal(x, y) for x, y in
                                                                             zip(a.ravel(), b.ravel()))
        return (isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
                and a.tobytes() == b.tobytes())
    if isinstance(a, float):
        return isinstance(b, float) and struct.pack("<d", a) == struct.pack("<d", b)
    if isinstance(a, EpisodeLog):
        return isinstance(b, EpisodeLog) and a == b and bits_equal(a.rewards, b.rewards) and bits_equal(
            a.positions, b.positions)
    return type(a) is type(b) and a == b


# ------------------------------------------------------------------ conformance over every id
@pytest.mark.parametrize("dynamics", BACKENDS)
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_gymnasium_checker(env_id: str, dynamics: str) -> None:
    gym_check_env(make(env_id, dynamics=dynamics), skip_render_check=True)


@pytest.mark.parametrize("dynamics", BACKENDS)
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_sb3_checker(env_id: str, dynamics: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    sb3_check_env(make(env_id, dynamics=dynamics), warn=True)


def test_checkers_agent_mode_dict_action() -> None:
    """mode_control="agent" (Dict action) passes gymnasium's checker. SB3's checker only
    warns that Dict/Tuple action spaces are not supported by SB3's algorithms (flatten
    the action with a wrapper to train SB3 agents on it); it raises no error."""
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make(mode_control="agent")
    assert isinstance(env.action_space, gym.spaces.Dict)
    gym_check_env(env)
    with pytest.warns(UserWarning, match="not supported by Stable Baselines 3"):
        sb3_check_env(make(mode_control="agent"), warn=True)


def test_checker_with_render_mode() -> None:
    gym_check_env(make(render_mode="rgb_array"))


@pytest.mark.parametrize("dynamics", BACKENDS)
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_same_seed_rollouts_identical(env_id: str, dynamics: str) -> None:
    """Two same-seed rollouts (through gym.make's wrappers) are bitwise identical, also
    when the second environment already ran an episode on the same world (core reuse);
    another seed gives another rollout."""
    n, kw = (120, {"max_steps": 50}) if dynamics == "ode" else (260, {"max_steps": 120})
    a = rollout(gym.make(env_id, dynamics=dynamics, **kw), 0, n)
    env_b = gym.make(env_id, dynamics=dynamics, **kw)
    rollout(env_b, 0, 30)
    b = rollout(env_b, 0, n)
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b)):
        assert bits_equal(x, y), f"rollouts differ at entry {k}"
    # Another seed (same actions): another episode drawn, another trajectory.
    c = rollout(gym.make(env_id, dynamics=dynamics, **kw), 1, 20, action_seed=0)
    assert c[0][1]["episode"] != a[0][1]["episode"]
    assert not bits_equal(a[:21], c[:21])


def test_episode_boundaries_are_deterministic() -> None:
    """The rollouts above cross episode ends (max_steps) and reset unseeded: the next
    episodes come from np_random, so they match too."""
    a = rollout(make(max_steps=40), 5, 90)
    b = rollout(make(max_steps=40), 5, 90)
    resets = [x for x in a if len(x) == 2]
    assert len(resets) >= 3
    assert bits_equal(a, b)


# ------------------------------------------------------------------ observation layout
def test_obs_layout_adds_up() -> None:
    env = make()
    lay = env.obs_layout
    assert list(lay) == ["lidar", "body_velocity", "attitude", "goal", "waypoints", "domain", "terrain", "mode",
                         "current", "carrots", "path", "domain_change", "rule_mode"]
    k = 0
    for s in lay.values():
        assert s.start == k and s.stop > s.start
        k = s.stop
    n = env.observation_space.shape[0]
    assert k == n == env._params.obs_size
    assert lay["lidar"].stop - lay["lidar"].start == env._params.lidar_beams
    assert lay["waypoints"].stop - lay["waypoints"].start == 5 * env._params.n_waypoints
    assert env.observation_space.dtype == np.float32
    env2 = make(lidar_beams=16, n_waypoints=2)
    assert env2.observation_space.shape[0] == n - 16 - 5
    obs, _ = env2.reset(seed=0, options={"episode": GOAL_EPISODE})
    assert obs.shape == env2.observation_space.shape


def _check_fields(env: NavigationEnv, obs: np.ndarray, info: dict) -> None:
    lay = env.obs_layout
    assert env.observation_space.contains(obs)
    dom = obs[lay["domain"]]
    assert np.array_equal(dom, np.eye(3, dtype=np.float32)[info["domain"]])
    mode = obs[lay["mode"]]
    assert np.array_equal(mode[:3], np.eye(3, dtype=np.float32)[info["mode"]])
    assert 0.0 <= mode[3] <= 1.0
    wps = obs[lay["waypoints"]].reshape(-1, 5)
    assert np.all(wps[:, 2:].sum(axis=1) == 1.0) and set(np.unique(wps[:, 2:])) <= {0.0, 1.0}
    core = env._core
    b = core.state().body
    gx, gy = env.spec_.goal
    d = math.hypot(gx - b.x, gy - b.y)
    goal = obs[lay["goal"]]
    assert goal[0] == np.float32(min(d / env._params.goal_scale, 1.0))
    bearing = math.atan2(gy - b.y, gx - b.x) - b.yaw
    assert goal[1] == np.float32(math.cos(bearing)) and goal[2] == np.float32(math.sin(bearing))
    lidar = obs[lay["lidar"]]
    assert np.array_equal(lidar, np.clip(core.ranges / env._params.lidar_range, 0, 1).astype(np.float32))
    # Depth under the robot: positive in water, negative on land.
    depth_here = obs[lay["terrain"]][0]
    if info["domain"] == 0:
        assert depth_here > 0
    elif info["domain"] == 2:
        assert depth_here < 0
    vel = obs[lay["body_velocity"]]
    assert vel[0] == np.float32(np.clip(b.u / RobotParams().track_speed_max, -1, 1))


def test_fields_carry_what_they_claim() -> None:
    """Along a water-land-water run: domain and mode one-hots match info, goal distance
    and bearing, lidar, depth sign, speed, reconfiguration state in [0, 1]."""
    env = make(task="multi_transition")
    obs, info = env.reset(seed=0, options={"episode": MULTI_EPISODE})
    _check_fields(env, obs, info)
    seen_domains, seen_modes, reconfig = set(), set(), []
    while True:
        obs, r, term, trunc, info = env.step(follow(obs, env.obs_layout))
        _check_fields(env, obs, info)
        seen_domains.add(info["domain"])
        seen_modes.add(info["mode"])
        reconfig.append(obs[env.obs_layout["mode"]][3])
        if term or trunc:
            break
    assert info["termination"] == "goal"
    assert seen_domains == {0, 1, 2} and seen_modes == {0, 1, 2}
    assert max(reconfig) > 0.9 and min(reconfig) == 0.0


# ------------------------------------------------------------------ options
def test_task_option() -> None:
    for task in ("water_to_land", "land_to_water", "multi_transition"):
        _, info = make(task=task).reset(seed=0, options={"episode": 0})
        assert info["task"] == task
    env = make(task="mixed")
    assert [env.reset(seed=0, options={"episode": e})[1]["task"] for e in (0, 1, 2)] == [
        "water_to_land", "land_to_water", "multi_transition"]
    with pytest.raises(ValueError, match="task"):
        make(task="water_to_moon")
    with pytest.raises(ValueError, match="task"):
        make("cdhssrl/WaterNav-v0", task="water_to_land")
    _, info = make("cdhssrl/WaterNav-v0").reset(seed=0, options={"episode": WATER_EPISODE})
    assert info["task"] == "water_nav" and info["domain"] == 0 and info["mode"] == 0


def test_dynamics_option() -> None:
    with pytest.raises(ValueError, match="dynamics"):
        make(dynamics="mujoco")
    acts = actions_from(0, 40)
    logs = []
    for dyn in BACKENDS:
        env = make(dynamics=dyn)
        env.reset(seed=0, options={"episode": GOAL_EPISODE})
        for a in acts:
            env.step(a)
        logs.append(env.episode_log().positions)
    assert logs[0].shape == logs[1].shape and not np.array_equal(logs[0], logs[1])


def test_current_option() -> None:
    """A 1 m/s current towards +x drifts a robot at rest in water east; the observation
    carries it in the body frame (current / current_scale)."""
    lay = make().obs_layout
    res = {}
    for speed, direction in ((0.0, 0.0), (1.0, 0.0), (1.0, math.pi / 2)):
        env = make("cdhssrl/WaterNav-v0", current_speed=speed, current_direction=direction)
        obs, _ = env.reset(seed=0, options={"episode": WATER_EPISODE})
        b0 = env._core.state().body
        for _ in range(40):
            obs, *_ = env.step(np.zeros(2, np.float32))
        b = env._core.state().body
        res[(speed, direction)] = (b.x - b0.x, b.y - b0.y)
        cur = obs[lay["current"]]
        cx, cy = speed * math.cos(direction), speed * math.sin(direction)
        want = np.array([math.cos(b.yaw) * cx + math.sin(b.yaw) * cy,
                         -math.sin(b.yaw) * cx + math.cos(b.yaw) * cy]) / env._params.current_scale
        np.testing.assert_allclose(cur, want, atol=1e-6)
    assert res[(0.0, 0.0)] == (0.0, 0.0)
    dx, dy = res[(1.0, 0.0)]
    assert dx > 0.3 and abs(dy) < 0.5 * dx
    dx, dy = res[(1.0, math.pi / 2)]
    assert dy > 0.3 and abs(dx) < 0.5 * dy
    for bad in (-1.0, 5.0):  # the simulator's range is [0, 3] m/s: rejected at construction
        with pytest.raises(ValueError, match="current_speed"):
            make(current_speed=bad)


def test_noise_changes_obs_not_physics() -> None:
    lay = make().obs_layout
    acts = actions_from(3, 60)

    def run(noise: float, seed: int) -> tuple[np.ndarray, EpisodeLog]:
        env = make(noise_std=noise)
        obs, _ = env.reset(seed=seed, options={"episode": GOAL_EPISODE})
        seq = [obs]
        for a in acts:
            seq.append(env.step(a)[0])
        return np.array(seq), env.episode_log()

    clean, log_clean = run(0.0, 0)
    noisy, log_noisy = run(0.1, 0)
    again, _ = run(0.1, 0)
    other, log_other = run(0.1, 1)
    assert np.array_equal(noisy, again)  # same seed: same noise
    assert not np.array_equal(noisy, other)
    for name in ("lidar", "goal", "terrain"):
        assert not np.array_equal(clean[:, lay[name]], noisy[:, lay[name]])
    for name in ("domain", "mode"):  # categorical / internal state: never noisy
        assert np.array_equal(clean[:, lay[name]], noisy[:, lay[name]])
    assert np.all(np.abs(noisy) <= 1.0)
    for log in (log_noisy, log_other):  # the physics and the rewards do not see the noise
        assert np.array_equal(log.positions, log_clean.positions)
        assert np.array_equal(log.rewards, log_clean.rewards)
    with pytest.raises(ValueError, match="noise_std"):
        make(noise_std=float("nan"))


def test_obstacle_density_option() -> None:
    fractions = []
    for density in (0.0, 0.06):
        env = make("cdhssrl/WaterNav-v0", obstacle_density=density)
        env.reset(seed=0, options={"episode": WATER_EPISODE})
        fractions.append(float(env.spec_.terrain.obstacles.mean()))
    assert fractions[1] > fractions[0] + 0.03
    with pytest.raises(ValueError, match="obstacle_density"):
        make(obstacle_density=0.9)


def test_vessels_option() -> None:
    """DynamicWater: ``vessels`` moving discs that the lidar sees; none on WaterNav."""
    counts = {}
    for n in (0, 5):
        env = make("cdhssrl/DynamicWater-v0", vessels=n)
        env.reset(seed=0, options={"episode": WATER_EPISODE})
        v0 = env._core.vessel_states().copy()
        for _ in range(10):
            env.step(np.zeros(2, np.float32))
        counts[n] = len(v0)
        if n:
            assert not np.array_equal(v0[:, :2], env._core.vessel_states()[:, :2])  # they move
    assert counts == {0: 0, 5: 5}
    env = make("cdhssrl/WaterNav-v0")
    env.reset(seed=0, options={"episode": WATER_EPISODE})
    assert len(env._core.vessel_states()) == 0


def test_agent_mode_switch_takes_reconfiguration_time() -> None:
    """A requested mode starts a reconfiguration at once (switched) and takes effect after
    reconfig_time (1.5 s = 30 control steps); the observation counts it down."""
    env = make("cdhssrl/WaterNav-v0", mode_control="agent")
    obs, info = env.reset(seed=0, options={"episode": WATER_EPISODE})
    lay = env.obs_layout
    assert info["mode"] == 0
    n = round(RobotParams().reconfig_time / SimConfig().control_dt)
    cmd = np.array([0.3, 0.0], np.float32)
    for k in range(1, n + 3):
        obs, r, term, trunc, info = env.step({"mode": 2, "command": cmd})
        assert info["switched"] == (k == 1)
        assert info["mode"] == (0 if k < n else 2)
        want = max(0.0, (n - k) / n)
        assert obs[lay["mode"]][3] == pytest.approx(want, abs=1e-6)
    # Requesting the mode in force does nothing; a numpy mode works too.
    obs, r, term, trunc, info = env.step({"mode": np.int64(2), "command": cmd})
    assert not info["switched"] and info["mode"] == 2
    assert env.episode_log().n_switches == 1


def test_auto_mode_follows_domain() -> None:
    """mode_control="auto", mode_rule 0: each step requests the mode of the domain under the
    robot (before the step), so a switch starts exactly when that differs from the mode being
    moved to; after the reconfiguration time in one domain the mode is that domain."""
    steps, info0, _ = run_follower(make(task="multi_transition", mode_rule=0), MULTI_EPISODE)
    target, prev_domain = info0["mode"], info0["domain"]
    assert target == prev_domain
    for *_, info in steps:
        assert info["switched"] == (prev_domain != target)
        target, prev_domain = prev_domain, info["domain"]
    doms = [s[5]["domain"] for s in steps]
    modes = [s[5]["mode"] for s in steps]
    n = round(RobotParams().reconfig_time / SimConfig().control_dt)
    for t in range(n + 1, len(steps)):
        if len(set(doms[t - n - 1:t])) == 1:
            assert modes[t] == doms[t - 1]
    assert sum(s[5]["switched"] for s in steps) >= 4


def test_auto_mode_follows_the_rule() -> None:
    """mode_control="auto", mode_rule 1 (default): each step requests info["rule_mode"] of
    the step before, the observation's rule_mode one-hot is that mode, and the rule differs
    from the bare domain somewhere on a multi-transition episode (it looks ahead)."""
    env = make(task="multi_transition")
    steps, info0, _ = run_follower(env, MULTI_EPISODE)
    target, prev_rule = info0["mode"], info0["rule_mode"]
    differs = 0
    for _, obs, *_, info in steps:
        assert info["switched"] == (prev_rule != target)
        assert np.array_equal(obs[env.obs_layout["rule_mode"]], np.eye(3, dtype=np.float32)[info["rule_mode"]])
        differs += info["rule_mode"] != info["domain"]
        target, prev_rule = prev_rule, info["rule_mode"]
    assert differs > 0
    assert sum(s[5]["switched"] for s in steps) >= 2  # water -> transition -> land at least


def _ground_mode(material: int, slope_deg: float, depth: float) -> int:
    """The rule's mode at the centre of a uniform plane of a material, slope and water depth
    (mode_rule 1, probes ahead on the same plane)."""
    n = 80
    res = 0.25
    x = (np.arange(n) + 0.5) * res
    z = np.tile(math.tan(math.radians(slope_deg)) * (x - x[n // 2]), (n, 1)) - depth
    terrain = Terrain(z, resolution=res, water_level=0.0, materials=np.full((n, n), material, np.uint8))
    cm = build_cost_map(terrain)
    core = _core.envs.EnvCore(terrain, cm.domain, np.zeros_like(cm.lethal), RobotParams(), SimConfig(),
                              cdhssrl.envs.EnvParams())
    c = (n // 2 + 0.5) * res
    return int(core.ground_mode(c, c))


@pytest.mark.parametrize("material, slope, depth, mode", [
    (3, 0.0, 1.0, 0),    # deep water: water mode
    (1, 0.0, 0.2, 1),    # 0.2 m over wet sand: shallows, below swim_depth 0.3 m: transition
    (3, 3.0, -1.0, 2),   # dry grass at 3 deg: land mode
    (2, 3.0, -1.0, 1),   # exposed mud at 3 deg: land climbs 4.0 deg (margin 3), transition 7.7: transition
    (1, 15.0, -1.0, 1),  # saturated wet sand at 15 deg: land climbs 13.8, transition 29.5: transition
    (0, 21.5, -1.0, 1),  # dry sand at 21.5 deg: land 23.3 minus the margin, transition 23.1: transition
    (3, 20.0, -1.0, 2),  # dry grass at 20 deg: transition climbs only 17.9 deg there: land stays
])
def test_ground_mode_picks_the_mode_that_climbs(material: int, slope: float, depth: float, mode: int) -> None:
    """The climbable slopes are docs/architecture.md's material table, atan(mu eta - f_r)."""
    assert _ground_mode(material, slope, depth) == mode


def test_mode_rule_checked() -> None:
    with pytest.raises(ValueError, match="mode_rule"):
        make(mode_rule=2)
    with pytest.raises(ValueError, match="swim_depth"):
        make(swim_depth=0.0)


def test_max_steps_truncation() -> None:
    env = make(max_steps=7)
    env.reset(seed=0, options={"episode": GOAL_EPISODE})
    for k in range(1, 8):
        obs, r, term, trunc, info = env.step(np.array([0.2, 0.0], np.float32))
        assert not term and trunc == (k == 7)
    assert info["termination"] == "time_limit" and not info["is_success"]
    log = info["episode_log"]
    assert log.termination == "time_limit" and log.steps == 7 and not log.success
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))
    for bad in (0, 2.5):
        with pytest.raises(ValueError, match="max_steps"):
            make(max_steps=bad)


@pytest.mark.parametrize("benchmark", list(POOL_SIZE))
def test_splits_disjoint_80_10_10(benchmark: str) -> None:
    ids = {s: split_ids(benchmark, s) for s in ("train", "val", "test")}
    n = POOL_SIZE[benchmark]
    assert [len(ids[s]) for s in ("train", "val", "test")] == [n * 8 // 10, n // 10, n // 10]
    assert set(ids["train"]).isdisjoint(ids["val"]) and set(ids["train"]).isdisjoint(ids["test"])
    assert set(ids["val"]).isdisjoint(ids["test"])
    assert np.array_equal(np.sort(np.concatenate(list(ids.values()))), np.arange(n))
    for s, v in ids.items():
        assert all(split_of(int(e)) == s for e in v)


@pytest.mark.parametrize("split", ["train", "val", "test"])
def test_split_option_draws_from_its_split(split: str) -> None:
    env = make("cdhssrl/LandNav-v0", split=split)
    allowed = set(split_ids("land", split).tolist())
    for seed in range(3):
        _, info = env.reset(seed=seed)
        assert info["episode"] in allowed and info["split"] == split
    with pytest.raises(ValueError, match="split"):
        make(split="holdout")


def test_episode_option() -> None:
    env = make()
    obs_a, info_a = env.reset(seed=0, options={"episode": GOAL_EPISODE})
    obs_b, info_b = make().reset(seed=99, options={"episode": GOAL_EPISODE})
    assert info_a["episode"] == info_b["episode"] == GOAL_EPISODE
    assert info_a["world"] == info_b["world"] and np.array_equal(obs_a, obs_b)
    _, info_c = env.reset(seed=0, options={"episode": GOAL_EPISODE + 1})
    assert info_c["world"] != info_a["world"]
    with pytest.raises(ValueError, match="episode"):
        env.reset(options={"episode": POOL_SIZE["crossdomain"]})
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(options={"episdoe": 3})
    with pytest.raises(ValueError, match="episode"):
        env.reset(options={"episode": 3.7})


def test_episodes_do_not_start_in_collision() -> None:
    """Regression: the task sampler allowed starts beside an obstacle (the hull overlapped
    it) and the dynamic-water vessels could start on top of the robot."""
    for env_id, episodes in (("cdhssrl/WaterNav-v0", (5, 12, 20, 30)), ("cdhssrl/DynamicWater-v0", (27, 37))):
        env = make(env_id)
        for e in episodes:
            env.reset(seed=0, options={"episode": e})
            *_, term, trunc, info = env.step(np.zeros(2, np.float32))
            assert not term and not info["collision"], (env_id, e)


def test_update_obstacles_replans_privately() -> None:
    """New obstacles on the plan: the plan goes around them; other environments on the
    same (cached) episode and later resets do not see them (regression: the shared
    cached cost map was changed in place)."""
    a, b = make(), make()
    with pytest.raises(RuntimeError, match="before reset"):
        a.update_obstacles(np.array([0]))
    a.reset(seed=0, options={"episode": GOAL_EPISODE})
    b.reset(seed=0, options={"episode": GOAL_EPISODE})
    lethal_b = b.spec_.costmap.lethal.copy()
    g = a.spec_.costmap.geometry
    px, py = a._plan_xy[len(a._plan_xy) // 2]
    ix, iy = int((px - g.x0) // g.resolution), int((py - g.y0) // g.resolution)
    block = [(iy + dy, ix + dx) for dy in range(-2, 3) for dx in range(-2, 3)]
    changed = a.update_obstacles(np.array([y * g.nx + x for y, x in block]))
    assert changed >= len(block)
    assert a.spec_.costmap.lethal[iy, ix] == 1
    cells = {(int((y - g.y0) // g.resolution), int((x - g.x0) // g.resolution)) for x, y in a._plan_xy}
    assert cells.isdisjoint(block)
    assert np.array_equal(b.spec_.costmap.lethal, lethal_b)
    assert bits_equal(rollout(a, 0, 60, options={"episode": GOAL_EPISODE}),
                      rollout(make(), 0, 60, options={"episode": GOAL_EPISODE}))


def test_replans_when_off_the_plan() -> None:
    """Straying farther than replan_distance from the plan replans from the robot's
    position (D* Lite move_start + replan); the follower then still reaches the goal."""
    env = make()
    obs, _ = env.reset(seed=0, options={"episode": GOAL_EPISODE})
    replans = []
    for k in range(1500):
        if k < 80:  # turn away, then drive straight off the plan
            a = np.array([0.0, 1.0] if k < 15 else [1.0, 0.0], np.float32)
        else:
            a = follow(obs, env.obs_layout)
        plan = env._plan_xy
        obs, r, term, trunc, info = env.step(a)
        if env._plan_xy is not plan:
            b = env._core.state().body
            replans.append(k)
            res = env.spec_.costmap.geometry.resolution
            assert math.hypot(env._plan_xy[0][0] - b.x, env._plan_xy[0][1] - b.y) <= res
            assert env._plan_xy[-1] == pytest.approx(env.spec_.goal, abs=res)
        if term or trunc:
            break
    # The first replan comes from the forced excursion; the simple follower may stray and
    # replan again later, and every plan runs from the robot to the goal.
    assert replans and 15 <= replans[0] < 80 and info["termination"] == "goal"


def test_sandisland_world() -> None:
    env = make(world="sandisland")
    obs, info = env.reset(seed=0, options={"episode": 0})
    assert info["world"].startswith("Sand Island") and env.observation_space.contains(obs)
    for _ in range(5):
        obs, *_ = env.step(follow(obs, env.obs_layout))
    assert env.observation_space.contains(obs)


# ------------------------------------------------------------------ info, terminations, episode log
def _check_step_infos(steps: list) -> None:
    dist = 0.0
    for a, obs, r, term, trunc, info in steps:
        assert CONTRACT_KEYS | EXTRA_KEYS <= set(info)
        assert info["cost"] == (1.0 if info["violation"] else 0.0)
        assert info["violation"] == (info["forbidden"] or info["collision"] or info["grounding"])
        ac = np.clip(a.astype(np.float64), -1, 1)
        assert info["energy"] == pytest.approx(float(ac @ ac), rel=1e-12)
        assert info["distance"] >= dist
        dist = info["distance"]
        assert info["transition"] in TRANSITIONS
        assert info["domain"] in (0, 1, 2) and info["mode"] in (0, 1, 2)
        assert isinstance(r, float) and math.isfinite(r)
        assert isinstance(term, bool) and isinstance(trunc, bool)
        assert ("episode_log" in info) == (term or trunc)


def _check_log(log: EpisodeLog, steps: list, info0: dict) -> None:
    log.validate()
    assert log.steps == len(steps)
    assert np.array_equal(log.rewards, [s[2] for s in steps])
    assert np.array_equal(log.costs, [s[5]["cost"] for s in steps])
    assert np.array_equal(log.modes, [s[5]["mode"] for s in steps])
    assert np.array_equal(log.domains[1:], [s[5]["domain"] for s in steps]) and log.domains[0] == info0["domain"]
    assert np.array_equal(log.switched, [s[5]["switched"] for s in steps])
    assert np.array_equal(log.actions, np.clip(np.array([s[0] for s in steps], np.float64), -1, 1))
    assert log.path_length == pytest.approx(steps[-1][5]["distance"], rel=0.05)
    assert log.episode == info0["episode"] and log.task == info0["task"]
    assert log.termination == steps[-1][5]["termination"]
    # info["pose"]: the world pose after each step (the reset info's: the start), as logged
    assert np.array_equal(log.positions[1:], [s[5]["pose"][:2] for s in steps])
    assert np.array_equal(log.positions[0], info0["pose"][:2])
    m = compute_metrics([log])
    assert m["n_episodes"] == 1 and m["SR"] == float(log.success)
    assert m["total_steps"] == len(steps)


@pytest.mark.parametrize("dynamics", BACKENDS)
def test_goal_termination_info_and_episode_log(dynamics: str, tmp_path: Path) -> None:
    env = make(dynamics=dynamics)
    steps, info0, info = run_follower(env, GOAL_EPISODE)
    _check_step_infos(steps)
    assert steps[-1][3] and not steps[-1][4]
    assert info["termination"] == "goal" and info["is_success"] and info["goal_distance"] <= 0.5
    assert steps[-1][2] > env._params.goal_bonus / 2
    assert [s[5]["transition"] for s in steps if s[5]["transition"]][:2] == ["enter_from_land", "reach_water"]
    log = info["episode_log"]
    assert isinstance(log, EpisodeLog) and log.success and env.last_episode is log
    _check_log(log, steps, info0)
    m = compute_metrics([log])
    assert m["SR"] == 1.0 and m["CR"] == 0.0 and m["CTS"] == 1.0 and m["ANT"] == len(steps)
    save_npz(tmp_path / "logs.npz", [log])
    assert load_npz(tmp_path / "logs.npz") == [log]


def test_multi_transition_events() -> None:
    steps, info0, info = run_follower(make(task="multi_transition"), MULTI_EPISODE)
    _check_step_infos(steps)
    events = [s[5]["transition"] for s in steps if s[5]["transition"]]
    assert events[:4] == ["enter_from_water", "reach_land", "enter_from_land", "reach_water"]
    _check_log(info["episode_log"], steps, info0)


def test_collision_termination() -> None:
    env = make("cdhssrl/LandNav-v0")
    env.reset(seed=0, options={"episode": BARN_EPISODE})
    steps = []
    while True:
        a = np.array([1.0, 0.0], np.float32)
        obs, r, term, trunc, info = env.step(a)
        steps.append((a, obs, r, term, trunc, info))
        if term or trunc:
            break
    _check_step_infos(steps)
    assert term and not trunc and info["collision"] and info["cost"] == 1.0
    assert info["termination"] == "collision" and not info["is_success"]
    assert r < -env._params.collision_penalty / 2
    log = info["episode_log"]
    log.validate()
    assert log.termination == "collision" and not log.success and log.collision[-1]
    assert compute_metrics([log])["CR"] == 1.0
    with pytest.raises(RuntimeError, match="finished episode"):
        env.step(a)


def test_grounding_termination() -> None:
    steps, info0, info = run_follower(make(task="water_to_land"), GROUNDING_EPISODE)
    _check_step_infos(steps)
    assert steps[-1][3] and info["grounding"] and info["termination"] == "grounding"
    assert info["cost"] == 1.0
    _check_log(info["episode_log"], steps, info0)
    assert compute_metrics([info["episode_log"]])["CR"] == 1.0


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((1, 2)), np.zeros(()), [0.1], np.array([np.nan, 0.0]),
                                 np.array([0.0, np.inf]), np.array([-np.inf, 0.0])])
def test_bad_actions_raise(bad: Any) -> None:
    env = make()
    env.reset(seed=0, options={"episode": GOAL_EPISODE})
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    env.step(np.zeros(2, np.float32))  # the episode is still usable


def test_out_of_range_actions_are_clipped() -> None:
    results = []
    for a in ((5.0, 5.0), (1.0, 1.0), (-7.0, 0.25), (-1.0, 0.25)):
        env = make()
        env.reset(seed=0, options={"episode": GOAL_EPISODE})
        results.append([env.step(np.array(a, np.float32)) for _ in range(15)])
    assert bits_equal(results[0], results[1])
    assert bits_equal(results[2], results[3])
    assert results[0][0][4]["energy"] == 2.0


def test_bad_agent_actions_raise() -> None:
    env = make(mode_control="agent")
    env.reset(seed=0, options={"episode": GOAL_EPISODE})
    cmd = np.zeros(2, np.float32)
    for bad in (cmd, {"command": cmd}, {"mode": 3, "command": cmd}, {"mode": -1, "command": cmd},
                {"mode": 1.5, "command": cmd}, {"mode": True, "command": cmd},
                {"mode": np.array([1, 2]), "command": cmd},
                {"mode": 1, "command": np.array([np.nan, 0.0])}, {"mode": 1, "command": np.zeros(3)}):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)


def test_bad_construction_and_call_order() -> None:
    with pytest.raises(ValueError, match="benchmark"):
        NavigationEnv("space")
    with pytest.raises(TypeError, match="unknown option 'lidar_beam'"):
        make(lidar_beam=8)
    with pytest.raises(ValueError, match="lidar_beams"):
        make(lidar_beams=0)
    with pytest.raises(TypeError, match="mode_control"):
        make(auto_mode=False)  # would contradict the Box action space
    with pytest.raises(ValueError, match="mode_control"):
        make(mode_control="manual")
    with pytest.raises(ValueError, match="render_mode"):
        NavigationEnv(render_mode="human")  # (gym.make would wrap it in HumanRendering)
    with pytest.raises(ValueError, match="world"):
        make("cdhssrl/WaterNav-v0", world="sandisland")
    env = make()
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(2, np.float32))
    with pytest.raises(RuntimeError, match="before reset"):
        env.episode_log()
    with pytest.raises(RuntimeError, match="before reset"):
        make(render_mode="rgb_array").render()
    # gym.make's OrderEnforcing wrapper says the same.
    with pytest.raises(gym.error.ResetNeeded):
        gym.make("cdhssrl/CrossDomain-v0", dynamics="planar").step(np.zeros(2, np.float32))


# ------------------------------------------------------------------ render
def test_render_rgb_array_changes_as_robot_moves() -> None:
    env = make(render_mode="rgb_array")
    assert make().render() is None
    obs, _ = env.reset(seed=0, options={"episode": GOAL_EPISODE})
    img0 = env.render()
    assert isinstance(img0, np.ndarray) and img0.dtype == np.uint8 and img0.ndim == 3 and img0.shape[2] == 3
    assert img0.shape[0] >= 240 and img0.shape[1] >= 240
    for _ in range(30):
        obs, *_ = env.step(follow(obs, env.obs_layout))
    img1 = env.render()
    assert img1.shape == img0.shape and not np.array_equal(img0, img1)
    assert np.array_equal(env.render(), img1)  # rendering does not advance anything


# ------------------------------------------------------------------ hand-made worlds (native core)
def _flat_water_core(obstacle_col: int | None = None, backend: str = "planar") -> Any:
    n = 40  # 20 m x 20 m at 0.5 m, 2 m deep
    obstacles = np.zeros((n, n), np.uint8)
    if obstacle_col is not None:
        obstacles[:, obstacle_col] = 1
    terrain = Terrain(np.full((n, n), -2.0), resolution=0.5, obstacles=obstacles)
    cm = build_cost_map(terrain)
    sim = SimConfig()
    sim.backend = backend
    return _core.envs.EnvCore(terrain, cm.domain, cm.lethal, RobotParams(), sim, cdhssrl.envs.EnvParams())


def test_lidar_ranges_shrink_toward_an_obstacle() -> None:
    """A wall across x = 15 m: the forward beam reads the distance to it and shrinks as
    the robot drives at it; without the wall the beam reads the full range."""
    p = cdhssrl.envs.EnvParams()
    n = p.obs_size
    fwd = p.lidar_beams // 2  # beam angles -pi + 2 pi i / beams: the middle one looks ahead
    wall, free = _flat_water_core(obstacle_col=30), _flat_water_core()
    obs_w, obs_f = np.zeros(n, np.float32), np.zeros(n, np.float32)
    for core, obs in ((wall, obs_w), (free, obs_f)):
        core.reset(8.0, 10.0, 0.0, 0, 13.0, 10.0, 0, obs)
    assert obs_f[fwd] == 1.0
    assert obs_w[fwd] == pytest.approx((15.0 - 8.0) / p.lidar_range, abs=1e-6)
    assert np.array_equal(obs_w[fwd + 8], obs_f[fwd + 8])  # the beam to the left sees no wall
    prev = obs_w[fwd]
    for _ in range(60):
        wall.step(1.0, 0.0, -1, obs_w)
        x = wall.state().body.x
        assert obs_w[fwd] == pytest.approx(min(1.0, (15.0 - x) / p.lidar_range), abs=1e-3)
        assert obs_w[fwd] <= prev
        prev = obs_w[fwd]
    assert prev < (15.0 - 8.0) / p.lidar_range - 0.05


def _yaw_change_driving_and_turning(material: int, backend: str) -> float:
    n = 60  # 15 m x 15 m of flat dry ground at 0.25 m
    terrain = Terrain(np.full((n, n), 1.0), resolution=0.25, materials=np.full((n, n), material, np.uint8))
    cm = build_cost_map(terrain)
    sim = SimConfig()
    sim.backend = backend
    core = _core.envs.EnvCore(terrain, cm.domain, cm.lethal, RobotParams(), sim, cdhssrl.envs.EnvParams())
    obs = np.zeros(core.params.obs_size, np.float32)
    core.reset(7.5, 7.5, 0.0, 2, 14.0, 7.5, 0, obs)
    yaw = 0.0
    for _ in range(40):  # 2 s of (0.6, 0.6): about 1.2 rad/s commanded
        before = core.state().body.yaw
        core.step(0.6, 0.6, -1, obs)
        yaw += math.remainder(core.state().body.yaw - before, 2 * math.pi)
    return yaw


@pytest.mark.parametrize("backend", BACKENDS)
def test_robot_turns_while_driving_on_grass(backend: str) -> None:
    assert _yaw_change_driving_and_turning(3, backend) > 1.0


# Rolling resistance loads surge when both tracks roll forward and yaw only when they
# counter-rotate (dynamics_common.hpp rolling_shares); charging both at once made a
# forward turn on sand (mu 0.55, f_r 0.12) drive dead straight.
@pytest.mark.parametrize("backend", BACKENDS)
def test_robot_turns_while_driving_on_sand(backend: str) -> None:
    assert _yaw_change_driving_and_turning(0, backend) > 1.0


# ------------------------------------------------------------------ training smoke test
def _ppo_losses(total_timesteps: int) -> list[dict]:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import KVWriter, Logger

    class Capture(KVWriter):
        def __init__(self) -> None:
            self.rows: list[dict] = []

        def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
            self.rows.append(dict(key_values))

        def close(self) -> None:
            pass

    torch.manual_seed(0)
    env = gym.make("cdhssrl/CrossDomain-v0", dynamics="planar", max_steps=300, split="val")
    model = PPO("MlpPolicy", env, n_steps=256, batch_size=64, n_epochs=2, seed=0, device="cpu", verbose=0)
    cap = Capture()
    model.set_logger(Logger(folder=None, output_formats=[cap]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # third-party deprecations only
        model.learn(total_timesteps=total_timesteps)
    for p in model.policy.parameters():
        assert torch.isfinite(p).all()
    return [r for r in cap.rows if "train/loss" in r]


def test_ppo_trains_on_crossdomain() -> None:
    rows = _ppo_losses(2048)
    assert len(rows) >= 6
    for r in rows:
        for k in ("train/loss", "train/value_loss", "train/policy_gradient_loss", "train/entropy_loss"):
            assert math.isfinite(float(r[k])), (k, r[k])


@pytest.mark.expensive
def test_ppo_trains_on_crossdomain_long() -> None:
    rows = _ppo_losses(30_000)
    assert all(math.isfinite(float(r["train/loss"])) for r in rows)
