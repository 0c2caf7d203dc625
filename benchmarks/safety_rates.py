"""Collision, grounding and violation rates with and without the safety projection.

Runs a policy (``reference``, ``random`` or ``adversarial``) on benchmark episodes, with
the command projected (``--projection on``), raw (``off``) or both, and reports the
episode rates of collision, grounding and safety violation, success, the projection's
statuses and its latency per step: rows and projection together, and the rows alone.

Examples:
    # forward invariance: 1000 planar episodes among static obstacles, adversarial policy
    python benchmarks/safety_rates.py --benchmark water --policy adversarial --episodes 1000 \\
        --dynamics planar --max-steps 400 --projection both
    # the reference controller on the test split of every benchmark, ode
    python benchmarks/safety_rates.py --benchmark all --policy reference --episodes 100 --split test
    # the same with a SafetyParams field changed (repeatable)
    python benchmarks/safety_rates.py --benchmark dynamic_water --policy reference --param give_way=false

``--split train`` (default for random/adversarial) draws ids in order from the train
split; ``test`` is the evaluation split.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from cdhssrl.controllers import ReferenceController
from cdhssrl.envs.navigation import NavigationEnv
from cdhssrl.evaluation import episode_ids
from cdhssrl.safety import AdversarialPolicy, ConstraintBuilder, RandomPolicy, SafetyProjection

BENCHMARKS = ("crossdomain", "water", "dynamic_water", "land")


def make_policy(name: str, seed: int) -> Any:
    if name == "reference":
        return ReferenceController()
    if name == "random":
        return RandomPolicy(seed=seed)
    if name == "adversarial":
        return AdversarialPolicy()
    raise ValueError(f"--policy: unknown {name!r}")


def parse_params(items: list[str]) -> dict[str, Any]:
    """``--param KEY=VALUE`` overrides of :class:`SafetyParams` (numbers, true/false)."""
    out: dict[str, Any] = {}
    for it in items:
        key, sep, val = it.partition("=")
        if not sep or not key:
            raise ValueError(f"--param: expected KEY=VALUE, got {it!r}")
        low = val.strip().lower()
        if low in ("true", "false"):
            out[key] = low == "true"
        else:
            try:
                out[key] = int(val) if val.strip().lstrip("+-").isdigit() else float(val)
            except ValueError:
                raise ValueError(f"--param {key}: expected a number or true/false, got {val!r}") from None
    return out


def run(benchmark: str, policy: str, episodes: int, projection: bool, dynamics: str, split: str,
        max_steps: int | None, seed: int, lambda_safe: float,
        params: dict[str, Any] | None = None) -> dict[str, Any]:
    kw: dict[str, Any] = {}
    if max_steps is not None:
        kw["max_steps"] = max_steps
    ids = episode_ids(benchmark, split)
    ids = np.resize(ids, episodes) if episodes > len(ids) else ids[:episodes]
    base = NavigationEnv(benchmark, dynamics=dynamics, split=split if split != "all" else "test", **kw)
    env: Any = SafetyProjection(base, ConstraintBuilder(**(params or {})), lambda_safe=lambda_safe) \
        if projection else base
    ctrl = make_policy(policy, seed)
    n_coll = n_ground = n_viol = n_succ = 0
    steps = 0
    statuses: dict[str, int] = {}
    kinds: dict[str, int] = {}
    t_step: list[float] = []
    t_rows: list[float] = []
    if projection:
        rows_A = np.zeros((env.builder.max_rows, 2))
        rows_b = np.zeros(env.builder.max_rows)
        rows_k = np.zeros(env.builder.max_rows, dtype=np.uint8)
    failures: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for j, ep in enumerate(ids):
        obs, _ = env.reset(seed=seed * 100003 + j, options={"episode": int(ep)})
        ctrl.reset(base)
        coll = ground = viol = False
        while True:
            a = ctrl.act(obs)
            if projection:
                # the rows alone, timed on their own (built again inside project below)
                tr = time.perf_counter()
                env.builder.rows_into(base, rows_A, rows_b, rows_k)
                t_rows.append(time.perf_counter() - tr)
                # the wrapper's two halves, timed apart: rows + projection, then the env step
                ts = time.perf_counter()
                a_safe, rec = env.project(np.asarray(a, dtype=np.float64))
                t_step.append(time.perf_counter() - ts)
                statuses[rec.status] = statuses.get(rec.status, 0) + 1
                for k in rec.active_kinds:
                    kinds[k] = kinds.get(k, 0) + 1
                obs, _, term, trunc, info = base.step(a_safe.astype(np.float32))
            else:
                obs, _, term, trunc, info = env.step(a)
            steps += 1
            coll |= bool(info["collision"])
            ground |= bool(info["grounding"])
            viol |= bool(info["violation"])
            if term or trunc:
                break
        n_coll += coll
        n_ground += ground
        n_viol += viol
        n_succ += bool(info["is_success"])
        if coll or ground:
            failures.append({"episode": int(ep), "termination": info["termination"], "pose": list(base.robot_pose)})
    wall = time.perf_counter() - t0
    env.close()
    n = len(ids)
    out = {"benchmark": benchmark, "policy": policy, "projection": projection, "params": params or {},
           "dynamics": dynamics, "split": split,
           "episodes": n, "steps": steps, "collision_rate": n_coll / n, "grounding_rate": n_ground / n,
           "violation_rate": n_viol / n, "success_rate": n_succ / n, "collisions": n_coll, "groundings": n_ground,
           "statuses": statuses, "active_kinds": kinds, "wall_s": wall, "failures": failures[:20]}
    if t_step:
        ts_us = np.asarray(t_step) * 1e6
        out["safety_us_median"] = float(np.median(ts_us))  # rows + projection, every step
        out["safety_us_p90"] = float(np.percentile(ts_us, 90))
        tr_us = np.asarray(t_rows) * 1e6
        out["rows_us_median"] = float(np.median(tr_us))  # constraint rows alone
        out["rows_us_p90"] = float(np.percentile(tr_us, 90))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--benchmark", default="water", choices=(*BENCHMARKS, "all"))
    ap.add_argument("--policy", default="adversarial", choices=("reference", "random", "adversarial"))
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--projection", default="both", choices=("on", "off", "both"))
    ap.add_argument("--dynamics", default="ode", choices=("ode", "planar"))
    ap.add_argument("--split", default=None, choices=("train", "val", "test", "all"))
    ap.add_argument("--max-steps", type=int, default=None)
    ap.add_argument("--lambda-safe", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                    help="override a SafetyParams field of the projection (repeatable), e.g. give_way=false")
    ap.add_argument("--out", default=None, help="append results as JSON lines to this file")
    args = ap.parse_args(argv)
    try:
        params = parse_params(args.param)
        ConstraintBuilder(**params)  # unknown fields and bad values fail here, before any episode
    except (ValueError, TypeError) as e:
        ap.error(str(e))
    split = args.split or ("test" if args.policy == "reference" else "train")
    benches = BENCHMARKS if args.benchmark == "all" else (args.benchmark,)
    projs = {"on": (True,), "off": (False,), "both": (False, True)}[args.projection]
    print("| benchmark | policy | projection | episodes | collision | grounding | violation | success | "
          "statuses | safety us/step | rows us/step |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for b in benches:
        for p in projs:
            r = run(b, args.policy, args.episodes, p, args.dynamics, split, args.max_steps, args.seed,
                    args.lambda_safe, params)
            st = ", ".join(f"{k} {v}" for k, v in sorted(r["statuses"].items())) or "-"
            print(f"| {b} | {args.policy} | {'on' if p else 'off'} | {r['episodes']} | {r['collision_rate']:.3f} | "
                  f"{r['grounding_rate']:.3f} | {r['violation_rate']:.3f} | {r['success_rate']:.3f} | {st} | "
                  f"{r.get('safety_us_median', float('nan')):.0f} | {r.get('rows_us_median', float('nan')):.1f} |",
                  flush=True)
            if args.out:
                with open(args.out, "a") as fh:
                    fh.write(json.dumps(r) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
