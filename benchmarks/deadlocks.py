"""Deadlocks and stalls: a trained checkpoint with and without the deadlock rule.

A *projection deadlock* is a stretch of at least ``--window`` seconds (default 2 s) in
which the projection cancels the agent's command (``|a_safe - a_raw| > 0.3``) while the
robot barely moves (forward speed below 0.05 m/s): the raw command pushes into a
constraint and the projection holds it. A *stall at the end* is a failed episode whose last
10 s brought no progress along the plan (summed ``info["progress_time"]`` below 0.1 s):
the robot was stuck when time ran out, whatever held it (the projection, or a bank its
mode cannot climb). On the same test episodes the checkpoint runs three times: with the
rule of its configuration (``deadlock_steps``: after that many steps without progress in
the option's own mode the option ends, the next excludes it and is held) followed by the
randomised back-up (``deadlock_random``: one random reverse command for
``deadlock_explore`` steps), with the rule followed by the policy's own samples for those
steps (``deadlock_random`` off, the rule before issue #9's back-up), and with the rule off
(``deadlock_steps = None``). Printed per setting: SR, episodes with a projection
deadlock (and how many of them failed), failed episodes that ended stalled, the
terminations.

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
    dead, dead_failed, success, stalled_end = 0, 0, 0, 0
    terms: dict[str, int] = {}
    tail = 200  # 10 s at 20 Hz
    for ep in episode_ids(cfg.benchmark, "test")[:episodes]:
        obs, info = env.reset(seed=_episode_seed(seed, int(ep)), options={"episode": int(ep)})
        state, run_len, had = None, 0, False
        progress: list[float] = []
        while True:
            action, state = agent.predict(obs, info, state, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            corr = float((info.get("safety") or {}).get("correction", 0.0))
            u = float(obs[base.obs_layout["body_velocity"]][0]) * base.robot_params.track_speed_max
            run_len = run_len + 1 if corr > 0.3 and abs(u) < 0.05 else 0
            had |= run_len >= window_steps
            progress.append(float(info.get("progress_time", 0.0)))
            if term or trunc:
                break
        ok = bool(info["is_success"])
        success += ok
        dead += had
        dead_failed += had and not ok
        stalled_end += (not ok) and len(progress) >= tail and sum(progress[-tail:]) < 0.1
        k = str(info.get("termination"))
        terms[k] = terms.get(k, 0) + 1
    env.close()
    return {"episodes": episodes, "deadlocked": dead, "deadlocked_failed": dead_failed, "SR": success / episodes,
            "failed_stalled_at_end": stalled_end, "terminations": terms}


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
    dl0 = agent.hp.deadlock_steps
    settings = (("rule and random back-up", dl0, True), ("rule, policy samples", dl0, False),
                ("without (deadlock_steps=None)", None, False))
    for name, dl, backup in settings:
        agent.hp = dataclasses.replace(agent.hp, deadlock_steps=dl, deadlock_random=backup)
        r = run(agent, args.episodes, steps, args.seed)
        rows[name] = r
        print(f"{name:>31}: SR {r['SR']:.2f}, projection-deadlocked episodes {r['deadlocked']}/{r['episodes']} "
              f"({r['deadlocked_failed']} of them failed), failed and stalled at the end "
              f"{r['failed_stalled_at_end']}, terminations {r['terminations']}", flush=True)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"checkpoint": args.checkpoint, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
