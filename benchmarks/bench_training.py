"""Training throughput: our agents against Stable-Baselines3's SAC, same env, same steps, one run.

For each of our methods (default: cdhssrl and a2_flat at the quick preset; any trainable
registered method, e.g. the baselines ``hea_ppo barriernet ph_drl``) the agent is
built from the preset and ``learn(steps)`` is timed, updates included (``learning_starts``
is lowered to ``--learning-starts`` for every contender so that most of the run updates).
Stable-Baselines3's SAC runs on the same benchmark for the same number of env steps twice:

* ``sb3-default``: SB3's defaults on one environment (2x256, batch 256, one update per env
  step), the usual way to run it;
* ``sb3-matched``: our quick preset's budget: ``num_envs`` environments (DummyVecEnv),
  2x128 networks, batch 128, one gradient step per ``env_steps_per_update`` env steps.

Both SB3 runs use the environment's rule-based mode switch (Box actions) and no safety
projection, so they do strictly less work per step than CD-HSSRL. The table gives env
steps per second (median of ``--repeats``) and the ratio to each SB3 row.

Usage::

    python benchmarks/bench_training.py --steps 20000 --repeats 1 --out out/bench/training.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path


import torch


def _ours(method: str, steps: int, learning_starts: int, dynamics: str, seed: int, device: str) -> dict:
    from cdhssrl.agents import get_agent
    from cdhssrl.training import load_config, make_env_factory

    fields = get_agent(method).config_cls.field_names()
    agent_kw = {"learning_starts": learning_starts} if "learning_starts" in fields else {}
    cfg = load_config(None, method=method, preset="quick", benchmark="crossdomain", dynamics=dynamics, seed=seed,
                      device=device, agent=agent_kw, out_dir="/tmp/bench_training")
    agent = get_agent(method)(cfg, make_env_factory(cfg), torch.device(device))
    agent.train_step()  # build and reset the environments outside the timed part
    s0 = agent.env_steps
    t, c = time.perf_counter(), time.process_time()
    agent.learn(s0 + steps)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    sac = getattr(agent, "sac", None)
    # (the evolutionary planners: PPO updates of their hyper-heuristic; clppo_gic: its PPO updates)
    updates = int(sac.n_updates) if sac is not None else int(getattr(agent, "hh_updates", getattr(agent, "updates", 0)))
    out = {"steps": agent.env_steps - s0, "wall_s": wall, "cpu_s": cpu, "updates": updates,
           "num_envs": int(agent.hp.num_envs)}
    agent.close()
    return out


def _sb3(matched: bool, steps: int, learning_starts: int, dynamics: str, seed: int, device: str) -> dict:
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import DummyVecEnv

    from cdhssrl.agents import CDHSSRLConfig
    from cdhssrl.configs import load_preset_agent
    from cdhssrl.envs import NavigationEnv

    hp = CDHSSRLConfig.from_mapping(load_preset_agent("quick"))
    n = hp.num_envs if matched else 1
    kw = {"dynamics": dynamics, "max_steps": hp.train_max_steps, "random_start": hp.random_start}
    venv = DummyVecEnv([lambda: NavigationEnv("crossdomain", **kw) for _ in range(n)])
    venv.seed(seed)
    if matched:
        model = SAC("MlpPolicy", venv, learning_starts=learning_starts, batch_size=hp.batch_size, gamma=hp.gamma,
                    train_freq=max(1, hp.env_steps_per_update // n), gradient_steps=1,
                    policy_kwargs={"net_arch": list(hp.hidden_sizes)}, seed=seed, device=device, verbose=0)
    else:
        model = SAC("MlpPolicy", venv, learning_starts=learning_starts, seed=seed, device=device, verbose=0)
    t = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - t
    out = {"steps": int(model.num_timesteps), "wall_s": wall, "updates": int(model._n_updates), "num_envs": n}
    venv.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000, help="env steps per contender (default 20000)")
    ap.add_argument("--learning-starts", type=int, default=2000, help="for every contender (default 2000)")
    ap.add_argument("--methods", nargs="+", default=["cdhssrl", "a2_flat"])
    ap.add_argument("--no-sb3", action="store_true", help="skip the SB3 rows")
    ap.add_argument("--dynamics", default="ode", choices=("ode", "planar"))
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--torch-threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="write the rows as JSON here")
    args = ap.parse_args()
    if args.steps < 1 or args.repeats < 1:
        ap.error("--steps and --repeats must be positive")
    torch.set_num_threads(args.torch_threads)
    contenders = [(m, lambda m=m: _ours(m, args.steps, args.learning_starts, args.dynamics, args.seed, args.device))
                  for m in args.methods]
    if not args.no_sb3:
        for name, matched in (("sb3-matched", True), ("sb3-default", False)):
            contenders.append((name, lambda matched=matched: _sb3(matched, args.steps, args.learning_starts,
                                                                  args.dynamics, args.seed, args.device)))
    rows = []
    for name, fn in contenders:
        runs = [fn() for _ in range(args.repeats)]
        sps = [r["steps"] / r["wall_s"] for r in runs]
        rows.append({"name": name, "steps_per_s": statistics.median(sps), "runs": runs})
        cpu = runs[-1].get("cpu_s")
        per_cpu = f", {runs[-1]['steps'] / cpu:.0f} per CPU second" if cpu else ""
        print(f"{name:>14}: {statistics.median(sps):8.1f} env steps/s  ({runs[-1]['steps']} steps, "
              f"{runs[-1]['updates']} updates, {runs[-1]['num_envs']} envs, {runs[-1]['wall_s']:.1f} s{per_cpu})",
              flush=True)
    ref = {r["name"]: r["steps_per_s"] for r in rows}
    print("\n| contender | env steps/s | x sb3-matched | x sb3-default |\n|---|---|---|---|")
    for r in rows:
        cells = [f"{r['steps_per_s'] / ref[k]:.2f}" if k in ref else "-" for k in ("sb3-matched", "sb3-default")]
        print(f"| {r['name']} | {r['steps_per_s']:.0f} | {cells[0]} | {cells[1]} |")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"args": vars(args), "rows": rows}, indent=2))



if __name__ == "__main__":
    main()
