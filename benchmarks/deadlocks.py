"""Deadlocks at the safety projection: a trained checkpoint with and without the deadlock rule.

A *deadlock* is a stretch of at least ``--window`` seconds (default 2 s) in which the
projection cancels the agent's command (``|a_safe - a_raw| > 0.3``) while the robot barely
moves (forward speed below 0.05 m/s): the raw command pushes into a constraint and the
projection holds it. On the same test episodes the checkpoint runs twice: as trained
(``deadlock_steps`` from its configuration: the option ends and ``pi_H`` chooses again) and
with the rule off (``deadlock_steps = None``: the first version's behaviour). Printed per
setting: episodes with a deadlock, deadlocked episodes that failed, SR.

Usage::

    python benchmarks/deadlocks.py runs/quick9/cdhssrl/seed0/best.pt --episodes 100
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path



def run(agent, episodes: int, window_steps: int, seed: int) -> dict:
    from cdhssrl.envs import NavigationEnv
    from cdhssrl.evaluation import _episode_seed, episode_ids

    cfg = agent.config
    base = NavigationEnv(cfg.benchmark, dynamics=cfg.dynamics, split="test", task=cfg.task,
                         **{k: v for k, v in cfg.env.items() if k != "episodes"})
    env = agent.wrap_env(base)
    dead, dead_failed, success = 0, 0, 0
    for ep in episode_ids(cfg.benchmark, "test")[:episodes]:
        obs, info = env.reset(seed=_episode_seed(seed, int(ep)), options={"episode": int(ep)})
        state, run_len, had = None, 0, False
        while True:
            action, state = agent.predict(obs, info, state, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            corr = float((info.get("safety") or {}).get("correction", 0.0))
            u = float(obs[base.obs_layout["body_velocity"]][0]) * base.robot_params.track_speed_max
            run_len = run_len + 1 if corr > 0.3 and abs(u) < 0.05 else 0
            had |= run_len >= window_steps
            if term or trunc:
                break
        ok = bool(info["is_success"])
        success += ok
        dead += had
        dead_failed += had and not ok
    env.close()
    return {"episodes": episodes, "deadlocked": dead, "deadlocked_failed": dead_failed, "SR": success / episodes}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--window", type=float, default=2.0, help="seconds of cancelled commands (default 2)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    from cdhssrl.training import load_agent

    agent = load_agent(args.checkpoint)
    if not getattr(agent, "flags", {}).get("projection", False):
        ap.error("the checkpoint's method does not act through the projection")
    steps = int(round(args.window / 0.05))
    rows = {}
    for name, dl in (("with deadlock rule", agent.hp.deadlock_steps), ("without (deadlock_steps=None)", None)):
        agent.hp = dataclasses.replace(agent.hp, deadlock_steps=dl)
        r = run(agent, args.episodes, steps, args.seed)
        rows[name] = r
        print(f"{name:>30}: deadlocked episodes {r['deadlocked']}/{r['episodes']} "
              f"({r['deadlocked_failed']} of them failed), SR {r['SR']:.2f}", flush=True)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"checkpoint": args.checkpoint, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
