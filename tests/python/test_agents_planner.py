"""NavigationEnv(planner="greedy"): the myopic guidance of ablation A1."""

from __future__ import annotations

import numpy as np
import pytest

from cdhssrl.envs.navigation import NavigationEnv, greedy_path


def test_greedy_planner_is_local_and_replans():
    env = NavigationEnv("crossdomain", dynamics="planar", planner="greedy", greedy_horizon=12)
    ref = NavigationEnv("crossdomain", dynamics="planar")
    env.reset(seed=0, options={"episode": 5})
    ref.reset(seed=0, options={"episode": 5})
    res = env.spec_.costmap.geometry.resolution
    steps = np.hypot(*np.diff(env.plan_xy, axis=0).T)
    assert len(env.plan_xy) <= 13 and np.all(steps <= res * np.sqrt(2) + 1e-9)
    assert len(ref.plan_xy) > len(env.plan_xy)  # the global plan reaches the goal
    np.testing.assert_allclose(env.plan_xy[0], ref.plan_xy[0])
    first = env.plan_xy
    for _ in range(400):
        _, _, term, trunc, _ = env.step(np.array([1.0, 0.0], np.float32))
        if term or trunc or env.plan_xy is not first:
            break
    assert env.plan_xy is not first  # recomputed as the robot moves


def test_greedy_path_avoids_lethal_and_stops_at_dead_ends():
    env = NavigationEnv("crossdomain", dynamics="planar")
    env.reset(seed=0, options={"episode": 3})
    cm = env.spec_.costmap
    cells = greedy_path(cm, env.spec_.start, env.spec_.goal, 40)
    lethal = np.asarray(cm.lethal, dtype=bool)
    assert not lethal[cells[:, 0], cells[:, 1]].any()
    assert len({tuple(c) for c in cells.tolist()}) == len(cells)  # no revisits
    assert np.abs(np.diff(cells, axis=0)).max() <= 1


def test_greedy_replan_from_a_lethal_cell():
    """A robot standing in a lethal cell (drifted in) still gets a greedy plan: it starts
    at the first passable cell (ablation A1's training crashed on such replans)."""
    env = NavigationEnv("crossdomain", dynamics="planar", planner="greedy", greedy_horizon=12)
    env.reset(seed=0, options={"episode": 3})
    cm = env.spec_.costmap
    lethal = np.asarray(cm.lethal, dtype=bool)
    G = np.asarray(cm.G)
    obstacles = np.asarray(env.spec_.terrain.obstacles) != 0
    ny, nx = lethal.shape
    # a lethal cell (not an obstacle) with a passable 8-neighbour
    found = None
    for iy, ix in zip(*np.nonzero(lethal & ~obstacles)):
        if 0 < iy < ny - 1 and 0 < ix < nx - 1 and (~lethal[iy - 1:iy + 2, ix - 1:ix + 2]).any():
            found = (int(iy), int(ix))
            break
    assert found is not None and np.isfinite(G).all()
    g = cm.geometry
    xy = (g.x0 + (found[1] + 0.5) * g.resolution, g.y0 + (found[0] + 0.5) * g.resolution)
    env._set_plan(xy)  # raised "not a passable 8-connected move" before
    first = np.floor((env.plan_xy[0] - (g.x0, g.y0)) / g.resolution).astype(int)
    assert not lethal[first[1], first[0]]
    assert np.abs(first[::-1] - np.array(found)).max() <= 1


def test_planner_argument_is_checked():
    with pytest.raises(ValueError, match="planner"):
        NavigationEnv("crossdomain", planner="astar")
    with pytest.raises(ValueError, match="greedy_horizon"):
        NavigationEnv("crossdomain", planner="greedy", greedy_horizon=1)
