"""The main job (``make demo``): plan, train CD-HSSRL, evaluate, report.

1. **Plan** the default multi_transition scene with CD-GRP (D* Lite) and replan after a
   new obstacle (``plan/``; the planner's figures).
2. **Train** CD-HSSRL on the default cross-domain task (``crossdomain``, the three tasks
   mixed, ode backend) with the ``quick`` preset's settings and a budget of
   :data:`DEMO_STEPS` environment steps, so the job ends within about 10 minutes on
   2 cores (``train/``: checkpoints, progress.csv, TensorBoard events).
3. **Evaluate** on the first :data:`DEMO_EPISODES` test episodes: the checkpoint just
   trained, the shipped checkpoint of the documented quick-preset run (``data/checkpoints``,
   its command, seed and commit in the manifest beside it) and the reference controller,
   each into ``eval/<name>/`` (metrics.json, metrics.md, episodes.npz).
4. **Report** ``report.md``: the paper's metrics for the three, the training curve,
   trajectories coloured by mode and mode-over-time figures.

A budget this short cannot show what the method reaches; the shipped checkpoint shows
the quick preset's result, and docs/benchmarks.md the figures over seeds.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write_bytes, atomic_write_json
from .evaluate import PAPER_METRICS, evaluate_to, load_method
from .plan_demo import run_plan_demo

#: Environment steps of the demo's training run.
DEMO_STEPS = 20_000
#: Test episodes each method is evaluated on.
DEMO_EPISODES = 30
#: The shipped checkpoint (the quick-preset checkpoint with the best validation SR) and its manifest.
SHIPPED = Path(__file__).resolve().parent.parent / "data" / "checkpoints" / "cdhssrl_quick.pt"


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "n/a"
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def _figures(logs: list[Any], out: Path, stem: str) -> list[str]:
    from ..plots.episodes import plot_mode_timeline, plot_trajectories

    chosen = logs[:3]
    files = []
    try:
        plot_trajectories(chosen, out=out / f"{stem}_trajectories.png")
        files.append(f"{stem}_trajectories.png")
        plot_mode_timeline(chosen, out=out / f"{stem}_modes.png")
        files.append(f"{stem}_modes.png")
    except (ValueError, TypeError) as e:  # a figure must not lose the report
        print(f"figure {stem}: skipped ({e})")
    return files


def _curve(progress_csv: Path, out: Path) -> str | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not progress_csv.exists():
        return None
    rows = progress_csv.read_text().splitlines()
    if len(rows) < 2:
        return None
    head = rows[0].split(",")
    data = [r.split(",") for r in rows[1:]]
    col = {n: i for i, n in enumerate(head)}

    def series(name: str) -> np.ndarray:
        return np.array([float(r[col[name]]) if r[col[name]] not in ("", "nan") else np.nan for r in data])

    step = series("step")
    fig, ax = plt.subplots(1, 2, figsize=(8, 3))
    ax[0].plot(step, series("ep_return"))
    ax[0].set_xlabel("environment steps")
    ax[0].set_ylabel("mean training return (recent episodes)")
    if "train/switch_rate" in col:
        ax[1].plot(step, series("train/switch_rate"), label="switch rate")
    for name in ("water", "transition", "land"):
        key = f"train/usage_{name}"
        if key in col:
            ax[1].plot(step, series(key), label=f"usage {name}")
    ax[1].set_xlabel("environment steps")
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "training_curve.png", dpi=110)
    plt.close(fig)
    return "training_curve.png"


def run_demo(out_dir: str | os.PathLike[str] = "out/demo", seed: int = 0, steps: int = DEMO_STEPS,
             episodes: int = DEMO_EPISODES) -> dict[str, Any]:
    """Runs the main job and prints where its outputs are."""
    from ..training import load_config
    from ..training.runner import train

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    print("1/4 planning the default multi_transition scene (CD-GRP)")
    plan = run_plan_demo(out / "plan", seed=seed)

    print(f"2/4 training CD-HSSRL on crossdomain (mixed tasks, ode), {steps} steps, seed {seed}")
    run_dir = out / "train"
    cfg = load_config(None, method="cdhssrl", benchmark="crossdomain", task="mixed", preset="quick", seed=seed,
                      total_steps=steps, dynamics="ode", out_dir=str(run_dir), eval_every=steps, eval_episodes=4,
                      checkpoint_every=max(1, steps // 4))
    command = ["cdhssrl", "demo", "--out", str(out), "--seed", str(seed)]
    try:
        res = train(cfg, resume=True, progress=True, command=command)
    except ValueError as e:
        if "does not match this run" not in str(e):
            raise
        # a demo run of an older version (another observation layout or configuration):
        # kept aside, not resumed, not deleted
        stale = out / "train.stale"
        if stale.exists():
            shutil.rmtree(stale)
        run_dir.rename(stale)
        print(f"    {run_dir} was another version's run ({e}); moved to {stale}, starting a new run")
        res = train(cfg, resume=True, progress=True, command=command)
    ckpt = res.best_checkpoint or res.last_checkpoint
    print(f"    {res.steps} steps in {res.wall_time:.0f} s -> {ckpt}")

    print(f"3/4 evaluating on {episodes} test episodes")
    results: list[dict[str, Any]] = []
    sources: list[tuple[str, Any, Any]] = []
    m, c = load_method(ckpt)
    sources.append((f"CD-HSSRL (this run, {res.steps} steps)", m, c))
    manifest = None
    if SHIPPED.exists():
        m2, c2 = load_method(SHIPPED)
        man = SHIPPED.with_suffix(".json")
        manifest = json.loads(man.read_text()) if man.exists() else None
        sources.append(("CD-HSSRL (shipped quick-preset checkpoint)", m2, c2))
    else:
        print(f"    no shipped checkpoint at {SHIPPED}")
    # the reference in the quick preset's environment (its plan map), where the checkpoints run
    m3, c3 = load_method(None, method="reference", benchmark="crossdomain", task="mixed", dynamics="ode",
                         preset="quick")
    sources.append(("reference controller", m3, c3))
    for k, (label, meth, conf) in enumerate(sources):
        t0 = time.perf_counter()
        r = evaluate_to(out / "eval" / f"m{k}", meth, conf, split="test", episodes=episodes, seed=0, label=label)
        meth.close()
        mm = r["metrics_raw"]
        print(f"    {label}: SR {_fmt(mm['SR'])} CR {_fmt(mm['CR'])} CTS {_fmt(mm['CTS'])} "
              f"({time.perf_counter() - t0:.0f} s)")
        results.append(r)

    print("4/4 writing the report")
    figs: dict[str, list[str]] = {}
    for k, r in enumerate(results):
        figs[r["label"]] = _figures(r["logs"], out, f"m{k}")
    curve = _curve(run_dir / "progress.csv", out)
    lines = ["# CD-HSSRL demo report", "",
             f"Generated by `make demo` (`cdhssrl demo --out {out}`), seed {seed}, "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, total {time.perf_counter() - t_start:.0f} s.", "",
             "## Evaluation", "",
             f"crossdomain, test split, the first {episodes} episodes (the three tasks in turn), ode backend. "
             "Metrics as defined in `cdhssrl.metrics` (paper Eq. 23-30). Every method runs in the environment "
             "of its own configuration; the reference controller in the quick preset's (the plan map of the "
             "learned methods).", "",
             "| method | " + " | ".join(PAPER_METRICS) + " |", "|---|" + "---|" * len(PAPER_METRICS)]
    for r in results:
        mm = r["metrics_raw"]
        lines.append(f"| {r['label']} | " + " | ".join(_fmt(mm[k]) for k in PAPER_METRICS) + " |")
    lines += ["", f"This run trained for {res.steps} environment steps ({res.wall_time:.0f} s): far too few for "
              "the method to learn the task; it shows the pipeline end to end. The shipped checkpoint is the "
              "checkpoint with the best validation SR of the quick-preset experiment (benchmarks/quick_experiment.py): "
              "the best of its seeds, not a typical run; docs/benchmarks.md has the figures over seeds with 95 % "
              "intervals."]
    if manifest:
        lines += ["", "Shipped checkpoint: `" + str(SHIPPED.name) + "`, made by `" + str(manifest.get("command")) +
                  f"` (seed {manifest.get('seed')}, commit {manifest.get('commit')}); selected by "
                  + str(manifest.get("selected_by", "validation SR")) + "."]
    if plan.get("found"):
        lines += ["", "## Planning (CD-GRP)", "",
                  f"Default scene: path {plan['length_m']:.1f} m, cost {plan['cost']:.1f}, {plan['transitions']} "
                  f"domain transitions ({' -> '.join(plan['domain_sequence'])}), {plan['time_ms']:.1f} ms. "
                  f"Replan after a new obstacle: D* Lite {plan['replan']['dstar_replan_ms']:.2f} ms vs A* from scratch "
                  f"{plan['replan']['astar_from_scratch_ms']:.2f} ms. Figure: `plan/plan.png`.", ""]
    if curve:
        lines += ["## Training", "", f"![training curve]({curve})", ""]
    lines += ["## Episodes", ""]
    for label, files in figs.items():
        if files:
            lines.append(f"{label}: " + ", ".join(f"![{f}]({f})" for f in files))
            lines.append("")
    report = out / "report.md"
    atomic_write_bytes(report, ("\n".join(lines) + "\n").encode("utf-8"))
    summary = {"report": str(report), "train": res.to_dict(),
               "eval": [{"label": r["label"], "metrics": r["metrics"]} for r in results]}
    atomic_write_json(out / "demo.json", summary)
    print(f"wrote {report} (and {out / 'demo.json'}, eval/, train/, plan/)")
    return summary
