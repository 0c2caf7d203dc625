"""The training loop shared by every method: :func:`train`.

``train(config)`` seeds everything, builds the method with an environment factory, calls
``method.train_step()`` until ``config.total_steps`` environment steps, evaluates the
method's deterministic controller on the first ``eval_episodes`` validation episodes every
``eval_every`` steps (for ``best.pt``), checkpoints every ``checkpoint_every`` steps (and
at every evaluation), and logs ``progress.csv``, ``eval.csv`` and TensorBoard events. The
run folder holds::

    config.json  manifest.json  last.pt  best.pt  progress.csv  eval.csv  tb/events.out.tfevents.*
    results.json (at the end)
    checkpoints/step_<step>.pt (every validated state; with ``keep_checkpoints``)

Resume (``resume=True``) loads ``last.pt`` (checking method, spaces and config hash),
restores the method's state and continues; rows and events logged after that checkpoint
are dropped, so an interrupted run (even by SIGKILL) loses at most one checkpoint
interval. What is bitwise on resume: the method's own state (weights, optimiser,
counters, and the torch / Python / numpy random streams it saved). What is not:
environments cannot be snapshotted mid-episode, so the episodes in progress at the
checkpoint restart from a fresh reset; methods whose updates depend on experience
therefore diverge from the uninterrupted run (a resumed run is still reproducible: the
same checkpoint gives the same continuation).
"""

from __future__ import annotations

import dataclasses
import math
import random
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import torch

from .._io import atomic_write_json
from .checkpoint import CheckpointManager
from .config import TrainConfig, resolve_device
from .logging import CsvLogger, TensorBoardWriter
from ..agents import Agent, EnvFactory, get_agent
from .progress import ProgressBar

__all__ = ["EVAL_COLUMNS", "RunResult", "env_signature", "evaluate_method", "make_env_factory",
           "seed_everything", "train"]

#: Metrics of ``eval.csv`` (and the TensorBoard ``val/`` tags).
EVAL_COLUMNS = ("SR", "CR", "SVR", "APL", "ANT", "EC", "SSI", "CTS", "mean_return", "mean_cost")


@dataclasses.dataclass
class RunResult:
    """What :func:`train` returns (also written to ``results.json``)."""

    run_dir: Path
    method: str
    steps: int
    resumed_from: int | None
    last_checkpoint: Path
    best_checkpoint: Path | None
    best_step: int | None
    best_metrics: dict[str, Any] | None
    final_metrics: dict[str, Any] | None
    wall_time: float

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        for k in ("run_dir", "last_checkpoint", "best_checkpoint"):
            d[k] = None if d[k] is None else str(d[k])
        return d


def make_env_factory(config: TrainConfig) -> EnvFactory:
    """``env_factory(split="train", **kwargs)`` building the run's NavigationEnv."""
    from ..envs.navigation import NavigationEnv

    def env_factory(split: str = "train", **kwargs: Any) -> NavigationEnv:
        return NavigationEnv(config.benchmark, split=split, task=config.task, dynamics=config.dynamics,
                             **{**config.env, **kwargs})

    return env_factory


def env_signature(env: Any) -> dict[str, Any]:
    """What a checkpoint must agree on with the run: observation size and action space."""
    from gymnasium import spaces

    a = env.action_space
    if isinstance(a, spaces.Box):
        action = f"box{list(a.shape)}"
    elif isinstance(a, spaces.Dict):
        action = "dict(" + ",".join(
            f"{k}:{'discrete' + str(s.n) if isinstance(s, spaces.Discrete) else 'box' + str(list(s.shape))}"
            for k, s in a.spaces.items()) + ")"
    else:
        action = repr(a)
    base = getattr(env, "unwrapped", env)
    layout = {k: [int(s.start), int(s.stop)] for k, s in getattr(base, "obs_layout", {}).items()}
    return {"obs_dim": int(np.prod(env.observation_space.shape)), "action": action, "obs_layout": layout}


def seed_everything(seed: int) -> None:
    """Seeds Python's ``random``, numpy's legacy global generator and torch (CPU and CUDA).
    Methods should draw from their own ``np.random.default_rng(seed)`` generators."""
    random.seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 - for third-party code that uses the global state
    torch.manual_seed(seed)


def _eval_env_kwargs(config: TrainConfig) -> dict[str, Any]:
    # ``episodes`` restricts the training ids; evaluation always uses the split's fixed set.
    return {k: v for k, v in config.env.items() if k != "episodes"}


def evaluate_method(method: Agent, config: TrainConfig, *, split: str = "val", episodes: int | None = None,
                    seed: int | None = None) -> tuple[dict[str, float], list[Any]]:
    """Runs the agent's deterministic policy on the first ``episodes`` (default ``eval_episodes``)
    episodes of ``split``; returns ``(compute_metrics(logs), logs)``."""
    from ..evaluation import evaluate
    from ..metrics import compute_metrics

    # validation stops an episode early once the goal distance has not improved for 60 s
    logs = evaluate(method, config.benchmark, split=split, stall_steps=1200 if split == "val" else None,
                    episodes=config.eval_episodes if episodes is None else episodes,
                    seed=config.seed if seed is None else seed, dynamics=config.dynamics, task=config.task,
                    **_eval_env_kwargs(config))
    return compute_metrics(logs), logs


def _scalars(d: Mapping[str, Any]) -> dict[str, float]:
    out = {}
    for k, v in d.items():
        if isinstance(v, (int, float, np.number)) and not isinstance(v, bool):
            out[str(k)] = float(v)
        elif isinstance(v, torch.Tensor) and v.numel() == 1:
            out[str(k)] = float(v.item())
    return out


def train(config: TrainConfig, *, resume: bool = False, progress: bool = True,
          command: Sequence[str] | None = None, stream: TextIO | None = None,
          keep_checkpoints: bool = False) -> RunResult:
    """Trains ``config.method`` (see the module docstring).

    Args:
        config: a validated configuration (:func:`cdhssrl.training.load_config`).
        resume: continue from ``<run_dir>/last.pt`` (a new run if there is none).
        progress: show the progress bar (stderr, or ``stream``).
        command: the command line recorded in the manifest (default ``sys.argv``).
        keep_checkpoints: also keep the state of every validation as
            ``checkpoints/step_<step>.pt`` (for a test-split learning curve after training;
            not part of the configuration: it changes no result).

    Raises:
        ValueError: a bad configuration, a run folder that already holds a checkpoint
            (without ``resume``), or a checkpoint that does not match the run.
    """
    if not isinstance(config, TrainConfig):
        raise TypeError(f"config: expected a TrainConfig, got {type(config).__name__}")
    config.validate()
    device = resolve_device(config.device)
    run_dir = config.run_dir()
    out = stream if stream is not None else sys.stderr
    last = run_dir / "last.pt"
    if last.exists() and not resume:
        raise ValueError(f"out: {run_dir} already holds a run (last.pt); pass --resume to continue it "
                         "or choose another --out")
    if resume and not last.exists():
        if progress:
            print(f"resume: no checkpoint in {run_dir}; starting a new run", file=out)
        resume = False
    if not resume:
        # Leftovers of a run killed before its first checkpoint.
        for name in ("progress.csv", "eval.csv", "best.pt", "results.json"):
            (run_dir / name).unlink(missing_ok=True)
        for f in (run_dir / "tb").glob("events.out.tfevents.*"):
            f.unlink()

    env_factory = make_env_factory(config)
    seed_everything(config.seed)
    cls = get_agent(config.method)
    method = cls(config, env_factory, device)
    # after the agent: it may set the env options it needs (mode_control, planner) in config.env
    probe = env_factory("val")
    signature = env_signature(probe)
    probe.close()
    ckpt = CheckpointManager(run_dir, method=config.method, config=config, signature=signature, command=command,
                             keep_evaluated=keep_checkpoints)
    resumed_from: int | None = None
    runner_state: dict[str, Any] = {}
    t_start = time.monotonic()
    csv_p = csv_e = tb = None
    bar: ProgressBar | None = None
    try:
        if resume:
            payload = ckpt.load(last)
            method.load_state_dict(payload["state"])
            resumed_from = int(payload["step"])
            if method.env_steps != resumed_from:
                raise RuntimeError(f"{config.method}: load_state_dict restored env_steps {method.env_steps}, "
                                   f"the checkpoint is at step {resumed_from}")
            runner_state = dict(payload.get("runner") or {})
        run_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_json(run_dir / "config.json", config.to_dict())
        rs = resumed_from
        csv_p = CsvLogger(run_dir / "progress.csv", resume_step=rs if rs is not None else None, extra="ignore")
        csv_e = CsvLogger(run_dir / "eval.csv", resume_step=rs if rs is not None else None, extra="ignore")
        tb = TensorBoardWriter(run_dir / "tb", resume_step=rs)
        elapsed0 = float(runner_state.get("elapsed", 0.0))
        last_eval_step = runner_state.get("last_eval_step")
        last_eval_step = None if last_eval_step is None else int(last_eval_step)
        step = method.env_steps
        total = config.total_steps if method.trainable else step
        bar = ProgressBar(max(total, step), start=step, stream=out, enabled=progress,
                          label=f"train {config.method}")
        last_saved = resumed_from
        final_metrics: dict[str, Any] | None = None

        def elapsed() -> float:
            return elapsed0 + time.monotonic() - t_start

        def runner_dict() -> dict[str, Any]:
            return {"elapsed": elapsed(), "last_eval_step": last_eval_step}

        def do_eval(step: int) -> dict[str, float]:
            nonlocal last_eval_step, final_metrics
            m, _ = evaluate_method(method, config)
            last_eval_step = step
            vals = {f"val/{k}": float(m[k]) for k in EVAL_COLUMNS}
            csv_e.log({"step": step, "time": round(elapsed(), 3), "episodes": m["n_episodes"],
                       **{k: m[k] for k in EVAL_COLUMNS}})
            tb.add_scalars(step, vals)
            final_metrics = vals
            bar.message(f"eval @ {step}: " + "  ".join(
                f"{k} {m[k]:.3f}" for k in ("SR", "CR", "SVR", "SSI", "mean_return") if math.isfinite(m[k])))
            return vals

        def save(step: int, metrics: Mapping[str, Any] | None) -> None:
            nonlocal last_saved
            ckpt.save(method.state_dict(), step, metrics, runner=runner_dict())
            last_saved = step

        def next_multiple(step: int, every: int) -> int:
            return (step // every + 1) * every

        next_log = next_multiple(step, config.log_every)
        next_eval = next_multiple(step, config.eval_every)
        next_ckpt = next_multiple(step, config.checkpoint_every)
        def on_step(agent: Agent, stats: Mapping[str, Any]) -> None:
            nonlocal step, next_log, next_eval, next_ckpt
            step = agent.env_steps
            ep = agent.episode_stats()
            bar.update(step, ep)
            if step >= next_log:
                row = {"step": step, "time": round(elapsed(), 3),
                       "steps_per_s": round((step - (resumed_from or 0)) / max(time.monotonic() - t_start, 1e-9), 2),
                       "ep_return": ep.get("return"), "ep_success": ep.get("success"),
                       "ep_switch_rate": ep.get("switch_rate"), "episodes": ep.get("episodes"),
                       **{f"train/{k}": v for k, v in _scalars(stats).items()}}
                csv_p.log(row)
                tb.add_scalars(step, {f"episode/{k}": v for k, v in _scalars(ep).items()}
                               | {f"train/{k}": v for k, v in _scalars(stats).items()})
                next_log = next_multiple(step, config.log_every)
            metrics = None
            if step >= next_eval:
                metrics = do_eval(step)
                next_eval = next_multiple(step, config.eval_every)
            if metrics is not None or step >= next_ckpt:
                save(step, metrics)
                next_ckpt = next_multiple(step, config.checkpoint_every)

        try:
            if method.trainable and step < total:
                method.learn(total, callback=on_step)
                step = method.env_steps
        except KeyboardInterrupt:
            if last_saved != step:
                save(step, None)
                bar.message(f"interrupted: saved {ckpt.last_path} at step {step}; resume with --resume")
            raise
        if last_eval_step != step:
            save(step, do_eval(step))
        elif last_saved != step:
            save(step, None)
        bar.close(method.episode_stats())
        best = ckpt.best
        result = RunResult(
            run_dir=run_dir, method=config.method, steps=step, resumed_from=resumed_from,
            last_checkpoint=ckpt.last_path, best_checkpoint=ckpt.best_path if ckpt.best_path.exists() else None,
            best_step=None if best is None else int(best["step"]),
            best_metrics=None if best is None else dict(best["metrics"]),
            final_metrics=final_metrics if final_metrics is not None else
            (ckpt.history[-1] if ckpt.history else None), wall_time=elapsed())
        from .checkpoint import _json_safe

        atomic_write_json(run_dir / "results.json", _json_safe(result.to_dict()))
        return result
    finally:
        for h in (csv_p, csv_e, tb):
            if h is not None:
                h.close()
        method.close()
