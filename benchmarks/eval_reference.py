#!/usr/bin/env python3
"""Evaluates the classical reference controller on the benchmarks' test episodes.

For each benchmark: ``cdhssrl.evaluation.evaluate(ReferenceController, benchmark, ...)``
over the first ``--episodes`` test episodes in id order, then
``cdhssrl.metrics.compute_metrics`` (SR, CR, SVR, SSI, CTS, EC, APL, ANT; BARN on land).
Prints a Markdown table, writes every metric, the termination counts and one summary per
episode to ``--out`` (JSON), the episode logs next to it (``<stem>_<benchmark>.npz``) and,
unless ``--no-figures``, a trajectory figure of a few episodes (successes and failures)
and their mode timeline per benchmark (``<stem>_<benchmark>_*.png``).

Examples:
    python benchmarks/eval_reference.py                       # 4 benchmarks x 100 test episodes, ode
    python benchmarks/eval_reference.py --benchmarks water --episodes 10 --dynamics planar
    python benchmarks/eval_reference.py --benchmarks land --split all   # the 50 BARN worlds
    python benchmarks/eval_reference.py --benchmarks crossdomain --world sandisland --task water_to_land
    python benchmarks/eval_reference.py --benchmarks crossdomain --task water_to_land \
        --heightmap map.png --resolution 0.916 --z-min -9 --z-max 1 --water-level 0.5   # any PNG heightmap

The land (BARN) benchmark's test split holds 5 worlds; ``--episodes`` is capped at the
split's size (the table's ``n`` says how many ran).
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from cdhssrl.controllers import ReferenceController, ReferenceParams
from cdhssrl.envs.episodes import BENCHMARKS, WorldOptions, episode_spec
from cdhssrl.envs.navigation import DEFAULT_SIZE
from cdhssrl.episodes import save_npz
from cdhssrl.evaluation import EVAL_SPLITS, episode_ids, evaluate
from cdhssrl.metrics import compute_metrics

COLUMNS = ("SR", "CR", "SVR", "SSI", "CTS", "EC", "APL", "ANT", "BARN")


def _fmt(v: float, key: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if key in ("EC", "APL"):
        return f"{v:.1f}"
    if key == "ANT":
        return f"{v:.0f}"
    return f"{v:.4f}" if key == "SSI" else (f"{v:.3f}" if key == "BARN" else f"{v:.2f}")


def _json_safe(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (np.floating, np.integer)):
        return _json_safe(v.item())
    return v


_WORLD_KW: dict = {}


def _failure_causes(bench: str, logs: list) -> list[dict]:
    """Where each failed episode ended: the terrain under the robot and its mode.

    Read from the episode's world at the final position: material, slope (deg), water
    depth (m), domain and the robot's mode, with the termination. Aggregated into
    ``failure_causes`` counts so that physics limits (e.g. stuck on 3 deg mud) show up.
    """
    from cdhssrl.materials import MATERIAL_NAMES

    out = []
    for g in logs:
        if g.success:
            continue
        spec = episode_spec(_world_options(bench), g.episode)
        t, geom = spec.terrain, spec.costmap.geometry
        x, y = g.positions[-1]
        ix = min(max(int((x - geom.x0) // geom.resolution), 0), geom.nx - 1)
        iy = min(max(int((y - geom.y0) // geom.resolution), 0), geom.ny - 1)
        out.append({"episode": g.episode, "task": g.task, "termination": g.termination,
                    "material": MATERIAL_NAMES[int(t.materials[iy, ix])],
                    "slope_deg": round(float(np.degrees(t.slope[iy, ix])), 1),
                    "depth_m": round(float(t.depth[iy, ix]), 3),
                    "domain": ("water", "transition", "land")[int(g.domains[-1])],
                    "mode": ("water", "transition", "land")[int(g.modes[-1])] if g.steps else None,
                    "goal_distance_m": round(float(np.hypot(*(g.positions[-1] - g.goal))), 2),
                    "steps": int(g.steps), "time_limit_steps": g.extra.get("time_limit_steps"),
                    "plan_length_m": None if g.optimal_length is None else round(float(g.optimal_length), 1)})
    return out


def _world_options(bench: str) -> WorldOptions:
    if _WORLD_KW.get("world", "procedural") != "procedural":
        from cdhssrl.envs import NavigationEnv

        return NavigationEnv(bench, dynamics="planar", **_WORLD_KW)._world_opts
    return WorldOptions(bench, _WORLD_KW.get("task"), "procedural", tuple(DEFAULT_SIZE[bench] or (0, 0)), 0.5, None,
                        3, (0.3, 1.0))


def _figures(bench: str, logs: list, stem: Path, n: int) -> list[str]:
    """Trajectory figures (one per picked episode, on its world) and one mode timeline."""
    from cdhssrl.plots import plot_mode_timeline, plot_trajectories
    import matplotlib.pyplot as plt

    succ = [g for g in logs if g.success]
    fail = [g for g in logs if not g.success]
    # Prefer episodes with a transition (crossdomain) for the successes.
    succ.sort(key=lambda g: -int(np.count_nonzero(np.diff(g.domains))))
    picked = succ[: max(1, n - min(len(fail), n // 2))] + fail[: n // 2]
    picked = picked[:n]
    out = []
    for g in picked:
        spec = episode_spec(_world_options(bench), g.episode)
        outcome = "success" if g.success else g.termination
        path = f"{stem}_{bench}_ep{g.episode}_trajectory.png"
        fig = plot_trajectories(g, domain=spec.costmap.domain, extent=spec.terrain.extent,
                                obstacles=spec.terrain.obstacles,
                                title=f"Reference controller: {bench}/{g.task} episode {g.episode} ({outcome})", out=path)
        plt.close(fig)
        out.append(path)
    if picked:
        path = f"{stem}_{bench}_modes.png"
        fig = plot_mode_timeline(picked, title=f"Reference controller, {bench}: mode over time", out=path)
        plt.close(fig)
        out.append(path)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--benchmarks", nargs="+", default=list(BENCHMARKS), choices=BENCHMARKS)
    ap.add_argument("--episodes", type=int, default=100, help="episodes per benchmark (capped at the split's size)")
    ap.add_argument("--split", default="test", choices=EVAL_SPLITS)
    ap.add_argument("--dynamics", default="ode", choices=("ode", "planar"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--current-speed", type=float, default=0.0, help="water current (m/s); 0 = calm water")
    ap.add_argument("--noise-std", type=float, default=0.0)
    ap.add_argument("--mode-control", default="auto", choices=("auto", "agent"))
    ap.add_argument("--mode-rule", default="domain", choices=("domain", "depth"),
                    help="the controller's own mode rule with --mode-control agent")
    ap.add_argument("--world", default="procedural",
                    help="procedural, sandisland (crossdomain), a BARN .npz / .world path (land)")
    ap.add_argument("--heightmap", metavar="PNG", default=None,
                    help="a greyscale PNG heightmap as the world (with --resolution, --z-min, --z-max, --water-level)")
    ap.add_argument("--resolution", type=float, default=None, help="--heightmap: metres per pixel")
    ap.add_argument("--z-min", type=float, default=None, help="--heightmap: elevation of pixel value 0 (m)")
    ap.add_argument("--z-max", type=float, default=None, help="--heightmap: elevation of the largest pixel value (m)")
    ap.add_argument("--water-level", type=float, default=0.0, help="--heightmap: water level (m)")
    ap.add_argument("--task", default=None, help="crossdomain task (water_to_land, land_to_water, multi_transition)")
    ap.add_argument("--time-limit", default=None, choices=("plan", "fixed"),
                    help="time-limit rule (default: the environment's: plan on real maps, fixed otherwise)")
    ap.add_argument("--out", default="out/bench/reference.json")
    ap.add_argument("--figures", type=int, default=4, help="episodes drawn per benchmark")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be at least 1")

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    stem = out.with_suffix("")
    params = ReferenceParams(mode_rule=args.mode_rule)
    env_kwargs = dict(current_speed=args.current_speed, noise_std=args.noise_std, mode_control=args.mode_control)
    if args.heightmap is not None:
        if args.world != "procedural":
            ap.error("--heightmap and --world: give one")
        if None in (args.resolution, args.z_min, args.z_max):
            ap.error("--heightmap needs --resolution, --z-min and --z-max")
        _WORLD_KW["world"] = {"heightmap": args.heightmap, "resolution": args.resolution, "z_min": args.z_min,
                              "z_max": args.z_max, "water_level": args.water_level}
    elif args.world != "procedural":
        _WORLD_KW["world"] = args.world
    if args.task is not None:
        _WORLD_KW["task"] = args.task
    if args.time_limit is not None:
        _WORLD_KW["time_limit"] = args.time_limit
    env_kwargs.update(_WORLD_KW)
    report: dict = {
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]),
        "config": {**vars(args), "controller": {k: _json_safe(v) for k, v in vars(params).items()}},
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "cpus": os.cpu_count()},
        "benchmarks": {},
    }
    rows = []
    for bench in args.benchmarks:
        n = min(args.episodes, len(episode_ids(bench, args.split, world=_WORLD_KW.get("world"))))
        t0 = time.perf_counter()
        logs = evaluate(lambda: ReferenceController(params), bench, split=args.split, episodes=n, seed=args.seed,
                        dynamics=args.dynamics, **env_kwargs)
        wall = time.perf_counter() - t0
        m = compute_metrics(logs)
        terms = collections.Counter(g.termination for g in logs)
        save_npz(f"{stem}_{bench}.npz", logs)
        figs = [] if args.no_figures else _figures(bench, logs, stem, args.figures)
        causes = _failure_causes(bench, logs)
        by_cause = collections.Counter(f"{c['termination']} on {c['material']} in {c['mode']} mode" for c in causes)
        tasks = sorted({g.task for g in logs})
        per_task = {t: {k: _json_safe(v) for k, v in compute_metrics([g for g in logs if g.task == t]).items()}
                    for t in tasks} if len(tasks) > 1 else {}
        report["benchmarks"][bench] = {
            "n": n, "wall_s": wall, "metrics": {k: _json_safe(v) for k, v in m.items()},
            "terminations": dict(terms), "per_task": per_task,
            "failure_causes": dict(by_cause.most_common()), "failures": causes, "figures": figs,
            "episodes": [{**{k: _json_safe(v) for k, v in g.summary().items() if k != "extra"},
                          "world": g.extra.get("world")} for g in logs],
        }
        rows.append((bench, n, m, terms, wall, per_task, by_cause))
        print(f"{bench}: {n} episodes in {wall:.0f} s ({wall / n:.2f} s each): {dict(terms)}", file=sys.stderr)

    print(f"\nReference controller, {args.dynamics} backend, {args.split} split, seed {args.seed}, world {args.heightmap or args.world}"
          + (f" (water level {args.water_level} m)" if args.heightmap else "") + ", "
          f"task {args.task or 'mixed'}, time limit {args.time_limit or 'default'}, "
          f"current {args.current_speed} m/s, noise {args.noise_std}, mode_control={args.mode_control}"
          + (f" (rule {args.mode_rule})" if args.mode_control == "agent" else "") + "\n")
    print("| Benchmark | n | " + " | ".join(COLUMNS) + " | goal / collision / grounding / time limit |")
    print("|---|---|" + "---|" * len(COLUMNS) + "---|")
    for bench, n, m, terms, _, per_task, _ in rows:
        cells = [_fmt(m[c], c) if not (c == "BARN" and bench != "land") else "" for c in COLUMNS]
        ends = " / ".join(str(terms.get(k, 0)) for k in ("goal", "collision", "grounding", "time_limit"))
        print(f"| {bench} | {n} | " + " | ".join(cells) + f" | {ends} |")
        for task, tm in per_task.items():
            tcells = [_fmt(float("nan") if tm[c] is None else tm[c], c) if c != "BARN" else "" for c in COLUMNS]
            print(f"| {bench}: {task} | {tm['n_episodes']} | " + " | ".join(tcells) + " | |")
    for bench, n, *_, by_cause in rows:
        if by_cause:
            print(f"\n{bench} failures by where they ended: " + "; ".join(f"{k}: {v}" for k, v in by_cause.most_common()))
    out.write_text(json.dumps(report, indent=1, allow_nan=False))
    print(f"\nwrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
