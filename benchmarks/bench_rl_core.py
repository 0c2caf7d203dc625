#!/usr/bin/env python3
"""The RL core (``cdhssrl.rl``) against Stable-Baselines3, side by side on one machine.

Run (from the repository root; only ``PYTHONPATH=python`` is needed, no native extension)::

    PYTHONPATH=python python benchmarks/bench_rl_core.py --out out/bench/rl_core.json
    PYTHONPATH=python python benchmarks/bench_rl_core.py --quick --out /tmp/rl_quick.json
    PYTHONPATH=python python benchmarks/bench_rl_core.py --only dqn td3 ddpg --seeds 0 \
        --out out/bench/rl_core_offpolicy.json

Sections (same hyperparameters for both libraries, rl-baselines3-zoo's tuned settings):

- SAC on Pendulum-v1: 20k env steps per seed, lr 1e-3, everything else SB3's defaults
  (buffer 1e6, learning_starts 100, batch 256, tau 0.005, gamma 0.99, train_freq 1,
  gradient_steps 1, automatic entropy with target -dim(A), 256-256 ReLU networks).
  Target: mean return of 10 deterministic evaluation episodes >= -200 (the zoo reports
  -157 +- 89); our training steps/s >= 1.5x SB3's.
- PPO on CartPole-v1: 100k env steps per seed, 8 envs, n_steps 32, batch 256, 20 epochs,
  gamma 0.98, GAE lambda 0.8, lr linear from 1e-3, clip linear from 0.2, ent_coef 0,
  64-64 tanh policy and value networks with orthogonal init. Target: mean evaluation
  return >= 475.
- DQN on CartPole-v1 (zoo ``hyperparams/dqn.yml``): 50k env steps, lr 2.3e-3, batch 64,
  buffer 1e5, learning_starts 1000, gamma 0.99, target_update_interval 10 env steps (hard
  copy, tau 1), train_freq 256, gradient_steps 128, exploration 1.0 -> 0.04 over the first
  16 %, 256-256 ReLU, Huber loss, max_grad_norm 10 (SB3 defaults). Ours runs with
  ``double=False`` so both libraries run the same (vanilla) target. Target: mean
  evaluation return 500 (the maximum).
- TD3 and DDPG on Pendulum-v1 (zoo ``hyperparams/td3.yml``, ``ddpg.yml``): 20k env steps,
  lr 1e-3, buffer 2e5, learning_starts 10000 (uniform random actions before), gamma 0.98,
  Gaussian exploration noise std 0.1 (on the [-1, 1] action scale), train at every
  episode end with as many gradient steps as the episode had steps
  (``train_freq: [1, "episode"], gradient_steps: -1``), 400-300 ReLU; SB3's defaults for
  the rest (batch 256, tau 0.005; TD3: policy_delay 2, target noise 0.2 clipped to 0.5;
  DDPG: one critic, no smoothing, delay 1). Target: mean evaluation return > -200.

"steps/s" is env steps over the wall time of the whole ``learn`` call (collection and
updates). Each seed runs ours and SB3 back to back, alternating which goes first, with
``torch.set_num_threads(--threads)`` for both. Evaluation: 10 episodes, deterministic
actions, episode ``i`` reset with seed ``10_000 + i`` for both libraries. ``--quick``
runs 1 seed of 3k SAC, 20k PPO, 10k DQN and 11k TD3/DDPG steps (a smoke run; the
targets do not apply). ``--only`` picks sections (several allowed).
Writes every raw figure to ``--out`` (JSON) and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))

from cdhssrl.rl import DDPG, DQN, PPO, SAC, TD3, evaluate_policy  # noqa: E402

EVAL_EPISODES = 10
EVAL_SEED = 10_000


def _lin(v: float):
    return lambda progress: progress * v


def sac_ours(seed: int, steps: int) -> dict:
    env = gym.make("Pendulum-v1")
    agent = SAC(env, learning_rate=1e-3, seed=seed)
    t0 = time.perf_counter()
    agent.learn(steps)
    wall = time.perf_counter() - t0
    rets = evaluate_policy(lambda o: agent.act(o, deterministic=True), "Pendulum-v1",
                           EVAL_EPISODES, seed=EVAL_SEED)
    return {"wall_s": wall, "steps_per_s": steps / wall, "eval_returns": rets,
            "eval_mean": float(np.mean(rets))}


def sac_sb3(seed: int, steps: int) -> dict:
    from stable_baselines3 import SAC as SB3SAC

    env = gym.make("Pendulum-v1")
    model = SB3SAC("MlpPolicy", env, learning_rate=1e-3, seed=seed, device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - t0
    rets = evaluate_policy(lambda o: model.predict(o, deterministic=True)[0], "Pendulum-v1",
                           EVAL_EPISODES, seed=EVAL_SEED)
    return {"wall_s": wall, "steps_per_s": steps / wall, "eval_returns": rets,
            "eval_mean": float(np.mean(rets))}


PPO_ZOO = dict(n_steps=32, batch_size=256, n_epochs=20, gamma=0.98, gae_lambda=0.8,
               ent_coef=0.0)


def ppo_ours(seed: int, steps: int) -> dict:
    agent = PPO("CartPole-v1", n_envs=8, learning_rate=_lin(1e-3), clip_range=_lin(0.2),
                seed=seed, **PPO_ZOO)
    t0 = time.perf_counter()
    agent.learn(steps)
    wall = time.perf_counter() - t0
    rets = evaluate_policy(lambda o: int(agent.act(o, deterministic=True)), "CartPole-v1",
                           EVAL_EPISODES, seed=EVAL_SEED)
    agent.env.close()
    return {"wall_s": wall, "steps_per_s": agent.num_timesteps / wall,
            "env_steps": agent.num_timesteps, "eval_returns": rets,
            "eval_mean": float(np.mean(rets))}


def ppo_sb3(seed: int, steps: int) -> dict:
    from stable_baselines3 import PPO as SB3PPO
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("CartPole-v1", n_envs=8, seed=seed)
    model = SB3PPO("MlpPolicy", venv, learning_rate=_lin(1e-3), clip_range=_lin(0.2),
                   seed=seed, device="cpu", verbose=0, **PPO_ZOO)
    t0 = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - t0
    rets = evaluate_policy(lambda o: int(model.predict(o, deterministic=True)[0]),
                           "CartPole-v1", EVAL_EPISODES, seed=EVAL_SEED)
    venv.close()
    return {"wall_s": wall, "steps_per_s": model.num_timesteps / wall,
            "env_steps": int(model.num_timesteps), "eval_returns": rets,
            "eval_mean": float(np.mean(rets))}


DQN_ZOO = dict(learning_rate=2.3e-3, batch_size=64, buffer_size=100_000, learning_starts=1000,
               gamma=0.99, target_update_interval=10, train_freq=256, gradient_steps=128,
               exploration_fraction=0.16, exploration_final_eps=0.04)


def _eval(act, env_id: str) -> dict:
    rets = evaluate_policy(act, env_id, EVAL_EPISODES, seed=EVAL_SEED)
    return {"eval_returns": rets, "eval_mean": float(np.mean(rets))}


def dqn_ours(seed: int, steps: int) -> dict:
    agent = DQN("CartPole-v1", hidden=(256, 256), double=False, seed=seed, **DQN_ZOO)
    t0 = time.perf_counter()
    agent.learn(steps)
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "steps_per_s": steps / wall,
            **_eval(lambda o: agent.act(o, deterministic=True), "CartPole-v1")}


def dqn_sb3(seed: int, steps: int) -> dict:
    from stable_baselines3 import DQN as SB3DQN

    model = SB3DQN("MlpPolicy", gym.make("CartPole-v1"), policy_kwargs=dict(net_arch=[256, 256]),
                   seed=seed, device="cpu", verbose=0, **DQN_ZOO)
    t0 = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "steps_per_s": steps / wall,
            **_eval(lambda o: int(model.predict(o, deterministic=True)[0]), "CartPole-v1")}


PENDULUM_ZOO = dict(learning_rate=1e-3, buffer_size=200_000, learning_starts=10_000, gamma=0.98,
                    gradient_steps=-1)


def _td3_ours(td3: bool):
    def run(seed: int, steps: int) -> dict:
        cls = TD3 if td3 else DDPG
        agent = cls(gym.make("Pendulum-v1"), hidden=(400, 300), action_noise=0.1,
                    train_freq="episode", seed=seed, **PENDULUM_ZOO)
        t0 = time.perf_counter()
        agent.learn(steps)
        wall = time.perf_counter() - t0
        return {"wall_s": wall, "steps_per_s": steps / wall, "updates": agent.learner.n_updates,
                **_eval(lambda o: agent.act(o, deterministic=True), "Pendulum-v1")}
    return run


def _td3_sb3(td3: bool):
    def run(seed: int, steps: int) -> dict:
        from stable_baselines3 import DDPG as SB3DDPG
        from stable_baselines3 import TD3 as SB3TD3
        from stable_baselines3.common.noise import NormalActionNoise

        cls = SB3TD3 if td3 else SB3DDPG
        model = cls("MlpPolicy", gym.make("Pendulum-v1"), train_freq=(1, "episode"),
                    action_noise=NormalActionNoise(np.zeros(1), 0.1 * np.ones(1)),
                    policy_kwargs=dict(net_arch=[400, 300]), seed=seed, device="cpu",
                    verbose=0, **PENDULUM_ZOO)
        t0 = time.perf_counter()
        model.learn(steps)
        wall = time.perf_counter() - t0
        return {"wall_s": wall, "steps_per_s": steps / wall,
                **_eval(lambda o: model.predict(o, deterministic=True)[0], "Pendulum-v1")}
    return run


SECTIONS = ("sac", "ppo", "dqn", "td3", "ddpg")


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).resolve().parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="1 seed, short runs (smoke)")
    ap.add_argument("--out", default="out/bench/rl_core.json", help="JSON results path")
    ap.add_argument("--seeds", type=int, nargs="+", default=None)
    ap.add_argument("--sac-steps", type=int, default=None)
    ap.add_argument("--ppo-steps", type=int, default=None)
    ap.add_argument("--dqn-steps", type=int, default=None)
    ap.add_argument("--td3-steps", type=int, default=None, help="TD3 and DDPG steps")
    ap.add_argument("--threads", type=int, default=1, help="torch threads for both libraries")
    ap.add_argument("--only", choices=SECTIONS, nargs="+", default=None)
    args = ap.parse_args(argv)
    seeds = args.seeds or ([0] if args.quick else [0, 1, 2])
    sac_steps = args.sac_steps or (3_000 if args.quick else 20_000)
    ppo_steps = args.ppo_steps or (20_000 if args.quick else 100_000)
    dqn_steps = args.dqn_steps or (10_000 if args.quick else 50_000)
    td3_steps = args.td3_steps or (11_000 if args.quick else 20_000)
    torch.set_num_threads(args.threads)
    import stable_baselines3

    results: dict = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "git_commit": _git_commit(),
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpu_count": os.cpu_count(), "loadavg_start": os.getloadavg(),
                    "torch": torch.__version__, "sb3": stable_baselines3.__version__,
                    "gymnasium": gym.__version__, "threads": args.threads},
        "config": {"seeds": seeds, "sac_steps": sac_steps, "ppo_steps": ppo_steps,
                   "dqn_steps": dqn_steps, "td3_steps": td3_steps, "quick": args.quick,
                   "only": args.only},
        **{name: [] for name in SECTIONS},
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)

    def save() -> None:
        out.write_text(json.dumps(results, indent=2))

    sections = [("sac", sac_ours, sac_sb3, sac_steps), ("ppo", ppo_ours, ppo_sb3, ppo_steps),
                ("dqn", dqn_ours, dqn_sb3, dqn_steps),
                ("td3", _td3_ours(True), _td3_sb3(True), td3_steps),
                ("ddpg", _td3_ours(False), _td3_sb3(False), td3_steps)]
    for name, ours, sb3, steps in sections:
        if args.only and name not in args.only:
            continue
        for k, seed in enumerate(seeds):
            order = [("ours", ours), ("sb3", sb3)]
            if k % 2 == 1:
                order.reverse()
            row = {"seed": seed}
            for lib, fn in order:
                r = fn(seed, steps)
                row[lib] = r
                print(f"[{name}] seed {seed} {lib}: eval {r['eval_mean']:.1f}, "
                      f"{r['steps_per_s']:.1f} steps/s ({r['wall_s']:.0f} s)", flush=True)
            row["speed_ratio"] = row["ours"]["steps_per_s"] / row["sb3"]["steps_per_s"]
            results[name].append(row)
            save()
    results["machine"]["loadavg_end"] = os.getloadavg()
    summary = {}
    for name in SECTIONS:
        rows = results[name]
        if not rows:
            continue
        summary[name] = {
            "ours_eval_median": statistics.median(r["ours"]["eval_mean"] for r in rows),
            "sb3_eval_median": statistics.median(r["sb3"]["eval_mean"] for r in rows),
            "ours_steps_per_s_median": statistics.median(r["ours"]["steps_per_s"] for r in rows),
            "sb3_steps_per_s_median": statistics.median(r["sb3"]["steps_per_s"] for r in rows),
            "speed_ratio_median": statistics.median(r["speed_ratio"] for r in rows),
        }
    results["summary"] = summary
    save()
    print()
    print("| benchmark | seed | ours eval | SB3 eval | ours steps/s | SB3 steps/s | ratio |")
    print("|---|---|---|---|---|---|---|")
    for name in SECTIONS:
        for r in results[name]:
            print(f"| {name} | {r['seed']} | {r['ours']['eval_mean']:.1f} | "
                  f"{r['sb3']['eval_mean']:.1f} | {r['ours']['steps_per_s']:.1f} | "
                  f"{r['sb3']['steps_per_s']:.1f} | {r['speed_ratio']:.2f} |")
        if name in summary:
            s = summary[name]
            print(f"| {name} | median | {s['ours_eval_median']:.1f} | {s['sb3_eval_median']:.1f}"
                  f" | {s['ours_steps_per_s_median']:.1f} | {s['sb3_steps_per_s_median']:.1f} |"
                  f" {s['speed_ratio_median']:.2f} |")
    print(f"\nwritten: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
