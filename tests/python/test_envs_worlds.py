"""Real maps and user worlds in the environments: plan-derived time limits, task rejection
on real maps, worlds from files and terrains, and the errors on bad worlds (issue #13)."""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import cdhssrl.envs  # noqa: F401  (registers the ids)
from cdhssrl.costmap import build_cost_map
from cdhssrl.datasets import barn, data_path
from cdhssrl.envs import NavigationEnv
from cdhssrl.envs.worlds import MAX_DETOUR, Heightmap, PlanTimeLimit, nominal_time
from cdhssrl.evaluation import episode_ids
from cdhssrl.planning import astar
from cdhssrl.scenarios import sample_task
from cdhssrl.world import LAND, TRANSITION, WATER, Terrain

DT = 0.05  # control step (20 Hz)


def _png(path: Path, z: np.ndarray, z_min: float, z_max: float) -> dict:
    """Writes elevations (grid order, row 0 south) as an 8-bit heightmap; returns world=."""
    v = np.rint((z - z_min) / (z_max - z_min) * 255).clip(0, 255).astype(np.uint8)
    Image.fromarray(v[::-1]).save(path)  # image row 0 is the north edge
    return {"heightmap": str(path), "resolution": 0.5, "z_min": z_min, "z_max": z_max, "water_level": 0.0}


def _beach(n: int = 80) -> np.ndarray:
    """A gentle beach: -2 m in the west rising to +1 m in the east (about 4 deg)."""
    return np.tile(np.linspace(-2.0, 1.0, n), (n, 1))


@pytest.fixture(scope="module")
def beach_png(tmp_path_factory) -> dict:
    return _png(tmp_path_factory.mktemp("hm") / "beach.png", _beach(), -2.0, 1.0)


# --------------------------------------------------------------------------- time limits


def test_nominal_time_counts_each_domain_at_its_speed_and_the_reconfigurations() -> None:
    # Five cells 1 m apart: water, water, transition, land, land.
    dom = np.array([[WATER, WATER, TRANSITION, LAND, LAND]])
    cm = SimpleNamespace(geometry=SimpleNamespace(resolution=1.0), domain=dom)
    cells = np.array([[0, i] for i in range(5)])
    # 1.5 m swimming at 0.459 m/s, 1 m in the transition zone at 1.0, 1.5 m on land at 1.5,
    # and two domain changes at 1.5 s each.
    expected = 1.5 / 0.459 + 1.0 + 1.0 + 2 * 1.5
    assert nominal_time(cm, cells) == pytest.approx(expected)
    # Diagonal moves count sqrt(2) cells.
    cm_w = SimpleNamespace(geometry=SimpleNamespace(resolution=0.5), domain=np.zeros((3, 3), int))
    assert nominal_time(cm_w, np.array([[0, 0], [1, 1], [2, 2]])) == pytest.approx(2 * math.sqrt(2) * 0.5 / 0.459)


def test_plan_time_limit_factor_floor_ceiling() -> None:
    rule = PlanTimeLimit()  # factor 3, floor 30 s, ceiling 600 s
    assert rule.steps(50.0, DT) == 3000  # 150 s
    assert rule.steps(2.0, DT) == 600  # floor: 30 s
    assert rule.steps(1000.0, DT) == 12000  # ceiling: 600 s
    assert PlanTimeLimit(factor=2.0, floor=1.0, ceiling=10.0).steps(4.0, DT) == 160
    for bad in (dict(factor=0.0), dict(floor=-1.0), dict(ceiling=math.inf), dict(floor=50.0, ceiling=40.0)):
        with pytest.raises(ValueError, match="time_limit"):
            PlanTimeLimit(**bad)


def test_sandisland_gets_a_plan_derived_limit_and_the_fixed_one_stays_selectable() -> None:
    env = NavigationEnv("crossdomain", world="sandisland", task="water_to_land", split="test", dynamics="planar")
    _, info = env.reset(options={"episode": 9})
    nominal = env.spec_.nominal_time
    assert nominal is not None and nominal > env.spec_.optimal_length / 1.5  # no domain is faster than land
    want = math.ceil(min(max(3.0 * nominal, 30.0), 600.0) / DT - 1e-9)
    assert info["time_limit_steps"] == want and info["nominal_time"] == pytest.approx(nominal)
    assert env._core.params.max_steps == want  # the native core truncates there
    fixed = NavigationEnv("crossdomain", world="sandisland", task="water_to_land", split="test",
                          dynamics="planar", time_limit="fixed")
    assert fixed.reset(options={"episode": 9})[1]["time_limit_steps"] == 6000
    n = NavigationEnv("crossdomain", world="sandisland", task="water_to_land", dynamics="planar", max_steps=123)
    assert n.reset(options={"episode": 0})[1]["time_limit_steps"] == 123
    with pytest.raises(ValueError, match="max_steps"):
        NavigationEnv("crossdomain", world="sandisland", dynamics="planar", max_steps=100, time_limit="plan")
    with pytest.raises(ValueError, match="time_limit"):
        NavigationEnv("crossdomain", dynamics="planar", time_limit="soon")


def test_procedural_default_stays_fixed_and_plan_is_an_option() -> None:
    env = NavigationEnv("crossdomain", dynamics="planar")
    _, info = env.reset(options={"episode": 0})
    assert info["time_limit_steps"] == 6000
    plan = NavigationEnv("crossdomain", dynamics="planar", time_limit="plan")
    _, info = plan.reset(options={"episode": 0})
    assert info["time_limit_steps"] == math.ceil(min(max(3 * info["nominal_time"], 30.0), 600.0) / DT - 1e-9)
    land = NavigationEnv("land", dynamics="planar")
    assert land.reset(options={"episode": 0})[1]["time_limit_steps"] == 600


def test_plan_limit_truncates_the_episode_and_is_logged(beach_png: dict) -> None:
    rule = PlanTimeLimit(factor=1.0, floor=1.0, ceiling=1.0)  # 1 s = 20 steps whatever the plan
    env = NavigationEnv("crossdomain", world=beach_png, task="water_to_land", dynamics="planar", time_limit=rule)
    env.reset(options={"episode": 0})
    steps, truncated, info = 0, False, {}
    while not truncated:
        _, _, terminated, truncated, info = env.step(np.zeros(2))
        steps += 1
        assert not terminated
    assert steps == 20 and info["termination"] == "time_limit"
    log = info["episode_log"]
    assert log.extra["time_limit_steps"] == 20 and log.extra["time_limit"] == "plan"
    assert log.extra["nominal_time"] == pytest.approx(env.spec_.nominal_time)


# --------------------------------------------------------------------------- task sampling


def test_sample_task_rejects_detours_and_long_plans() -> None:
    # Two small water basins (8 m squares, so any start and goal 12 m apart lie in different
    # basins) joined only by a canal running 15 m north and back: every plan detours.
    free = np.zeros((60, 60), bool)
    free[4:20, 4:20] = free[4:20, 40:56] = True  # basins A and B
    free[20:55, 10:15] = free[50:55, 10:51] = free[20:55, 46:51] = True  # the canal
    t = Terrain(np.full((60, 60), -2.0), 0.5, obstacles=(~free).astype(np.uint8))
    kw = dict(min_distance=12.0, margin=1.0, max_tries=50, clearance=1.5)  # starts and goals off the canal
    task = sample_task(t, "water_nav", seed=1, **kw)
    assert task.length > 1.5 * math.dist(task.start, task.goal)
    with pytest.raises(ValueError, match=r"plan over 1.5 x the straight distance: 50"):
        sample_task(t, "water_nav", seed=1, **kw, max_detour=1.5)
    with pytest.raises(ValueError, match=r"plan longer than 40 m: 50"):
        sample_task(t, "water_nav", seed=1, **kw, max_detour=10.0, max_length=40.0)
    # A plain basin admits tasks under the same rule, and each one keeps it.
    open_water = Terrain(np.full((60, 60), -2.0), 0.5)
    for seed in range(5):
        ok = sample_task(open_water, "water_nav", seed=seed, **kw, max_detour=1.1, max_length=20.0)
        assert ok.length <= 1.1 * math.dist(ok.start, ok.goal) + 1e-9 and ok.length <= 20.0
        assert astar(build_cost_map(open_water), ok.start, ok.goal).length == pytest.approx(ok.length)
    for bad in (dict(max_detour=0.9), dict(max_detour=-1.0), dict(max_length=0.0)):
        with pytest.raises(ValueError, match="max_detour|max_length"):
            sample_task(t, "water_nav", seed=1, **kw, **bad)


@pytest.mark.parametrize("task", ["water_to_land", "land_to_water"])
def test_sandisland_tasks_fit_the_detour_rule(task: str) -> None:
    env = NavigationEnv("crossdomain", world="sandisland", task=task, split="test", dynamics="planar")
    for ep in env._ids[:6]:
        env.reset(options={"episode": int(ep)})
        s = env.spec_
        plan = astar(s.costmap, s.start, s.goal)  # re-planned here, independently of the spec
        straight = math.dist(s.start, s.goal)
        assert plan.found and 25.0 - 1e-9 <= straight <= 60.0 + 1e-9
        assert plan.length <= MAX_DETOUR * straight + 1e-6 and plan.length <= MAX_DETOUR * 60.0 + 1e-6
        assert s.meta["domains"][0] == ("water" if task == "water_to_land" else "land")


def test_a_map_that_admits_no_task_says_so(tmp_path: Path) -> None:
    # Deep water round a plateau whose edge is a 3 m cliff: land and water, but no landing.
    z = np.full((80, 80), -2.0)
    z[25:55, 25:55] = 1.0
    world = _png(tmp_path / "cliff.png", z, -2.0, 1.0)
    env = NavigationEnv("crossdomain", world=world, task="water_to_land", dynamics="planar")
    with pytest.raises(ValueError, match=r"cliff\.png admits no water_to_land task.*unreachable"):
        env.reset(options={"episode": 0})


# --------------------------------------------------------------------------- user worlds


def test_png_heightmap_world(beach_png: dict) -> None:
    env = gym.make("cdhssrl/CrossDomain-v0", world=beach_png, task="water_to_land", dynamics="planar")
    _, info = env.reset(seed=0)
    s = env.unwrapped.spec_
    assert s.terrain.shape == (80, 80) and s.terrain.resolution == 0.5
    # Elevation from the PNG: west column -2 m, east column +1 m (8-bit rounding).
    assert s.terrain.elevation[:, 0] == pytest.approx(-2.0) and s.terrain.elevation[:, -1] == pytest.approx(1.0)
    assert s.costmap.domain[s.terrain.world_to_cell(*s.start)] == WATER
    assert s.costmap.domain[s.terrain.world_to_cell(*s.goal)] == LAND
    assert info["time_limit_steps"] > 0 and info["task"] == "water_to_land"
    obs, *_ = env.step(np.zeros(2))
    assert obs.shape == env.observation_space.shape
    # The dataclass form and the dict form are the same world.
    hm = Heightmap(beach_png["heightmap"], 0.5, -2.0, 1.0, 0.0)
    e2 = NavigationEnv("crossdomain", world=hm, task="water_to_land", dynamics="planar")
    e2.reset(options={"episode": info["episode"]})
    assert e2.spec_.start == s.start and e2.spec_.goal == s.goal


def test_terrain_world_for_every_benchmark_kind() -> None:
    z = _beach()
    t = Terrain(z, 0.5)
    for bench, task, first in (("crossdomain", "land_to_water", LAND), ("water", None, WATER),
                               ("land", None, LAND)):
        env = NavigationEnv(bench, world=t, task=task, dynamics="planar")
        _, info = env.reset(options={"episode": 0})
        s = env.spec_
        assert s.terrain is t
        assert s.costmap.domain[t.world_to_cell(*s.start)] == first
        want = {"crossdomain": "land_to_water", "water": "water_nav", "land": "land_nav"}[bench]
        assert info["task"] == want


def test_barn_npz_and_world_file_worlds(tmp_path: Path) -> None:
    npz = tmp_path / "barn_copy.npz"
    shutil.copy(data_path("barn", "barn_dev50.npz"), npz)
    assert len(episode_ids("land", "test", world=str(npz))) == 5
    env = gym.make("cdhssrl/LandNav-v0", world=str(npz), split="test", dynamics="planar")
    _, info = env.reset(options={"episode": 9})
    s = env.unwrapped.spec_
    rec = list(barn.load_npz(npz).values())[9]
    assert s.meta["barn_world"] == rec.world_index
    assert (s.terrain.obstacles[34:64, :] == rec.grid.T).all()
    assert s.start == barn.START and s.goal == barn.GOAL
    assert info["time_limit_steps"] == math.ceil(min(max(3 * s.nominal_time, 30), 600) / DT - 1e-9)
    wf = tmp_path / "world_150.world"
    shutil.copy(barn.world_file(150), wf)
    shutil.copy(data_path("barn", "worlds", "path_150.npy"), tmp_path / "path_150.npy")
    e2 = NavigationEnv("land", world=str(wf), dynamics="planar", split="test")
    assert list(e2._ids) == [0]  # one world: id 0 in every split
    e2.reset(seed=0)
    assert e2.spec_.meta["barn_world"] == 150
    assert (e2.spec_.terrain.obstacles[34:64, :] == barn.load_world(barn.world_file(150)).grid.T).all()


# --------------------------------------------------------------------------- bad input


def test_unreadable_heightmap_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    with pytest.raises(ValueError, match="broken.png"):
        NavigationEnv("crossdomain", world={"heightmap": str(bad), "resolution": 0.5, "z_min": -1, "z_max": 1})
    with pytest.raises(FileNotFoundError, match="missing.png"):
        NavigationEnv("crossdomain", world={"heightmap": str(tmp_path / "missing.png"), "resolution": 0.5,
                                            "z_min": -1, "z_max": 1})
    with pytest.raises(ValueError, match="resolution, z range and water level"):
        NavigationEnv("crossdomain", world=str(bad))
    with pytest.raises(ValueError, match="missing"):
        NavigationEnv("crossdomain", world={"heightmap": str(bad), "resolution": 0.5})
    with pytest.raises(ValueError, match="world"):
        NavigationEnv("crossdomain", world="atlantis")


def test_world_without_water_or_land_for_a_cross_domain_task(tmp_path: Path) -> None:
    dry = _png(tmp_path / "dry.png", np.tile(np.linspace(0.5, 2.0, 40), (40, 1)), 0.0, 2.0)
    with pytest.raises(ValueError, match=r"dry\.png has no non-lethal water cell"):
        NavigationEnv("crossdomain", world=dry)
    sea = _png(tmp_path / "sea.png", np.full((40, 40), -3.0) + np.linspace(0, 0.5, 40), -3.0, 0.0)
    with pytest.raises(ValueError, match=r"sea\.png has no non-lethal land cell"):
        NavigationEnv("crossdomain", world=sea)
    # A water world is fine for the water benchmark, not for the land one.
    NavigationEnv("water", world=sea, dynamics="planar")
    with pytest.raises(ValueError, match="no non-lethal land"):
        NavigationEnv("land", world=Terrain(np.full((30, 30), -3.0), 0.5))


def test_barn_file_without_cylinders(tmp_path: Path) -> None:
    wf = tmp_path / "world_7.world"
    wf.write_text("<sdf version='1.6'><world name='default'><model name='box'><link name='l'><collision name='c'>"
                  "<geometry><box><size>1 1 1</size></box></geometry></collision></link></model></world></sdf>")
    with pytest.raises(ValueError, match=r"world_7\.world: no cylinder"):
        NavigationEnv("land", world=str(wf))
    npz = tmp_path / "empty.npz"
    z = np.load(data_path("barn", "barn_dev50.npz"))
    grid = z["grid"].copy()
    grid[3] = 0
    np.savez(npz, world_index=z["world_index"], grid=grid, cspace=z["cspace"], path_concat=z["path_concat"],
             path_offsets=z["path_offsets"])
    with pytest.raises(ValueError, match=rf"empty\.npz: BARN world {int(z['world_index'][3])} has no cylinders"):
        NavigationEnv("land", world=str(npz))
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match=r"junk\.npz"):
        NavigationEnv("land", world=str(tmp_path / "junk.npz"))
    with pytest.raises(ValueError, match="land benchmark"):
        NavigationEnv("water", world=str(npz))


def test_vector_env_truncates_at_each_members_plan_limit() -> None:
    from cdhssrl.envs import make_vec

    rule = PlanTimeLimit(factor=1.0, floor=1.0, ceiling=1.0)  # 20 steps
    venv = make_vec("cdhssrl/CrossDomain-v0", 2, dynamics="planar", time_limit=rule)
    venv.reset(seed=0)
    for step in range(1, 21):
        _, _, terminated, truncated, _ = venv.step(np.zeros((2, 2), np.float32))
        assert not terminated.any()
        assert truncated.all() == (step == 20)
    venv.close()


def test_mixed_tasks_skip_the_kinds_a_map_does_not_admit(beach_png: dict) -> None:
    # One straight beach: water_to_land and land_to_water, but no plan that crosses land
    # and comes back to the water within the detour rule.
    env = NavigationEnv("crossdomain", world=beach_png, dynamics="planar")
    tasks = [env.reset(options={"episode": ep})[1]["task"] for ep in range(6)]
    assert tasks == ["water_to_land", "land_to_water", "water_to_land"] * 2
    with pytest.raises(ValueError, match="admits no multi_transition task"):
        NavigationEnv("crossdomain", world=beach_png, task="multi_transition", dynamics="planar").reset(seed=0)


def test_evaluate_runs_on_a_user_world(tmp_path: Path) -> None:
    from cdhssrl.controllers import ReferenceController
    from cdhssrl.evaluation import evaluate

    wf = tmp_path / "world_294.world"
    shutil.copy(barn.world_file(294), wf)
    logs = evaluate(ReferenceController, "land", world=str(wf), episodes=1, dynamics="planar")
    assert len(logs) == 1 and logs[0].episode == 0
    assert logs[0].extra["time_limit"] == "plan" and logs[0].steps <= logs[0].extra["time_limit_steps"]
    with pytest.raises(ValueError, match="has 1 episodes, asked for 2"):
        evaluate(ReferenceController, "land", world=str(wf), episodes=2, dynamics="planar")
