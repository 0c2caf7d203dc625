"""The ``cdhssrl`` command line: ``cdhssrl plan | demo | train | eval | render | experiment | reproduce``.

Run ``cdhssrl <command> --help`` for the options of each command.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

TASKS = ("water_to_land", "land_to_water", "multi_transition")


def _add_plan_parser(sub: Any) -> None:
    p = sub.add_parser("plan", help="plan across a generated scene, a heightmap or a BARN world",
                       description="Builds the cross-domain cost map of a world, plans a path with "
                       "D* Lite (or A*, OMPL), and writes plan.png and plan.json.")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--scene", metavar="KIND", default=None,
                     help="generate a procedural world: coast, lake, river, island or lagoon (default: lagoon)")
    src.add_argument("--heightmap", metavar="PNG", help="a greyscale PNG heightmap")
    src.add_argument("--sandisland", action="store_true", help="the real Sand Island map (VRX)")
    src.add_argument("--barn", metavar="WORLD", help="a BARN Gazebo .world file")
    src.add_argument("--barn-index", type=int, metavar="K", help="world K of the shipped BARN npz (0..49)")
    p.add_argument("--seed", type=int, default=0, help="scene and task seed (default 0)")
    p.add_argument("--size", type=int, nargs=2, metavar=("NY", "NX"), default=None, help="scene size in cells")
    p.add_argument("--resolution", type=float, default=None, help="cell size (m) for --scene / --heightmap")
    p.add_argument("--z-min", type=float, default=None, help="heightmap elevation of pixel value 0 (m)")
    p.add_argument("--z-max", type=float, default=None, help="heightmap elevation of the largest pixel value (m)")
    p.add_argument("--water-level", type=float, default=0.0, help="water level (m), default 0")
    p.add_argument("--task", choices=TASKS, default="multi_transition",
                   help="task whose start and goal are sampled when --start/--goal are not given")
    p.add_argument("--start", type=float, nargs=2, metavar=("X", "Y"), help="start (m)")
    p.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"), help="goal (m)")
    p.add_argument("--planner", choices=("dstar", "astar", "ompl"), default="dstar", help="default dstar")
    p.add_argument("--time-limit", type=float, default=2.0, help="OMPL time budget (s)")
    p.add_argument("--tolerance", type=float, default=0.05, help="waypoint cost tolerance (relative)")
    p.add_argument("--nav2", action="store_true", help="also export costmap.pgm/.yaml (ROS map_server)")
    p.add_argument("--out", default="out/plan", help="output folder (default out/plan)")


def _add_demo_parser(sub: Any) -> None:
    from .jobs.demo import DEMO_EPISODES, DEMO_STEPS

    p = sub.add_parser("demo", help="the main job: plan, train CD-HSSRL briefly, evaluate, write report.md",
                       description="Plans the default multi_transition scene, trains CD-HSSRL on the default "
                       "cross-domain task, evaluates it, the shipped quick-preset checkpoint and the reference "
                       "controller on the test split, and writes report.md.")
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    p.add_argument("--seed", type=int, default=0, help="scene and training seed (default 0)")
    p.add_argument("--steps", type=int, default=DEMO_STEPS, help=f"training steps (default {DEMO_STEPS})")
    p.add_argument("--episodes", type=int, default=DEMO_EPISODES,
                   help=f"test episodes per method (default {DEMO_EPISODES})")


def _add_train_parser(sub: Any) -> None:
    p = sub.add_parser("train", help="train a method on a benchmark (see docs/training.md)",
                       description="Trains a registered method; writes checkpoints, CSV and TensorBoard "
                       "logs to the run folder. Values not given come from --config, then the preset.")
    p.add_argument("--config", metavar="FILE", help="a YAML/JSON file of TrainConfig keys")
    p.add_argument("--benchmark", help="crossdomain | water | dynamic_water | land")
    p.add_argument("--task", help="crossdomain only: water_to_land | land_to_water | multi_transition | mixed")
    p.add_argument("--method", help="a registered method (e.g. reference)")
    p.add_argument("--preset", help="smoke | quick | paper (default quick)")
    p.add_argument("--seed", type=int, help="run seed (default 0)")
    p.add_argument("--steps", type=int, dest="total_steps", help="environment steps (default: the preset's)")
    p.add_argument("--device", help="cpu | cuda | auto (default auto)")
    p.add_argument("--dynamics", help="ode | planar (default ode)")
    p.add_argument("--eval-every", type=int, help="steps between validation evaluations")
    p.add_argument("--eval-episodes", type=int, help="validation episodes per evaluation")
    p.add_argument("--checkpoint-every", type=int, help="steps between checkpoints")
    p.add_argument("--out", dest="out_dir", help="run folder (default runs/<benchmark>/<method>/seed<seed>)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last.pt")
    p.add_argument("--keep-checkpoints", action="store_true",
                   help="also keep every validated state as checkpoints/step_<step>.pt (a test-split learning curve)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_eval_parser(sub: Any) -> None:
    p = sub.add_parser("eval", help="evaluate a checkpoint or the reference method on a benchmark split",
                       description="Runs the controller on the first --episodes episodes of a split and "
                       "writes metrics.json, metrics.md and episodes.npz.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--checkpoint", metavar="PATH", help="a last.pt / best.pt of cdhssrl train")
    src.add_argument("--method", help="a method that needs no training (e.g. reference)")
    p.add_argument("--benchmark", help="benchmark (default: the checkpoint's; crossdomain with --method)")
    p.add_argument("--task", help="crossdomain task (default: the checkpoint's)")
    p.add_argument("--dynamics", help="ode | planar (default: the checkpoint's; ode with --method)")
    p.add_argument("--preset", help="with --method: the environment options of this preset (smoke | quick | "
                   "paper; default smoke: the environment's defaults)")
    p.add_argument("--split", default="test", help="train | val | test | all (default test)")
    p.add_argument("--episodes", type=int, default=None, help="how many episodes (default: the whole split)")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed (default 0)")
    p.add_argument("--device", default="cpu", help="cpu | cuda | auto (default cpu)")
    p.add_argument("--out", default="out/eval", help="output folder (default out/eval)")


def _add_render_parser(sub: Any) -> None:
    p = sub.add_parser("render", help="draw trajectories and mode timelines of evaluated episodes",
                       description="Reads an episodes.npz of cdhssrl eval and writes trajectory_<k>.png "
                       "and modes_<k>.png for the chosen episodes.")
    p.add_argument("--episodes-file", required=True, metavar="NPZ", help="episodes.npz written by cdhssrl eval")
    p.add_argument("--episodes", type=int, nargs="+", default=None, metavar="K",
                   help="indices into the file (default: all, at most 16)")
    p.add_argument("--no-map", action="store_true", help="do not rebuild the episode's world as background")
    p.add_argument("--out", default="out/render", help="output folder (default out/render)")


def _add_experiment_parser(sub: Any) -> None:
    p = sub.add_parser("experiment", help="run the paper's tables and figures from specs (docs/experiments.md)",
                       description="Experiment specs (YAML; shipped ones by name: table1..table7, "
                       "figure5..figure10) expanded into runs, executed and reported.")
    esub = p.add_subparsers(dest="experiment_command", required=True, metavar="ACTION")
    r = esub.add_parser("run", help="train and evaluate every run of the specs (resumable)",
                        description="Expands the specs into runs (train, then evaluate on the test split under "
                        "each condition), skips finished runs, resumes interrupted ones from their last "
                        "checkpoint, retries failed ones once.")
    r.add_argument("specs", nargs="+", metavar="SPEC", help="a spec file or a shipped spec's name")
    r.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="local (worker processes, default) or ray (one Ray task per run)")
    r.add_argument("--ray-address", help="an existing Ray cluster (default: a local ray.init())")
    r.add_argument("--cpus-per-run", type=float, default=1.0, help="Ray: CPUs per run (default 1)")
    r.add_argument("--gpus-per-run", type=float, default=0.0, help="Ray: GPUs per run (default 0)")
    r.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    r.add_argument("--out", default="runs/experiments", help="runs root (default runs/experiments)")
    r.add_argument("--preset", help="smoke | quick | paper (default: each spec's)")
    r.add_argument("--retries", type=int, default=1, help="retries of a failed run (default 1)")
    r.add_argument("--threads", type=int, default=1, help="torch threads per worker (default 1)")
    r.add_argument("--code-version", help="pin the code version the runs are keyed by (default: the git "
                   "commit, +dirty.<hash> for local changes; or $CDHSSRL_CODE_VERSION)")
    r.add_argument("--dry-run", action="store_true", help="list the runs and their state; run nothing")
    q = esub.add_parser("report", help="tables (Markdown, CSV, LaTeX) and figures (PNG, PDF) of the specs",
                        description="Aggregates the finished runs of each spec over seeds (mean and Student-t "
                        "95 % interval) into <out>/<spec>.md, .csv, .tex and, for figures, .png and .pdf.")
    q.add_argument("specs", nargs="+", metavar="SPEC", help="a spec file or a shipped spec's name")
    q.add_argument("--out", required=True, help="report folder")
    q.add_argument("--runs", default="runs/experiments", help="runs root (default runs/experiments)")
    q.add_argument("--preset", help="smoke | quick | paper (default: each spec's)")
    q.add_argument("--allow-mixed", action="store_true", help="accept runs of several code versions "
                   "(the outputs then name them)")
    q.add_argument("--code-version", help="use only the runs of this code version")


def _add_reproduce_parser(sub: Any) -> None:
    p = sub.add_parser("reproduce", help="every table and figure of the paper at one preset (docs/experiments.md)",
                       description="Runs every shipped spec (table1..table7, figure5..figure10; shared runs once) "
                       "at the preset, resumably, then writes the report: tables as Markdown, CSV and LaTeX, "
                       "figures as PNG and PDF, index.md with each one's status. Exit status 0: every run done; "
                       "1: some runs failed; 3: --hours stopped the sweep with runs left (rerun to go on).")
    p.add_argument("--preset", required=True, choices=("smoke", "quick", "paper"),
                   help="smoke (a pipeline check, values are not results), quick (this 2-core machine) or paper")
    p.add_argument("--out", default=None, help="runs root (default runs/reproduce/<preset>)")
    p.add_argument("--report", default=None, help="report folder (default <out>/report)")
    p.add_argument("--specs", nargs="+", metavar="SPEC", default=None,
                   help="only these specs (default: every shipped spec)")
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="local (worker processes, default) or ray (one Ray task per run)")
    p.add_argument("--ray-address", help="an existing Ray cluster (default: a local ray.init())")
    p.add_argument("--cpus-per-run", type=float, default=1.0, help="Ray: CPUs per run (default 1)")
    p.add_argument("--gpus-per-run", type=float, default=0.0, help="Ray: GPUs per run (default 0)")
    p.add_argument("--workers", type=int, default=1, help="runs at a time (default 1)")
    p.add_argument("--retries", type=int, default=1, help="retries of a failed run (default 1)")
    p.add_argument("--threads", type=int, default=1, help="torch threads per worker (default 1)")
    p.add_argument("--hours", type=float, default=None,
                   help="start no run after this many hours (the runs in flight finish); rerun to go on")
    p.add_argument("--code-version", help="pin the code version the runs are keyed by (default: the git commit)")
    p.add_argument("--allow-mixed", action="store_true",
                   help="report runs of any code version (labelled), not only this one's")
    p.add_argument("--dry-run", action="store_true",
                   help="list the runs, how many are done and the estimated time left; run nothing")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``cdhssrl`` command."""
    parser = argparse.ArgumentParser(prog="cdhssrl", description=__doc__.splitlines()[0])
    from . import __version__

    parser.add_argument("--version", action="version", version=f"cdhssrl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_plan_parser(sub)
    _add_demo_parser(sub)
    _add_train_parser(sub)
    _add_eval_parser(sub)
    _add_render_parser(sub)
    _add_experiment_parser(sub)
    _add_reproduce_parser(sub)
    return parser


def _print_summary(s: dict[str, Any]) -> None:
    if s["found"]:
        print(f"path found: length {s['length_m']:.2f} m, cost {s['cost']:.2f}, "
              f"{s['transitions'] if s['transitions'] is not None else '-'} domain transitions, "
              f"planning time {s['time_ms']:.2f} ms ({s['planner']})")
        if s.get("domain_sequence"):
            print("domains along the path: " + " -> ".join(s["domain_sequence"]))
    else:
        print(f"no path: {s['reason']} (planning time {s['time_ms']:.2f} ms)")
    if "figure" in s:
        print(f"wrote {s['figure']} and {s['json']}")


def _cmd_plan(args: argparse.Namespace) -> int:
    from .jobs.plan import plan_on_world
    from .jobs.worlds import world_from_source

    world = world_from_source(
        scene=args.scene, heightmap=args.heightmap, sandisland=args.sandisland, barn=args.barn,
        barn_index=args.barn_index, seed=args.seed, size=args.size, resolution=args.resolution,
        z_min=args.z_min, z_max=args.z_max, water_level=args.water_level,
        task=None if (args.start and args.goal) else args.task,
    )
    summary = plan_on_world(
        world, start=tuple(args.start) if args.start else None, goal=tuple(args.goal) if args.goal else None,
        planner=args.planner, out_dir=args.out, time_limit=args.time_limit, seed=args.seed,
        tolerance=args.tolerance, nav2=args.nav2,
    )
    _print_summary(summary)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from .jobs.demo import run_demo

    if args.steps < 1:
        raise ValueError(f"--steps: expected a positive integer, got {args.steps}")
    if args.episodes < 1:
        raise ValueError(f"--episodes: expected a positive integer, got {args.episodes}")
    run_demo(out_dir=args.out, seed=args.seed, steps=args.steps, episodes=args.episodes)
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from .training import load_config, train

    keys = ("benchmark", "task", "method", "preset", "seed", "total_steps", "device", "dynamics",
            "eval_every", "eval_episodes", "checkpoint_every", "out_dir")
    cfg = load_config(args.config, **{k: getattr(args, k) for k in keys})
    result = train(cfg, resume=args.resume, progress=not args.quiet,
                   command=["cdhssrl", *(sys.argv[1:] if sys.argv else [])], keep_checkpoints=args.keep_checkpoints)
    best = result.best_metrics or {}
    print(f"trained {result.method} for {result.steps} steps"
          + (f" (resumed from {result.resumed_from})" if result.resumed_from is not None else "")
          + f"; run folder {result.run_dir}")
    if best:
        print(f"best checkpoint at step {result.best_step}: val SR {best.get('val/SR', float('nan')):.3f}, "
              f"mean return {best.get('val/mean_return', float('nan')):.3f}")
    return 0


#: The paper's metrics, in the order of its tables.
from .jobs.evaluate import PAPER_METRICS  # noqa: E402  (re-exported for callers)


def _cmd_eval(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .jobs.evaluate import evaluate_to, load_method

    method, cfg = load_method(args.checkpoint, method=args.method, device=args.device, benchmark=args.benchmark,
                              task=args.task, dynamics=args.dynamics, preset=args.preset)
    label = cfg.method if not args.checkpoint else f"{cfg.method} ({Path(args.checkpoint).name})"
    try:
        res = evaluate_to(args.out, method, cfg, split=args.split, episodes=args.episodes, seed=args.seed,
                          label=label)
    finally:
        method.close()
    out = Path(args.out)
    print(res["table"])
    print(f"wrote {out / 'metrics.json'}, {out / 'metrics.md'} and {out / 'episodes.npz'}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .episodes import load_npz
    from .plots.episodes import MAX_TIMELINES, plot_mode_timeline, plot_trajectories

    path = Path(args.episodes_file)
    if not path.is_file():
        raise FileNotFoundError(f"episodes-file: {path} does not exist")
    logs = load_npz(path)
    if not logs:
        raise ValueError(f"episodes-file: {path} holds no episodes")
    idx = list(range(min(len(logs), MAX_TIMELINES))) if args.episodes is None else list(args.episodes)
    bad = [k for k in idx if not 0 <= k < len(logs)]
    if bad:
        raise ValueError(f"episodes: indices {bad} out of range; {path} holds {len(logs)} episodes (0..{len(logs) - 1})")
    from .envs.episode_map import episode_map

    out = Path(args.out)
    written = []
    for k in idx:
        log = logs[k]
        domain, extent, obstacles = (None, None, None) if args.no_map else episode_map(log)
        if domain is not None and obstacles is not None and getattr(obstacles, "shape", None) != domain.shape:
            obstacles = None
        name = f"{log.benchmark} {log.task} episode {log.episode}"
        for kind, fn in (("trajectory", plot_trajectories), ("modes", plot_mode_timeline)):
            target = out / f"{kind}_{k}.png"
            kw = {"domain": domain, "extent": extent, "obstacles": obstacles} if kind == "trajectory" else {}
            fig = fn(log, title=name, out=target, **kw)
            plt.close(fig)
            written.append(target)
    print(f"wrote {len(written)} figures to {out}")
    return 0


def _cmd_experiment(args: argparse.Namespace) -> int:
    from .experiments import code_version, plan_runs, run_experiments, write_report
    from .experiments.executor import run_complete
    from .experiments.store import run_dir

    if args.experiment_command == "report":
        written = write_report(args.specs, runs=args.runs, out=args.out, preset=args.preset,
                               allow_mixed=args.allow_mixed, code_version=args.code_version)
        print(f"wrote {len(written)} files to {args.out}")
        return 0
    _check_executor_args(args)
    version = code_version(args.code_version)
    if args.dry_run:
        plans = plan_runs(args.specs, preset=args.preset, code_version=version)
        for p in plans:
            state = "done" if run_complete(args.out, p) else "todo"
            print(f"{state}  {run_dir(args.out, p)}  ({len(p.evals)} evaluations; {', '.join(p.specs)})")
        print(f"{len(plans)} runs, code version {version}")
        return 0
    res = run_experiments(args.specs, out=args.out, workers=args.workers, preset=args.preset, code_version=version,
                          retries=args.retries, threads=args.threads, executor=args.executor,
                          ray_address=args.ray_address, cpus_per_run=args.cpus_per_run, gpus_per_run=args.gpus_per_run,
                          command=["cdhssrl", *(sys.argv[1:] if sys.argv else [])])
    print(f"{res.total} runs: {len(res.skipped)} already done, {len(res.done)} done now, {len(res.failed)} failed, "
          f"{len(res.busy)} busy (locked by another worker)")
    for rid, err in res.failed.items():
        print(f"failed {rid}: {err}", file=sys.stderr)
    return 0 if res.ok else 1


def _check_executor_args(args: argparse.Namespace) -> None:
    if args.workers < 1:
        raise ValueError(f"--workers: expected a positive integer, got {args.workers}")
    if args.cpus_per_run <= 0 or args.gpus_per_run < 0:
        raise ValueError("--cpus-per-run must be > 0 and --gpus-per-run >= 0")
    if args.executor == "local" and (args.ray_address or args.gpus_per_run):
        raise ValueError("--ray-address and --gpus-per-run need --executor ray")


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .experiments import code_version
    from .experiments.reproduce import estimate, estimate_text, hours_to_seconds, reproduce

    _check_executor_args(args)
    stop_after = hours_to_seconds(args.hours)
    out = Path(args.out) if args.out else Path("runs") / "reproduce" / args.preset
    version = code_version(args.code_version)
    if args.dry_run:
        ests = estimate(args.preset, out=out, code_version=version, specs=args.specs)
        print(estimate_text(ests, preset=args.preset, workers=args.workers, code_version=version), end="")
        return 0
    res = reproduce(args.preset, out=out, report_dir=args.report, specs=args.specs, code_version=version,
                    workers=args.workers, executor=args.executor, ray_address=args.ray_address,
                    cpus_per_run=args.cpus_per_run, gpus_per_run=args.gpus_per_run, retries=args.retries,
                    threads=args.threads, stop_after=stop_after, allow_mixed=args.allow_mixed,
                    command=["cdhssrl", *(sys.argv[1:] if sys.argv else [])])
    sw = res.sweep
    print(f"{sw.total} runs: {len(sw.skipped)} already done, {len(sw.done)} done now, {len(sw.failed)} failed, "
          f"{len(sw.busy)} busy, {len(sw.left)} left for a later part")
    for name, st in res.status.items():
        state = "complete" if st["complete"] else f"incomplete ({st['missing_cells']} cells)"
        pend = f"; pending: {', '.join(st['pending'])}" if st["pending"] else ""
        print(f"  {name}: {state}{pend}")
    print(f"report: {res.report_dir / 'index.md'}")
    for rid, err in sw.failed.items():
        print(f"failed {rid}: {err}", file=sys.stderr)
    if sw.failed or sw.busy:
        return 1
    return 3 if sw.left else 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cdhssrl`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handlers = {"plan": _cmd_plan, "demo": _cmd_demo, "train": _cmd_train, "eval": _cmd_eval,
                "render": _cmd_render, "experiment": _cmd_experiment, "reproduce": _cmd_reproduce}
    try:
        return handlers[args.command](args)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"cdhssrl {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
