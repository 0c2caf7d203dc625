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


def test_planner_argument_is_checked():
    with pytest.raises(ValueError, match="planner"):
        NavigationEnv("crossdomain", planner="astar")
    with pytest.raises(ValueError, match="greedy_horizon"):
        NavigationEnv("crossdomain", planner="greedy", greedy_horizon=1)
