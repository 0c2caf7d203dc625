"""The quick-preset experiment: CD-HSSRL, the A2 flat ablation and the reference
controller on CrossDomain-v0 (the three tasks mixed, ode backend), 5 seeds.

For each method and seed: ``cdhssrl train --preset quick`` (the preset's environment
steps), then ``cdhssrl eval`` of its best validation checkpoint on the first ``--episodes``
test episodes. The reference controller needs no training: it is evaluated once on the
same episodes, in the quick preset's environment (``cdhssrl eval --preset quick``; it is
deterministic, its seed only matters with perception noise).
Runs go through ``--jobs`` worker processes (one core each). A run that already has test
metrics under ``--out`` is not redone, and an interrupted training resumes from its last
checkpoint (``train --resume``), so the same command continues a stopped sweep. The table aggregates the
per-seed metrics: mean and Student-t 95 % interval over seeds
(:func:`cdhssrl.metrics.aggregate`), plus wall time and training throughput per run.

Example:
    python benchmarks/quick_experiment.py --seeds 0 1 2 3 4 --jobs 2 --out runs/quick
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

METRICS = ("SR", "CR", "SVR", "SSI", "CTS", "EC", "APL")


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from cdhssrl.cli import main; sys.exit(main())", *args]


def run_one(method: str, seed: int, out: Path, episodes: int, steps: int | None,
            config: str | None = None, keep_checkpoints: bool = False) -> dict[str, Any]:
    run = out / method / f"seed{seed}"
    done = _finished(out, [(method, seed)])
    if done:  # evaluated in an earlier invocation: the sweep resumes where it stopped
        return done[0]
    log = out / "logs" / f"{method}-seed{seed}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    with open(log, "a") as fh:
        if method != "reference":
            cmd = _cli("train", "--benchmark", "crossdomain", "--task", "mixed", "--method", method, "--preset",
                       "quick", "--seed", str(seed), "--dynamics", "ode", "--out", str(run), "--quiet", "--resume")
            if steps is not None:
                cmd += ["--steps", str(steps)]
            if config is not None:
                cmd += ["--config", config]
            if keep_checkpoints:
                cmd += ["--keep-checkpoints"]
            subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, check=True)
            t_train = time.time() - t0
            res = json.loads((run / "results.json").read_text())
            ckpt = res.get("best_checkpoint") or res["last_checkpoint"]
            ev = _cli("eval", "--checkpoint", str(ckpt), "--split", "test", "--episodes", str(episodes),
                      "--out", str(run / "test"))
        else:
            t_train, res = 0.0, {}
            # in the quick preset's environment (its plan map), where the learned methods run
            ev = _cli("eval", "--method", "reference", "--benchmark", "crossdomain", "--task", "mixed",
                      "--dynamics", "ode", "--preset", "quick", "--split", "test", "--episodes", str(episodes),
                      "--seed", str(seed), "--out", str(run / "test"))
        subprocess.run(ev, stdout=fh, stderr=subprocess.STDOUT, check=True)
    m = json.loads((run / "test" / "metrics.json").read_text())["metrics"]
    return {"method": method, "seed": seed, "metrics": m, "train_s": t_train, "total_s": time.time() - t0,
            "steps": res.get("steps"), "best_step": res.get("best_step")}


def _finished(out: Path, todo: list[tuple[str, int]]) -> list[dict[str, Any]]:
    """The runs of ``todo`` that have test metrics under ``out`` (wall times from the train
    command's results.json; reference runs have none)."""
    rows = []
    for method, seed in todo:
        run = out / method / f"seed{seed}"
        mf = run / "test" / "metrics.json"
        if not mf.exists():
            continue
        res = json.loads((run / "results.json").read_text()) if (run / "results.json").exists() else {}
        rows.append({"method": method, "seed": seed, "metrics": json.loads(mf.read_text())["metrics"],
                     "train_s": float(res.get("wall_time", 0.0)), "total_s": float("nan"),
                     "steps": res.get("steps"), "best_step": res.get("best_step")})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=["cdhssrl", "a2_flat"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--steps", type=int, default=None, help="override the preset's steps")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--config", default=None,
                    help="a YAML file of TrainConfig keys over the quick preset (e.g. agent: {...})")
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("--keep-checkpoints", action="store_true",
                    help="keep every validated state (checkpoints/step_*.pt) for learning_report.py --test-curve")
    ap.add_argument("--out", default="runs/quick")
    ap.add_argument("--report-only", action="store_true",
                    help="train and evaluate nothing: aggregate the finished runs found under --out")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # the reference is deterministic: one run (seeds[0]), whether named in --methods or added
    todo = [(m, s) for s in args.seeds for m in args.methods if m != "reference"]
    if not args.no_reference or "reference" in args.methods:
        todo.append(("reference", args.seeds[0]))
    results: list[dict[str, Any]] = []
    if args.report_only:
        results = _finished(out, todo)
        todo = []
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        futs = [pool.submit(run_one, m, s, out, args.episodes, args.steps, args.config,
                            args.keep_checkpoints) for m, s in todo]
        for f in futs:
            try:
                r = f.result()
            except subprocess.CalledProcessError as e:
                print(f"run failed: {e}", file=sys.stderr)
                continue
            results.append(r)
            print(f"{r['method']} seed {r['seed']}: SR {r['metrics'].get('SR')} CR {r['metrics'].get('CR')} "
                  f"CTS {r['metrics'].get('CTS')} (train {r['train_s']:.0f} s, total {r['total_s']:.0f} s)", flush=True)
    from cdhssrl.metrics import aggregate, format_cell

    (out / "results.json").write_text(json.dumps(results, indent=2))
    print()
    print("| method | seeds | " + " | ".join(METRICS) + " | train min/run | env steps/s |")
    print("|---|---|" + "---|" * len(METRICS) + "---|---|")
    for m in dict.fromkeys([*args.methods, "reference"]):
        rs = [r for r in results if r["method"] == m]
        if not rs:
            continue
        agg = aggregate([{k: (float("nan") if r["metrics"].get(k) is None else r["metrics"][k]) for k in METRICS}
                         for r in rs])
        cells = [format_cell(agg[k]) for k in METRICS]
        tmin = sum(r["train_s"] for r in rs) / len(rs) / 60.0
        # training throughput: environment steps over the train command's wall time (updates,
        # validation and checkpoints included)
        sps = [r["steps"] / r["train_s"] for r in rs if r.get("steps") and r["train_s"] > 0]
        sps_cell = f"{statistics.median(sps):.0f} (median)" if sps else "-"
        print(f"| {m} | {len(rs)} | " + " | ".join(cells) + f" | {tmin:.1f} | {sps_cell} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
