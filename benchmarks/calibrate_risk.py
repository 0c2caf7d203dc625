"""Calibration of the risk model P(collision or grounding | s, a).

Rolls out a mixture of policies (random and adversarial commands, raw, and the reference
controller) on the train split, records for every step the native contact prediction of
the executed command at the pre-step state and whether a collision or grounding follows
within the label window; fits the logistic calibration on those; then measures the
reliability (binned predicted vs observed frequency, ECE, Brier) of the analytic and the
calibrated estimate on held-out rollouts of the val split. Writes the fitted model
(JSON with its provenance), the reliability tables and a reliability figure.

Example:
    python benchmarks/calibrate_risk.py --benchmark water --episodes 60 --dynamics planar \\
        --out out/risk
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from cdhssrl.controllers import ReferenceController
from cdhssrl.envs.navigation import NavigationEnv
from cdhssrl.evaluation import episode_ids
from cdhssrl.safety import AdversarialPolicy, RandomPolicy, RiskModel, label_events, reliability


def rollouts(benchmark: str, split: str, episodes: int, dynamics: str, max_steps: int, seed: int,
             window: int) -> tuple[np.ndarray, np.ndarray]:
    ids = episode_ids(benchmark, split)
    ids = np.resize(ids, episodes)
    env = NavigationEnv(benchmark, dynamics=dynamics, split=split, max_steps=max_steps)
    model = RiskModel()
    X: list[np.ndarray] = []
    Y: list[np.ndarray] = []
    for j, ep in enumerate(ids):
        kind = j % 3
        pol: Any = (RandomPolicy(seed=seed + j), AdversarialPolicy(), ReferenceController())[kind]
        obs, _ = env.reset(seed=seed + j, options={"episode": int(ep)})
        pol.reset(env)
        preds, events = [], []
        while True:
            a = np.asarray(pol.act(obs), dtype=np.float64)
            preds.append(model.features(env, np.clip(a, -1, 1))[0])
            obs, _, term, trunc, info = env.step(a.astype(np.float32))
            events.append(bool(info["collision"] or info["grounding"]))
            if term or trunc:
                break
        X.append(np.asarray(preds))
        Y.append(label_events(np.asarray(events), window))
    return np.concatenate(X), np.concatenate(Y)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--benchmark", default="water")
    ap.add_argument("--episodes", type=int, default=60, help="episodes per split (train and val)")
    ap.add_argument("--dynamics", default="planar", choices=("ode", "planar"))
    ap.add_argument("--max-steps", type=int, default=400)
    ap.add_argument("--window", type=int, default=40, help="label window (steps): the 2 s prediction horizon")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/risk")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    Xtr, ytr = rollouts(args.benchmark, "train", args.episodes, args.dynamics, args.max_steps, args.seed, args.window)
    Xva, yva = rollouts(args.benchmark, "val", args.episodes, args.dynamics, args.max_steps, args.seed + 10_000,
                        args.window)
    analytic = RiskModel()
    fitted = RiskModel().fit(Xtr, ytr)
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        commit = ""
    cmd = "python benchmarks/calibrate_risk.py " + " ".join(argv if argv is not None else sys.argv[1:])
    fitted.to_json(out / f"risk_{args.benchmark}.json", command=cmd, commit=commit, benchmark=args.benchmark,
                   dynamics=args.dynamics, train_samples=int(len(ytr)), train_events=int(ytr.sum()))
    res = {"train": {"n": int(len(ytr)), "base_rate": float(ytr.mean())},
           "analytic": {"train": reliability(analytic.probability_from(Xtr), ytr),
                        "val": reliability(analytic.probability_from(Xva), yva)},
           "calibrated": {"train": reliability(fitted.probability_from(Xtr), ytr),
                          "val": reliability(fitted.probability_from(Xva), yva)},
           "coef": fitted.coef.tolist(), "command": cmd, "commit": commit}
    (out / f"reliability_{args.benchmark}.json").write_text(json.dumps(res, indent=2))
    print(f"samples train {len(ytr)} (events {ytr.mean():.3f}), val {len(yva)} (events {yva.mean():.3f})")
    print("| model | split | ECE | Brier |")
    print("|---|---|---|---|")
    for name in ("analytic", "calibrated"):
        for sp in ("train", "val"):
            r = res[name][sp]
            print(f"| {name} | {sp} | {r['ece']:.4f} | {r['brier']:.4f} |")
    print("held-out reliability (calibrated): predicted -> observed (count)")
    r = res["calibrated"]["val"]
    for mp, fo, c in zip(r["mean_predicted"], r["observed"], r["count"]):
        if c:
            print(f"  {mp:.3f} -> {fo:.3f} ({c})")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(4, 4))
        ax.plot([0, 1], [0, 1], "k:", lw=1)
        for name, mk in (("analytic", "s"), ("calibrated", "o")):
            r = res[name]["val"]
            mp, fo = np.asarray(r["mean_predicted"]), np.asarray(r["observed"])
            ok = np.asarray(r["count"]) > 0
            ax.plot(mp[ok], fo[ok], marker=mk, label=f"{name} (ECE {r['ece']:.3f})")
        ax.set_xlabel("predicted P(collision or grounding)")
        ax.set_ylabel("observed frequency (held-out)")
        ax.set_title(f"risk reliability: {args.benchmark}")
        ax.legend(loc="upper left", fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"reliability_{args.benchmark}.png", dpi=120)
    except ImportError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
