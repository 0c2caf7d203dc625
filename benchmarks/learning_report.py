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
    ax.set_xlabel("environment steps")
    ax.set_ylabel("validation SR")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("crossdomain mixed, ode, quick: mean, 95 % band over seeds", fontsize=10)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "learning_curve.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _eval_kept(ckpt: Path, episodes: int) -> Path:
    """Test metrics of one kept checkpoint on the first ``episodes`` test episodes (cached)."""
    out = ckpt.parent.parent / "curve" / f"{ckpt.stem}.test{episodes}"
    metrics = out / "metrics.json"
    if not metrics.exists():
        cmd = [sys.executable, "-c", "import sys; from cdhssrl.cli import main; sys.exit(main())", "eval",
               "--checkpoint", str(ckpt), "--split", "test", "--episodes", str(episodes), "--out", str(out)]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return metrics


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
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"test SR ({episodes} episodes)")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("crossdomain mixed, ode, quick: test SR, mean and 95 % band over seeds", fontsize=10)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "learning_curve_test.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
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
    ap.add_argument("--jobs", type=int, default=2, help="evaluations at a time for --test-curve (default 2)")
    args = ap.parse_args()
    if args.curve_episodes < 1 or args.jobs < 1:
        ap.error("--curve-episodes and --jobs must be positive")
    root = Path(args.root)
    out = Path(args.out) if args.out else root / "figures"
    print(_curve(root, args.methods, out))
    if args.test_curve:
        print(_test_curve(root, args.methods, out, args.curve_episodes, args.jobs))
    for m in args.methods:
        for f in _trajectories(root, m, out, args.panels):
            print(f)


if __name__ == "__main__":
    main()
