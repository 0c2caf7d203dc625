"""Figures of a quick-preset experiment (benchmarks/quick_experiment.py output folder).

* ``learning_curve.png``: validation SR (the runner's periodic evaluations, ``eval.csv``)
  against env steps, mean and Student-t 95 % band over the seeds, per method; the
  reference controller's test SR on the experiment's test episodes as a line.
* ``learning_curve_test.png`` (``--test-curve``): test SR against env steps. Each state a
  run kept at a validation (``quick_experiment.py --keep-checkpoints``:
  ``checkpoints/step_*.pt``) runs on the first ``--curve-episodes`` test episodes
  (``cdhssrl eval``, ``--jobs`` at a time, cached in ``curve/step_<N>/``); mean and
  Student-t 95 % band over seeds at the steps every seed has; the reference controller's
  SR on the same episodes (the first ``--curve-episodes`` of its test run) as a line. The
  checkpoints are chosen by nothing: every one is drawn, so the curve is not a selection
  on the test split.
* ``selection_val<N>.json`` (``--select-episodes N``): each run's kept checkpoint with the
  best SR on the first N validation episodes and its test SR (a larger validation set than
  the run's own ``eval_episodes``; the test split chooses nothing).
* ``trajectories_<method>_<k>.png``: the first ``--panels`` test episodes of the run with
  the best validation SR, one figure per episode, drawn over the episode's own terrain
  (domain map and obstacles underneath), the path coloured by mode.

Usage::

    python benchmarks/learning_report.py runs/quick9 --out docs/results/learning
    python benchmarks/learning_report.py runs/lc --test-curve --curve-episodes 50 --jobs 2 --out docs/results/learning
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from scipy import stats


def _band(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over rows and the Student-t 95 % half-width (0 for one row)."""
    n = y.shape[0]
    mean = y.mean(0)
    half = stats.t.ppf(0.975, n - 1) * y.std(0, ddof=1) / math.sqrt(n) if n > 1 else np.zeros_like(mean)
    return mean, half


def _save_curve(fig, ax, ylabel: str, title: str, legend_loc: str, path: Path) -> Path:
    """Labels an SR-against-steps axis and writes the figure to ``path``."""
    import matplotlib.pyplot as plt

    ax.set_xlabel("environment steps")
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(loc=legend_loc, fontsize=8)
    ax.set_title(title, fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _curve(root: Path, methods: list[str], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for m in methods:
        runs = sorted((root / m).glob("seed*/eval.csv"))
        series = []
        for f in runs:
            with open(f) as fh:
                rows = list(csv.DictReader(fh))
            series.append({int(r["step"]): float(r["SR"]) for r in rows})
        if not series:
            continue
        steps = sorted(set.intersection(*(set(s) for s in series)))
        y = np.array([[s[k] for k in steps] for s in series])
        mean, half = _band(y)
        ax.plot(steps, mean, marker="o", label=f"{m} (n={y.shape[0]})")
        ax.fill_between(steps, np.clip(mean - half, 0, 1), np.clip(mean + half, 0, 1), alpha=0.2)
    ref = root / "reference" / "seed0" / "test" / "metrics.json"
    if ref.exists():
        sr = json.loads(ref.read_text())["metrics"]["SR"]
        ax.axhline(sr, color="k", ls="--", label=f"reference (test SR {sr:.2f})")
    return _save_curve(fig, ax, "validation SR", "crossdomain mixed, ode, quick: mean, 95 % band over seeds",
                       "upper left", out / "learning_curve.png")


def _eval_kept(ckpt: Path, episodes: int, split: str = "test") -> Path:
    """Metrics of one kept checkpoint on the first ``episodes`` episodes of ``split`` (cached)."""
    out = ckpt.parent.parent / "curve" / f"{ckpt.stem}.{split}{episodes}"
    metrics = out / "metrics.json"
    if not metrics.exists():
        cmd = [sys.executable, "-c", "import sys; from cdhssrl.cli import main; sys.exit(main())", "eval",
               "--checkpoint", str(ckpt), "--split", split, "--episodes", str(episodes), "--out", str(out)]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return metrics


def _select(root: Path, methods: list[str], out: Path, val_episodes: int, test_episodes: int, jobs: int) -> Path:
    """Per run, the kept checkpoint with the best SR (then mean return, as ``best.pt``) on
    the first ``val_episodes`` validation episodes, and its test SR on the first
    ``test_episodes``: checkpoint selection by a larger validation set than the run's own,
    with nothing chosen on the test split. Written to ``selection_val<N>.json``."""
    from cdhssrl.metrics import aggregate

    todo = [(c, n, sp) for m in methods for run in sorted((root / m).glob("seed*"))
            for c in sorted((run / "checkpoints").glob("step_*.pt")) for n, sp in ((val_episodes, "val"),
                                                                                (test_episodes, "test"))]
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        list(pool.map(lambda t: _eval_kept(*t), todo))
    rows = []
    for m in methods:
        per = []
        for run in sorted((root / m).glob("seed*")):
            cs = sorted((run / "checkpoints").glob("step_*.pt"))
            if not cs:
                continue
            val = {c: json.loads(_eval_kept(c, val_episodes, "val").read_text())["metrics"] for c in cs}
            best = max(cs, key=lambda c: (val[c]["SR"], val[c]["mean_return"]))
            test = json.loads(_eval_kept(best, test_episodes, "test").read_text())["metrics"]
            per.append({"run": run.name, "checkpoint": best.name, "val_SR": val[best]["SR"], "test": test})
            print(f"{m} {run.name}: {best.name} val SR {val[best]['SR']:.2f} test SR {test['SR']:.2f} "
                  f"CR {test['CR']:.2f}", flush=True)
        if per:
            agg = aggregate([p["test"] for p in per])
            rows.append({"method": m, "runs": per, "SR": agg["SR"], "CR": agg["CR"]})
            print(f"{m}: test SR {agg['SR']} CR {agg['CR']} (n={len(per)})", flush=True)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"selection_val{val_episodes}.json"
    path.write_text(json.dumps({"val_episodes": val_episodes, "test_episodes": test_episodes, "rows": rows},
                               indent=1, default=str))
    return path


def _test_curve(root: Path, methods: list[str], out: Path, episodes: int, jobs: int) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cdhssrl.episodes import load_npz

    kept = {m: {run: sorted((run / "checkpoints").glob("step_*.pt")) for run in sorted((root / m).glob("seed*"))}
            for m in methods}
    kept = {m: {run: c for run, c in runs.items() if c} for m, runs in kept.items()}
    if not any(kept.values()):
        raise SystemExit(f"--test-curve: no kept checkpoints under {root}/<method>/seed*/checkpoints "
                         "(train with quick_experiment.py --keep-checkpoints)")
    todo = [c for runs in kept.values() for cs in runs.values() for c in cs]
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        list(pool.map(lambda c: _eval_kept(c, episodes), todo))
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    rows = []
    for m, runs in kept.items():
        if not runs:
            continue
        series = []
        for run, cs in runs.items():
            s = {}
            for c in cs:
                d = json.loads(_eval_kept(c, episodes).read_text())
                s[int(c.stem.split("_")[1])] = float(d["metrics"]["SR"])
            series.append(s)
        steps = sorted(set.intersection(*(set(s) for s in series)))
        y = np.array([[s[k] for k in steps] for s in series])
        mean, half = _band(y)
        ax.plot(steps, mean, marker="o", label=f"{m} (n={y.shape[0]})")
        ax.fill_between(steps, np.clip(mean - half, 0, 1), np.clip(mean + half, 0, 1), alpha=0.2)
        rows += [{"method": m, "step": k, "n": y.shape[0], "SR_mean": float(mu), "SR_half95": float(h),
                  "SR_per_seed": [float(v) for v in y[:, i]]} for i, (k, mu, h) in enumerate(zip(steps, mean, half))]
    ref = root / "reference" / "seed0" / "test" / "episodes.npz"
    if ref.exists():
        logs = load_npz(ref)
        if len(logs) >= episodes:
            sr = float(np.mean([log.success for log in logs[:episodes]]))
            ax.axhline(sr, color="k", ls="--", label=f"reference (SR {sr:.2f})")
            rows.append({"method": "reference", "step": None, "n": 1, "SR_mean": sr})
    path = _save_curve(fig, ax, f"test SR ({episodes} episodes)",
                       "crossdomain mixed, ode, quick: test SR, mean and 95 % band over seeds", "lower right",
                       out / "learning_curve_test.png")
    (out / "learning_curve_test.json").write_text(json.dumps({"episodes": episodes, "rows": rows}, indent=1))
    return path


def _trajectories(root: Path, method: str, out: Path, panels: int) -> list[Path]:
    from cdhssrl.envs.episodes import WorldOptions, episode_spec
    from cdhssrl.episodes import load_npz
    from cdhssrl.plots import plot_trajectories

    best, best_sr = None, -1.0
    for res in sorted((root / method).glob("seed*/results.json")):
        r = json.loads(res.read_text())
        sr = (r.get("best_metrics") or {}).get("val/SR", -1.0)
        if sr is not None and sr > best_sr:
            best, best_sr = res.parent, sr
    if best is None or not (best / "test" / "episodes.npz").exists():
        return []
    logs = load_npz(best / "test" / "episodes.npz")[:panels]
    opts = WorldOptions("crossdomain", "mixed", "procedural", (120, 120), 0.5, None, 3, (0.3, 1.0), None, None)
    files = []
    for k, log in enumerate(logs):
        spec = episode_spec(opts, int(log.episode))
        cm = spec.costmap
        path = out / f"trajectories_{method}_{k}.png"
        plot_trajectories([log], domain=np.asarray(cm.domain), extent=spec.terrain.extent,
                          obstacles=np.asarray(spec.terrain.obstacles), labels=[method],
                          title=f"{method} ({best.name}), test episode {log.episode}: {log.task}, "
                                f"{'success' if log.success else log.termination}", out=path)
        files.append(path)
    return files


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", help="the quick_experiment.py --out folder")
    ap.add_argument("--methods", nargs="+", default=["cdhssrl", "a2_flat"])
    ap.add_argument("--panels", type=int, default=3)
    ap.add_argument("--out", default=None, help="default: <root>/figures")
    ap.add_argument("--test-curve", action="store_true",
                    help="also the test-SR curve over the runs' kept checkpoints (learning_curve_test.png)")
    ap.add_argument("--curve-episodes", type=int, default=50, help="test episodes per kept checkpoint (default 50)")
    ap.add_argument("--select-episodes", type=int, default=None, metavar="N",
                    help="also pick each run's kept checkpoint by SR on the first N val episodes and give its "
                         "test SR on --curve-episodes (selection_val<N>.json)")
    ap.add_argument("--jobs", type=int, default=2, help="evaluations at a time for --test-curve (default 2)")
    args = ap.parse_args()
    if args.curve_episodes < 1 or args.jobs < 1 or (args.select_episodes is not None and args.select_episodes < 1):
        ap.error("--curve-episodes, --select-episodes and --jobs must be positive")
    root = Path(args.root)
    out = Path(args.out) if args.out else root / "figures"
    print(_curve(root, args.methods, out))
    if args.test_curve:
        print(_test_curve(root, args.methods, out, args.curve_episodes, args.jobs))
    if args.select_episodes is not None:
        print(_select(root, args.methods, out, args.select_episodes, args.curve_episodes, args.jobs))
    for m in args.methods:
        for f in _trajectories(root, m, out, args.panels):
            print(f)


if __name__ == "__main__":
    main()
