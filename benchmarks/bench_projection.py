#!/usr/bin/env python3
"""Safety projection benchmark: SafetyProjector / BatchProjector vs cvxpy.

Run (from the repository root; needs the ``bench`` extra for cvxpy)::

    PYTHONPATH=python python benchmarks/bench_projection.py [--problems 2000] [--out FILE] \\
        [--env-steps 3000] [--vec-steps 200]

Problems: 4-16 rows with random normals, every row passing near a point of the inner
box (so lines cross the action box), about half of the raw actions infeasible.
Reported (median and p90 microseconds per projection, all in the same run), for the
backends side by side: ``native`` (C++ core, embedded OSQP), ``native exact`` (the same
with ``exact_hard=True``: the hard QP by exact enumeration) and ``python`` (the osqp
package, the reference):

* single env, feasible fast path and solve path separately (``max_rows`` 32 and 16);
* batched per-environment cost at N = 1, 8, 64, 256 (mixed feasible / infeasible);
* the projection overhead per env step through the gymnasium wrappers (WaterNav-v0,
  planar): one environment through ``SafetyProjection`` (seeded random policy; the
  overhead is the wrapped step minus the inner env step, measured on the same steps),
  and a batch of 64 through ``SafetyProjectionVec`` (per environment);
* cvxpy on the same solve-path problems with Parameters (compiled once): OSQP backend
  and cvxpy's default solver, and the ratios to the projectors' solve path.

Targets (issue #10): wrapper overhead <= 20 us per step (one env), <= 5 us per env
(batch of 64), cvxpy / projection >= 100x.

Writes JSON (``--out``, default ``out/bench/projection.json``) and prints Markdown.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from cdhssrl.safety import BatchProjector, SafetyProjector


def make_problems(n: int, seed: int, mmin: int = 4, mmax: int = 16):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        m = int(rng.integers(mmin, mmax + 1))
        th = rng.uniform(0, 2 * np.pi, m)
        A = np.c_[np.cos(th), np.sin(th)]
        p = rng.uniform(-0.4, 0.4, 2)
        b = A @ p + rng.uniform(0.4, 1.4, m)
        a = rng.uniform(-1, 1, 2)
        out.append((a, A, b))
    return out


def stats(ts):
    ts = np.asarray(ts) * 1e6
    return {"median_us": float(np.median(ts)), "p90_us": float(np.percentile(ts, 90)),
            "n": int(ts.size)}


BACKENDS = {"native": {"backend": "native"}, "native_exact": {"backend": "native", "exact_hard": True},
            "python": {"backend": "python"}}


def bench_single(probs, max_rows, **kw):
    p = SafetyProjector(max_rows=max_rows, **kw)
    for a, A, b in probs[:50]:
        p.project(a, A, b)
    feas, solve = [], []
    for a, A, b in probs:
        t = time.perf_counter()
        _, rec = p.project(a, A, b)
        dt = time.perf_counter() - t
        (feas if rec.status == "feasible" else solve).append(dt)
    return {"feasible": stats(feas), "solve": stats(solve), "statuses": dict(p.counters)}


def bench_batch(probs, n, reps, max_rows=16, **kw):
    bp = BatchProjector(n, max_rows=max_rows, **kw)
    per_env = []
    k = 0
    for _ in range(reps):
        a = np.zeros((n, 2))
        A = np.zeros((n, max_rows, 2))
        b = np.zeros((n, max_rows))
        c = np.zeros(n, dtype=np.int64)
        for i in range(n):
            ai, Ai, bi = probs[k % len(probs)]
            k += 1
            a[i], A[i, :len(bi)], b[i, :len(bi)], c[i] = ai, Ai, bi, len(bi)
        t = time.perf_counter()
        bp.project(a, A, b, counts=c, records="arrays")
        per_env.append((time.perf_counter() - t) / n)
    return stats(per_env)


class _InnerTimer:
    """Times the wrapped environment's own step, so the wrapper's overhead is the outer
    step time minus this (both measured in the same run, on the same steps)."""

    def __init__(self):
        self.t = 0.0

    def wrap_single(self, env):
        import gymnasium as gym

        timer = self

        class Inner(gym.Wrapper):
            def step(self, action):
                t = time.perf_counter()
                r = self.env.step(action)
                timer.t += time.perf_counter() - t
                return r

        return Inner(env)

    def wrap_vec(self, env):
        import gymnasium as gym

        timer = self

        class InnerVec(gym.vector.VectorWrapper):
            def step(self, actions):
                t = time.perf_counter()
                r = self.env.step(actions)
                timer.t += time.perf_counter() - t
                return r

        return InnerVec(env)


def bench_env_single(steps, seed, backend, warmup=20, **kw):
    """WaterNav-v0 (planar), seeded random policy, through SafetyProjection (or none):
    per-step overhead = wrapped step - inner env step, and the status counts."""
    import gymnasium as gym

    import cdhssrl.envs  # noqa: F401
    from cdhssrl.safety import RandomPolicy, SafetyProjection

    timer = _InnerTimer()
    inner = timer.wrap_single(gym.make("cdhssrl/WaterNav-v0", dynamics="planar"))
    env = inner if backend == "none" else SafetyProjection(inner, backend=backend, **kw)
    pol = RandomPolicy(seed=seed)
    obs, _ = env.reset(seed=seed)
    pol.reset(env)
    per_step, ep = [], 0
    for _ in range(steps):
        a = np.asarray(pol.act(obs), dtype=np.float32)
        t_in = timer.t
        t = time.perf_counter()
        obs, _, term, trunc, _ = env.step(a)
        dt = time.perf_counter() - t
        per_step.append((dt, timer.t - t_in))
        if term or trunc:
            ep += 1
            obs, _ = env.reset(seed=seed + ep)
            pol.reset(env)
    d = np.array(per_step[warmup:])  # the first steps build the native builder for the world
    over = (d[:, 0] - d[:, 1]) * 1e6
    out = {"step_us_mean": float(d[:, 0].mean() * 1e6), "inner_us_mean": float(d[:, 1].mean() * 1e6),
           "overhead_us_mean": float(over.mean()), "overhead_us_median": float(np.median(over)),
           "overhead_us_p90": float(np.percentile(over, 90)), "steps": steps, "episodes": ep + 1}
    if backend != "none":
        out["statuses"] = dict(env.counts)
    return out


def bench_env_vec(n, steps, seed, backend, warmup=5, **kw):
    """make_vec("water", n, planar), random commands held 10 steps, through
    SafetyProjectionVec: per-environment overhead per step."""
    from cdhssrl.envs import make_vec
    from cdhssrl.safety import SafetyProjectionVec

    timer = _InnerTimer()
    inner = timer.wrap_vec(make_vec("water", n, dynamics="planar"))
    env = SafetyProjectionVec(inner, backend=backend, **kw)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1, 1, (n, 2))
    over, new_worlds, counts = [], [], np.zeros(4, dtype=np.int64)
    for k in range(steps):
        if k % 10 == 0:
            a = rng.uniform(-1, 1, (n, 2))
        before = list(env._cores)
        t_in = timer.t
        t = time.perf_counter()
        _, _, _, _, infos = env.step(a)
        dt = time.perf_counter() - t
        over.append((dt - (timer.t - t_in)) / n * 1e6)
        # members whose world changed since the last step: their native row builder (the
        # world's hazard grids) was built during this step
        new_worlds.append(sum(x is not y for x, y in zip(before, env._cores)))
        counts += np.bincount(np.asarray(infos["safety_status"]), minlength=4)
    over = np.array(over[warmup:])
    nw = np.array(new_worlds[warmup:])
    from cdhssrl.safety import STATUSES

    quiet = over[nw == 0]
    return {"overhead_us_per_env_mean": float(over.mean()), "overhead_us_per_env_median": float(np.median(over)),
            "overhead_us_per_env_p90": float(np.percentile(over, 90)), "n": n, "steps": steps,
            "new_worlds": int(nw.sum()), "steps_without_new_world": int(quiet.size),
            "overhead_us_per_env_mean_without_new_world": float(quiet.mean()) if quiet.size else float("nan"),
            "statuses": {STATUSES[i]: int(c) for i, c in enumerate(counts)}}


def bench_cvxpy(probs, solver, max_rows=16):
    import cvxpy as cp

    x = cp.Variable(2)
    Ap = cp.Parameter((max_rows, 2))
    bp = cp.Parameter(max_rows)
    ap = cp.Parameter(2)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(x - ap)), [Ap @ x <= bp, x >= -1, x <= 1])
    ts = []
    for j, (a, A, b) in enumerate(probs):
        Af = np.zeros((max_rows, 2))
        bf = np.full(max_rows, 1e6)  # padded rows: 0 <= 1e6
        Af[:len(b)], bf[:len(b)] = A, b
        t = time.perf_counter()
        Ap.value, bp.value, ap.value = Af, bf, a
        if solver is None:
            prob.solve()
        elif solver == "CLARABEL":
            prob.solve(solver=solver)
        else:
            prob.solve(solver=solver, eps_abs=1e-5, eps_rel=1e-5, polish=False)
        dt = time.perf_counter() - t
        if j >= 20:
            ts.append(dt)
    return stats(ts), prob.solver_stats.solver_name


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/bench/projection.json")
    ap.add_argument("--env-steps", type=int, default=3000, help="steps of the one-env wrapper run")
    ap.add_argument("--vec-steps", type=int, default=200, help="steps of the N=64 wrapper run")
    args = ap.parse_args()
    probs = make_problems(args.problems, args.seed)
    infeasible = [pr for pr in probs if np.any(pr[1] @ pr[0] - pr[2] > 1e-9)]
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, check=False).stdout.strip()
    except OSError:
        commit = ""
    res = {"date": time.strftime("%Y-%m-%d %H:%M:%S %z"), "commit": commit,
           "python": sys.version.split()[0], "machine": platform.processor() or platform.machine(),
           "cpus": os.cpu_count(), "problems": len(probs),
           "infeasible_fraction": len(infeasible) / len(probs)}
    for key, M in (("single_M32", 32), ("single_M16", 16)):
        res[key] = {b: bench_single(probs, M, **kw) for b, kw in BACKENDS.items()}
    res["batch_M16"] = {b: {str(n): bench_batch(probs, n, max(8, 2048 // n), **kw) for n in (1, 8, 64, 256)}
                        for b, kw in BACKENDS.items()}
    res["env_single"] = {"none": bench_env_single(args.env_steps, args.seed, "none")}
    for b, kw in BACKENDS.items():
        res["env_single"][b] = bench_env_single(args.env_steps, args.seed, **kw)
    res["env_vec64"] = {b: bench_env_vec(64, args.vec_steps, args.seed, **kw) for b, kw in BACKENDS.items()}
    cv = {}
    try:
        import cvxpy  # noqa: F401

        sub = infeasible[: min(len(infeasible), 600)]
        s, name = bench_cvxpy(sub, "OSQP")
        cv["osqp"] = {**s, "solver": name}
        s, name = bench_cvxpy(sub, None)
        cv["default"] = {**s, "solver": name}
        import cvxpy as cp

        if "CLARABEL" in cp.installed_solvers() and name != "CLARABEL":
            s, name = bench_cvxpy(sub, "CLARABEL")
            cv["clarabel"] = {**s, "solver": name}
    except ImportError:
        cv["error"] = "cvxpy not installed (pip install .[bench])"
    res["cvxpy_M16_solve_path"] = cv
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2))

    names = {"native": "native", "native_exact": "native exact", "python": "python"}
    print(f"# Safety projection ({res['date']}, commit {commit}, {len(probs)} problems, "
          f"{100 * res['infeasible_fraction']:.0f}% infeasible)\n")
    print("| case | backend | median us | p90 us | n |\n|---|---|---:|---:|---:|")
    for key, M in (("single_M32", 32), ("single_M16", 16)):
        for path in ("feasible", "solve"):
            for b in BACKENDS:
                d = res[key][b][path]
                print(f"| single M={M} {path} path | {names[b]} | {d['median_us']:.1f} | {d['p90_us']:.1f} | "
                      f"{d['n']} |")
    for n in ("1", "8", "64", "256"):
        for b in BACKENDS:
            d = res["batch_M16"][b][n]
            print(f"| batch M=16 N={n}, per env | {names[b]} | {d['median_us']:.1f} | {d['p90_us']:.1f} | "
                  f"{d['n']} |")
    for k, d in cv.items():
        if k != "error":
            print(f"| cvxpy {k} ({d['solver']}) M=16 solve path | | {d['median_us']:.1f} | "
                  f"{d['p90_us']:.1f} | {d['n']} |")
    print("\nWrapper overhead per env step (WaterNav-v0, planar; us; mean / median / p90):\n")
    print("| wrapper | backend | mean | median | p90 | inner env step mean / mean without world change | statuses |\n"
          "|---|---|---:|---:|---:|---:|---|")
    for b, d in res["env_single"].items():
        print(f"| SafetyProjection, 1 env, {d['steps']} steps | {names.get(b, b)} | {d['overhead_us_mean']:.1f} | "
              f"{d['overhead_us_median']:.1f} | {d['overhead_us_p90']:.1f} | {d['inner_us_mean']:.1f} | "
              f"{d.get('statuses', '')} |")
    for b, d in res["env_vec64"].items():
        print(f"| SafetyProjectionVec, N=64, {d['steps']} steps, per env | {names[b]} | "
              f"{d['overhead_us_per_env_mean']:.2f} | {d['overhead_us_per_env_median']:.2f} | "
              f"{d['overhead_us_per_env_p90']:.2f} | {d['overhead_us_per_env_mean_without_new_world']:.2f} "
              f"({d['steps_without_new_world']} steps; {d['new_worlds']} new worlds) | {d['statuses']} |")
    if "osqp" in cv:
        print("\nRatios, same run (cvxpy median / projector median, M=16 solve path):\n")
        for b in BACKENDS:
            m = res["single_M16"][b]["solve"]["median_us"]
            parts = ", ".join(f"{d['solver']} {d['median_us'] / m:.1f}x" for k, d in cv.items() if k != "error")
            print(f"- {names[b]}: {parts}")
    print(f"\nstatuses M=32 (native): {res['single_M32']['native']['statuses']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
