"""Planning demo (step 1 of the main job): plan across the default multi_transition scene, then replan.

It generates the default lagoon world (water, a land strip, an inland lagoon), samples a
multi_transition task (start and goal in water, the path must cross land), plans it with
D* Lite, writes ``plan.png`` and ``plan.json``, then drops a 6 x 6 m obstacle on the path
ahead of the robot and compares D* Lite's incremental replan with A* from scratch.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write_json
from .plan import World, plan_on_world


def run_plan_demo(out_dir: str | os.PathLike[str] = "out/demo/plan", seed: int = 0) -> dict[str, Any]:
    """Runs the demo and prints where its outputs are."""
    from .. import scenarios
    from ..costmap import build_cost_map
    from ..planning import DStarLite, astar

    out = Path(out_dir)
    scene, task = scenarios.default_scene(seed=seed)
    world = World(scene.terrain, scene.name, tuple(task.start), tuple(task.goal),
                  {"kind": scene.kind, "seed": seed, "task": task.task})
    print(f"scene: {scene.name}, {scene.terrain.shape[0]}x{scene.terrain.shape[1]} cells at "
          f"{scene.terrain.resolution} m; task {task.task} from {_fmt(task.start)} to {_fmt(task.goal)}")
    summary = plan_on_world(world, planner="dstar", out_dir=out)
    if not summary["found"]:
        print(f"no path: {summary['reason']}")
        return summary
    print(f"path length {summary['length_m']:.1f} m, cost {summary['cost']:.1f}, "
          f"{summary['transitions']} domain transitions ({' -> '.join(summary['domain_sequence'])}), "
          f"planning time {summary['time_ms']:.1f} ms")

    # Replanning: a new obstacle appears on the path, 40 cells ahead of the robot.
    costmap = build_cost_map(scene.terrain)
    planner = DStarLite(costmap)
    first = planner.plan(world.start, world.goal)
    k = min(len(first.cells) - 1, 20)
    robot = tuple(first.xy[k])
    ahead = first.cells[min(len(first.cells) - 1, k + 40)]
    half = max(1, int(round(3.0 / scene.terrain.resolution)))
    ny, nx = scene.terrain.shape
    iy, ix = np.meshgrid(np.arange(max(0, ahead[0] - half), min(ny, ahead[0] + half)),
                         np.arange(max(0, ahead[1] - half), min(nx, ahead[1] + half)), indexing="ij")
    cells = np.ravel_multi_index((iy.ravel(), ix.ravel()), (ny, nx))
    t0 = time.perf_counter()
    changed = costmap.set_obstacles(cells, 1)
    update_ms = (time.perf_counter() - t0) * 1e3
    planner.move_start(robot)
    planner.update(changed)
    re = planner.replan()
    ref = astar(costmap, robot, world.goal)
    replan = {
        "obstacle_cells": int(cells.size),
        "changed_cells": int(changed.size),
        "costmap_update_ms": update_ms,
        "dstar_replan_ms": re.time_ms,
        "astar_from_scratch_ms": ref.time_ms,
        "dstar_cost": re.cost if re.found else None,
        "astar_cost": ref.cost if ref.found else None,
    }
    summary["replan"] = replan
    atomic_write_json(out / "plan.json", summary)
    if re.found:
        print(f"replan after a new {2 * half}x{2 * half}-cell obstacle: D* Lite {re.time_ms:.2f} ms vs A* from "
              f"scratch {ref.time_ms:.2f} ms (costs {re.cost:.2f} / {ref.cost:.2f})")
    print(f"outputs: {out / 'plan.png'} and {out / 'plan.json'}")
    return summary


def _fmt(p: Any) -> str:
    return f"({p[0]:.1f}, {p[1]:.1f}) m"
