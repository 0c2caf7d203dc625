"""Reward audit: is the reward's optimum the task? Discounted returns of three policies.

On the same training-split episodes of a benchmark (ode, the rule-based mode switch), the
environment's reward is summed, discounted per step by the agent's ``gamma``, from each
episode's start, for

* ``reference``: the reference controller (drives the plan),
* ``stand_still``: the command (0, 0) every step,
* ``random``: uniform commands in [-1, 1]^2 (seeded),

and scaled by the agent's ``reward_scale`` (what the SAC critic sees). The lead of the
reference over standing still must be far larger than SAC's entropy bonus at the start of
training, ``init_alpha * |target_entropy| / (1 - gamma)`` (target entropy -2 for the
2-D command), or an entropy-seeking policy has no reason to move. Printed: mean, 95 %
Student-t interval and the undiscounted return per policy, the lead, the bonus.

Usage::

    python benchmarks/reward_audit.py --episodes 50 --preset quick --out out/bench/reward_audit.json
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from scipy import stats


def _ci(x: np.ndarray) -> tuple[float, float]:
    m = float(np.mean(x))
    if len(x) < 2:
        return m, float("nan")
    h = float(stats.t.ppf(0.975, len(x) - 1) * np.std(x, ddof=1) / math.sqrt(len(x)))
    return m, h


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--benchmark", default="crossdomain")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--preset", default="quick", help="where gamma, reward_scale and init_alpha come from")
    ap.add_argument("--max-steps", type=int, default=1500, help="episode limit (the quick training limit)")
    ap.add_argument("--dynamics", default="ode", choices=("ode", "planar"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if args.episodes < 1:
        ap.error("--episodes must be positive")

    from cdhssrl.agents import CDHSSRLConfig
    from cdhssrl.configs import load_preset_agent
    from cdhssrl.controllers import ReferenceController
    from cdhssrl.envs import NavigationEnv, split_ids

    hp = CDHSSRLConfig.from_mapping(load_preset_agent(args.preset))
    g, scale = hp.gamma, hp.reward_scale
    ids = split_ids(args.benchmark, "train")[: args.episodes]
    env = NavigationEnv(args.benchmark, dynamics=args.dynamics, max_steps=args.max_steps)
    rng = np.random.default_rng(args.seed)
    out: dict[str, dict] = {}
    t0 = time.perf_counter()
    for name in ("reference", "stand_still", "random"):
        disc, undisc, success = [], [], []
        ref = ReferenceController()
        for ep in ids:
            obs, _ = env.reset(seed=args.seed, options={"episode": int(ep)})
            ref.reset(env)
            ret, d, total = 0.0, 1.0, 0.0
            while True:
                if name == "reference":
                    a = ref.act(obs)
                elif name == "stand_still":
                    a = np.zeros(2, np.float32)
                else:
                    a = rng.uniform(-1, 1, 2).astype(np.float32)
                obs, r, term, trunc, info = env.step(a)
                ret += d * scale * r
                total += scale * r
                d *= g
                if term or trunc:
                    break
            disc.append(ret)
            undisc.append(total)
            success.append(bool(info["is_success"]))
        m, h = _ci(np.array(disc))
        out[name] = {"discounted_mean": m, "discounted_ci95": h, "undiscounted_mean": float(np.mean(undisc)),
                     "success_rate": float(np.mean(success)), "n": len(disc)}
        print(f"{name:>12}: discounted {m:8.3f} +- {h:.3f}   undiscounted {np.mean(undisc):9.2f}   "
              f"SR {np.mean(success):.2f}  (n={len(disc)})", flush=True)
    lead = out["reference"]["discounted_mean"] - out["stand_still"]["discounted_mean"]
    bonus = hp.init_alpha * 2.0 / (1.0 - g)
    print(f"\nlead of the reference over standing still: {lead:.2f}; entropy bonus at init_alpha "
          f"{hp.init_alpha}: {bonus:.2f} (ratio {lead / bonus:.1f}); gamma {g}, reward_scale {scale}, "
          f"{time.perf_counter() - t0:.0f} s")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"args": vars(args), "policies": out, "lead": lead,
                                              "entropy_bonus": bonus}, indent=2))


if __name__ == "__main__":
    main()
