"""Learning check of the baselines (issue #11 part 4): each method against the random and
the stand-still policy on the same test episodes, over seeds.

For every benchmark the random policy (uniform commands held 10 steps, seeded) and the
stand-still policy (command 0) run on the first ``--episodes`` test episodes; then every
method trains with the runner (``cdhssrl train`` at ``--preset``, ``--steps`` overriding
the preset's total) for each seed and its last checkpoint is evaluated on the same
episodes (methods that do not train, like ``imtcmo``, are only evaluated). A method
*beats* a policy when its mean return over seeds is higher and its success rate is not
lower. The table gives SR, CR and the mean return (mean over seeds, their range).

Usage::

    python benchmarks/baselines_check.py --methods hea_ppo imtcmo barriernet ph_drl \\
        --benchmarks water land --preset quick --seeds 0 1 2 --episodes 20 --out out/bench/baselines_check.json

``--agent '{"her_k": 0}'`` overrides agent settings of every method (an ablation).

``--runs DIR`` trains nothing: it reads the test results of runs already trained and
evaluated by ``benchmarks/quick_experiment.py`` (``DIR/<method>/seed<k>/test/metrics.json``,
crossdomain, the quick preset) and runs the random and stand-still policies on the same
test episodes, in the same environment (the preset's ``env`` options), for the comparison::

    python benchmarks/baselines_check.py --runs runs/b11m --benchmarks crossdomain --preset quick \
        --dynamics ode --methods ippo ddqn ... --seeds 0 1 2 --out out/bench/baselines_check_b11m.json

Every policy is evaluated in the preset's environment (its ``env`` options, e.g. the quick
preset's plan margin), the one the methods were trained in.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from cdhssrl.controllers import Controller


class StandStill(Controller):
    """The stand-still policy (command 0)."""

    def act(self, obs: np.ndarray) -> Any:
        return np.zeros(2, dtype=np.float32)


def _summary(logs: list[Any]) -> dict[str, float]:
    from cdhssrl.metrics import compute_metrics

    m = compute_metrics(logs)
    return {"SR": float(m["SR"]), "CR": float(m["CR"]),
            "return": float(np.mean([float(np.sum(log.rewards)) for log in logs]))}


def _env_kwargs(preset: str, benchmark: str, dynamics: str) -> tuple[str | None, dict[str, Any]]:
    """The task and the environment options of ``preset`` (what its trainings ran in)."""
    from cdhssrl.training import load_config

    cfg = load_config(None, method="reference", preset=preset, benchmark=benchmark, dynamics=dynamics,
                      task="mixed" if benchmark == "crossdomain" else None)
    return cfg.task, {k: v for k, v in cfg.env.items() if k != "episodes"}


def _eval(controller: Any, benchmark: str, episodes: int, dynamics: str, stall: int | None,
          preset: str) -> dict[str, float]:
    from cdhssrl.evaluation import evaluate

    task, env = _env_kwargs(preset, benchmark, dynamics)
    if task is not None:
        env["task"] = task
    env.pop("mode_control", None)
    return _summary(evaluate(controller, benchmark, split="test", episodes=episodes, dynamics=dynamics,
                             mode_control="auto", stall_steps=stall, **env))


def _from_run(root: Path, method: str, benchmark: str, seed: int, episodes: int, dynamics: str) -> dict[str, float]:
    """A finished run's test result (``quick_experiment.py``): checked against the check's
    benchmark, dynamics, split and episode count, so that it compares like with like."""
    path = root / method / f"seed{seed}" / "test" / "metrics.json"
    if not path.is_file():
        raise FileNotFoundError(f"runs: {path} does not exist (train and evaluate it with quick_experiment.py)")
    d = json.loads(path.read_text())
    want = {"benchmark": benchmark, "dynamics": dynamics, "split": "test", "episodes": episodes}
    bad = {k: d.get(k) for k, v in want.items() if d.get(k) != v}
    if bad:
        raise ValueError(f"runs: {path} has {bad}; this check wants {want}")
    m = d["metrics"]
    return {"SR": float(m["SR"]), "CR": float(m["CR"]), "return": float(m["mean_return"]), "train_s": float("nan"),
            "steps": -1}


def _method(method: str, benchmark: str, seed: int, args: argparse.Namespace) -> dict[str, float]:
    from cdhssrl.evaluation import evaluate
    from cdhssrl.training import load_agent, load_config
    from cdhssrl.training.runner import train

    with tempfile.TemporaryDirectory(prefix="baselines_check_") as tmp:
        over: dict[str, Any] = {"method": method, "preset": args.preset, "benchmark": benchmark, "seed": seed,
                                "dynamics": args.dynamics, "device": args.device, "out_dir": str(Path(tmp) / "run")}
        if args.steps is not None:
            over["total_steps"] = args.steps
        if args.agent:
            over["agent"] = dict(args.agent)
        cfg = load_config(None, **over)
        t = time.perf_counter()
        res = train(cfg, progress=False)
        wall = time.perf_counter() - t
        agent = load_agent(res.last_checkpoint)
        env = {k: v for k, v in cfg.env.items() if k != "episodes"}
        if cfg.task is not None:
            env["task"] = cfg.task
        logs = evaluate(agent, benchmark, split="test", episodes=args.episodes, dynamics=args.dynamics,
                        stall_steps=args.stall_steps, **env)
        out = _summary(logs)
        out["train_s"] = wall
        out["steps"] = int(res.steps)
        agent.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--methods", nargs="+", default=["hea_ppo", "imtcmo", "barriernet", "ph_drl"])
    ap.add_argument("--benchmarks", nargs="+", default=["water", "land"])
    ap.add_argument("--preset", default="smoke")
    ap.add_argument("--steps", type=int, default=None, help="training env steps (default: the preset's)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--episodes", type=int, default=20, help="test episodes per evaluation (default 20)")
    ap.add_argument("--dynamics", default="planar", choices=("ode", "planar"))
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--stall-steps", type=int, default=None,
                    help="stop a test episode (a failure) after this many steps without progress (default: never)")
    ap.add_argument("--agent", default=None,
                    help="a JSON object of agent settings for every method, e.g. '{\"her_k\": 0}' (ph_drl)")
    ap.add_argument("--runs", default=None, metavar="DIR",
                    help="train nothing: read the methods' test results from this quick_experiment.py folder")
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    args = ap.parse_args()
    if args.runs is not None and not Path(args.runs).is_dir():
        ap.error(f"--runs: {args.runs} is not a folder")
    if args.agent is not None:
        try:
            args.agent = json.loads(args.agent)
        except json.JSONDecodeError as exc:
            ap.error(f"--agent: not JSON ({exc})")
        if not isinstance(args.agent, dict):
            ap.error(f"--agent: expected a JSON object, got {args.agent!r}")
    if args.episodes < 1 or (args.steps is not None and args.steps < 1):
        ap.error("--episodes and --steps must be positive")
    from cdhssrl.safety import RandomPolicy

    rows: list[dict[str, Any]] = []
    for bench in args.benchmarks:
        if args.runs is not None:  # fail on a missing or mismatched run before the long evaluations
            for method in args.methods:
                for s in args.seeds:
                    _from_run(Path(args.runs), method, bench, s, args.episodes, args.dynamics)
        ref = {"random": _eval(lambda: RandomPolicy(seed=0), bench, args.episodes, args.dynamics, args.stall_steps,
                               args.preset),
               "stand_still": _eval(StandStill, bench, args.episodes, args.dynamics, args.stall_steps, args.preset)}
        for name, r in ref.items():
            rows.append({"benchmark": bench, "method": name, "seeds": [r], **r})
            print(f"{bench:>12} {name:>12}: SR {r['SR']:.2f} CR {r['CR']:.2f} return {r['return']:.1f}", flush=True)
        for method in args.methods:
            per = [_from_run(Path(args.runs), method, bench, s, args.episodes, args.dynamics) if args.runs is not None
                   else _method(method, bench, s, args) for s in args.seeds]
            mean = {k: float(np.mean([p[k] for p in per])) for k in ("SR", "CR", "return")}
            beats = {name: bool(mean["return"] > r["return"] and mean["SR"] >= r["SR"]) for name, r in ref.items()}
            rows.append({"benchmark": bench, "method": method, "seeds": per, **mean, "beats": beats})
            rets = [p["return"] for p in per]
            print(f"{bench:>12} {method:>12}: SR {mean['SR']:.2f} CR {mean['CR']:.2f} return {mean['return']:.1f} "
                  f"[{min(rets):.1f}, {max(rets):.1f}] beats random {beats['random']}, stand-still "
                  f"{beats['stand_still']} ({len(per)} seeds"
                  + (")" if args.runs else f", {np.mean([p['train_s'] for p in per]):.0f} s training)"),
                  flush=True)
    print("\n| benchmark | method | SR | CR | mean return | beats random | beats stand-still |\n|---|---|---|---|---|---|---|")
    for r in rows:
        b = r.get("beats")
        cells = ["-", "-"] if b is None else ["yes" if b["random"] else "no", "yes" if b["stand_still"] else "no"]
        print(f"| {r['benchmark']} | {r['method']} | {r['SR']:.2f} | {r['CR']:.2f} | {r['return']:.1f} | "
              f"{cells[0]} | {cells[1]} |")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"args": vars(args), "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
