"""Tests for cdhssrl.envs.navigation: the episode pool and the native lidar observation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cdhssrl import _core
from cdhssrl.envs import NavigationEnv


def test_episodes_restricts_the_ids_reset_draws() -> None:
    env = NavigationEnv("crossdomain", dynamics="planar", episodes=[3, 5])
    seen = {env.reset(seed=s)[1]["episode"] for s in range(12)}
    assert seen == {3, 5}
    # options["episode"] still selects any id.
    assert env.reset(options={"episode": 0})[1]["episode"] == 0


@pytest.mark.parametrize("episodes", [[], [[1, 2]], [1.5], ["a"], [8], [9, 0]])
def test_episodes_rejects_bad_ids(episodes: list) -> None:
    # 8 (val) and 9 (test) are not in the default train split.
    with pytest.raises(ValueError, match="episodes"):
        NavigationEnv("crossdomain", dynamics="planar", episodes=episodes)


def test_episodes_of_another_split() -> None:
    env = NavigationEnv("crossdomain", dynamics="planar", split="test", episodes=[9, 19])
    assert env.reset(seed=0)[1]["episode"] in (9, 19)


@pytest.mark.parametrize("benchmark", ["crossdomain", "dynamic_water"])
def test_lidar_observation_equals_the_reference_scan(benchmark: str) -> None:
    # The environment scans a prepared (bordered) map, eight beams at a time where the
    # CPU allows; its ranges must equal Lidar.scan on the plain mask bit for bit.
    env = NavigationEnv(benchmark, dynamics="planar")
    lidar = _core.sensors.Lidar(32, 8.0)
    rng = np.random.default_rng(0)
    for episode in (0, 1):
        env.reset(seed=episode, options={"episode": episode})
        core = env._core
        terrain = env.spec_.terrain
        mask = _core.sensors.lidar_blocking_mask(terrain)
        for _ in range(120):
            _, _, terminated, truncated, _ = env.step(rng.uniform([0.2, -0.8], [1.0, 0.8]).astype(np.float32))
            b = core.state().body
            vs = core.vessel_states()
            ref = lidar.scan(terrain, mask, b.x, b.y, b.yaw, vs[:, [0, 1, 5]] if len(vs) else None)
            np.testing.assert_array_equal(core.ranges, ref)
            if terminated or truncated:
                break


def _start_heading_error(env: NavigationEnv, info: dict) -> float:
    """The start yaw minus the heading from the start to the plan's third vertex after it."""
    x, y, yaw = info["pose"]
    plan = env.plan_xy
    first = plan[min(3, len(plan) - 1)]
    want = math.atan2(first[1] - y, first[0] - x)
    return (yaw - want + math.pi) % (2 * math.pi) - math.pi


def test_random_start_faces_the_plan_unless_given_a_heading_spread() -> None:
    straight = NavigationEnv("crossdomain", task="mixed", split="train", random_start=1.0)
    spread = NavigationEnv("crossdomain", task="mixed", split="train", random_start=1.0, random_start_yaw=math.pi)
    real = NavigationEnv("crossdomain", task="mixed", split="train", random_start_yaw=math.pi)
    errs_straight, errs_spread = [], []
    for seed in range(12):
        _, info = straight.reset(seed=seed)
        assert info["random_start"]
        errs_straight.append(abs(_start_heading_error(straight, info)))
        _, info = spread.reset(seed=seed)
        assert info["random_start"]
        errs_spread.append(abs(_start_heading_error(spread, info)))
        _, info = real.reset(seed=seed)  # no random start: the real start faces the plan
        assert not info["random_start"] and abs(_start_heading_error(real, info)) < 1e-6
    assert max(errs_straight) < 1e-6
    assert max(errs_spread) > 1.0 and np.mean(errs_spread) > 0.5  # uniform on [-pi, pi]: mean |e| pi/2
    for bad in (-0.1, 4.0, True, "pi"):
        with pytest.raises(ValueError, match="random_start_yaw"):
            NavigationEnv("crossdomain", random_start_yaw=bad)


def _plan_points_near_lethal_slopes(env: NavigationEnv, r: float = 0.75) -> int:
    """The plan's points within r (m) of a lethal-slope cell centre of the episode's map."""
    cm = env.spec_.costmap
    g = cm.geometry
    iy, ix = np.nonzero(np.asarray(cm.lethal_reasons) & 2)
    cells = np.stack([g.x0 + (ix + 0.5) * g.resolution, g.y0 + (iy + 0.5) * g.resolution], axis=1)
    plan = env.plan_xy
    d = np.min(np.hypot(plan[:, None, 0] - cells[None, :, 0], plan[:, None, 1] - cells[None, :, 1]), axis=1)
    return int((d <= r).sum())


def test_plan_costmap_keeps_the_plan_off_lethal_slopes() -> None:
    plain = NavigationEnv("crossdomain", task="mixed", split="test")
    kept = NavigationEnv("crossdomain", task="mixed", split="test",
                         plan_costmap={"slope_inflation_radius": 1.5, "inflation_radius": 1.5,
                                       "cost_scaling_factor": 3.0})
    near_plain = near_kept = 0
    for ep in (109, 129, 159, 669, 999):
        plain.reset(seed=0, options={"episode": ep})
        kept.reset(seed=0, options={"episode": ep})
        # the world, its lethal cells and domains are the episode's; only the plan's map differs
        assert np.array_equal(plain.spec_.costmap.lethal, kept.spec_.costmap.lethal)
        assert np.array_equal(plain.spec_.costmap.domain, kept.spec_.costmap.domain)
        assert kept.spec_.costmap.params.slope_inflation_radius == 1.5
        assert plain.spec_.costmap.params.slope_inflation_radius == 0.0  # the cached map is untouched
        near_plain += _plan_points_near_lethal_slopes(plain)
        near_kept += _plan_points_near_lethal_slopes(kept)
    # these test episodes' plans run along lethal bank cells for stretches (a gap in a bank
    # is still crossed next to them); the inflated map's plans spend far fewer points there
    assert near_plain >= 20 and near_kept <= 0.75 * near_plain
    for bad, match in (({"robot_radius": 0.5}, "robot_radius"), ({"slope_inflation_radius": -1.0}, "slope_inflation"),
                       ({"alpha": "x"}, "alpha"), ([("alpha", 0.1)], "mapping")):
        with pytest.raises(ValueError, match=match):
            NavigationEnv("crossdomain", plan_costmap=bad)


def test_margin_cells_are_the_free_cells_within_the_margin() -> None:
    from cdhssrl.costmap import build_cost_map
    from cdhssrl.envs.navigation import margin_cells
    from cdhssrl.world import Terrain

    obs = np.zeros((12, 12), np.uint8)
    obs[6, 6] = 1  # one obstacle; its lethal cells are its own (radius 0.33 m < 0.5 m cells)
    cm = build_cost_map(Terrain(np.ones((12, 12)), 0.5, materials=np.full((12, 12), 6), obstacles=obs))
    lethal = np.asarray(cm.lethal, bool)
    assert lethal[6, 6] and lethal.sum() == 1
    # 0.75 m at 0.5 m cells: the 8 neighbours (diagonals at 0.71 m), not the cells 2 away (1.0 m)
    got = {divmod(int(c), 12) for c in margin_cells(cm, 0.75)}
    assert got == {(6 + dy, 6 + dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)} - {(6, 6)}
    # 1.1 m adds the four cells two away on the axes (1.0 m), not (2, 1) at 1.12 m
    assert len(margin_cells(cm, 1.1)) == 12
    # within 1 m of a kept point nothing is marked: (x, y) of cell (6, 7)'s centre
    g = cm.geometry
    keep = (g.x0 + 7.5 * 0.5, g.y0 + 6.5 * 0.5)
    kept = {divmod(int(c), 12) for c in margin_cells(cm, 0.75, keep=[keep])}
    assert kept == {c for c in got if math.hypot(c[0] - 6, c[1] - 7) * 0.5 > 1.0}
    assert len(margin_cells(cm, 0.4)) == 0


def test_plan_margin_is_the_plans_only() -> None:
    """plan_margin keeps the plan a cell off lethal cells; the simulator's forbidden cells
    (and so the safety rows and events) stay the episode's own."""
    plain = NavigationEnv("crossdomain", task="mixed", split="test")
    kept = NavigationEnv("crossdomain", task="mixed", split="test", plan_margin=0.75)
    built = []  # the forbidden grid each native core is built with (the _new_core hook)
    new_core = kept._new_core
    kept._new_core = lambda spec: (built.append(np.asarray(spec.costmap.lethal, bool).copy()), new_core(spec))[1]
    closer = 0
    for ep in (39, 59, 129, 309, 669):
        plain.reset(seed=0, options={"episode": ep})
        kept.reset(seed=0, options={"episode": ep})
        world = np.asarray(plain.spec_.costmap.lethal, bool)
        plan_map = np.asarray(kept.spec_.costmap.lethal, bool)
        assert (plan_map >= world).all() and plan_map.sum() > world.sum()
        assert np.array_equal(built[-1], world)  # the simulator gets the world's lethal cells
        g = kept.spec_.costmap.geometry
        # no cell of the plan touches a lethal world cell's 8-neighbourhood, except near the
        # start and the goal
        for env, counter in ((kept, False), (plain, True)):
            xy = env.plan_xy
            ix = ((xy[:, 0] - g.x0) // g.resolution).astype(int)
            iy = ((xy[:, 1] - g.y0) // g.resolution).astype(int)
            far = (np.hypot(xy[:, 0] - env.spec_.start[0], xy[:, 1] - env.spec_.start[1]) > 1.0) & (
                np.hypot(xy[:, 0] - env.spec_.goal[0], xy[:, 1] - env.spec_.goal[1]) > 1.0)
            pad = np.pad(world, 1)
            touch = np.zeros(len(xy), bool)
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    touch |= pad[iy + 1 + dy, ix + 1 + dx]
            if counter:
                closer += int((touch & far).sum())
            else:
                assert not (touch & far).any(), ep
    assert closer > 0  # without the margin these plans do run beside lethal cells
    for bad in (-0.1, "1", True, float("nan"), 6.0):
        with pytest.raises(ValueError, match="plan_margin"):
            NavigationEnv("crossdomain", plan_margin=bad)


def test_a_replan_from_inside_the_margin_leads_out() -> None:
    """The robot in a margin cell (a lethal start for D* Lite): the margin around it is
    cleared and the replan succeeds from there; without that the old plan would stay."""
    env = NavigationEnv("crossdomain", task="mixed", split="test", plan_margin=1.5)
    env.reset(seed=0, options={"episode": 39})
    cm = env.spec_.costmap
    g = cm.geometry
    margin = env._margin.copy()
    # the margin cell nearest the plan among those 1 m or more from it (where a robot that
    # drifted off the plan would stand)
    my, mx = np.divmod(margin, g.nx)
    xy = np.stack([g.x0 + (mx + 0.5) * g.resolution, g.y0 + (my + 0.5) * g.resolution], 1)
    d_plan = np.min(np.hypot(xy[:, None, 0] - env.plan_xy[None, :, 0], xy[:, None, 1] - env.plan_xy[None, :, 1]), 1)
    k = int(np.argmin(np.where(d_plan >= 1.0, d_plan, np.inf)))
    p = (float(xy[k, 0]), float(xy[k, 1]))
    assert cm.lethal[my[k], mx[k]]
    old = env.plan_xy
    env._planner.move_start(p)
    env._set_plan(p)
    assert env.plan_xy is not old and math.hypot(env.plan_xy[0, 0] - p[0], env.plan_xy[0, 1] - p[1]) <= g.resolution
    assert not cm.lethal[my[k], mx[k]] and env._margin.size < margin.size  # cleared around the robot only
    left = np.isin(margin, env._margin)
    assert (np.hypot(xy[left, 0] - p[0], xy[left, 1] - p[1]) > 1.5).all()
