"""Figures of a quick-preset experiment (benchmarks/quick_experiment.py output folder).

* ``learning_curve.png``: validation SR (the runner's periodic evaluations, ``eval.csv``)
  against env steps, mean and Student-t 95 % band over the seeds, per method; the
  reference controller's test SR on the experiment's test episodes as a line.
* ``trajectories_<method>_<k>.png``: the first ``--panels`` test episodes of the run with
  the best validation SR, one figure per episode, drawn over the episode's own terrain
  (domain map and obstacles underneath), the path coloured by mode.

Usage::

    python benchmarks/learning_report.py runs/quick9 --out docs/results/learning
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

import numpy as np
from scipy import stats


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
        mean = y.mean(0)
        n = y.shape[0]
        half = stats.t.ppf(0.975, n - 1) * y.std(0, ddof=1) / math.sqrt(n) if n > 1 else np.zeros_like(mean)
        ax.plot(steps, mean, marker="o", label=f"{m} (n={n})")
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
    args = ap.parse_args()
    root = Path(args.root)
    out = Path(args.out) if args.out else root / "figures"
    print(_curve(root, args.methods, out))
    for m in args.methods:
        for f in _trajectories(root, m, out, args.panels):
            print(f)


if __name__ == "__main__":
    main()
