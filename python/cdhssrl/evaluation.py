"""Evaluation of a controller on a benchmark's fixed episode set.

:func:`evaluate` runs a :class:`cdhssrl.controllers.Controller` on the episodes of a
benchmark split, in id order (``options={"episode": id}`` over
:func:`cdhssrl.envs.split_ids`), so every method meets the same episodes; it returns one
:class:`cdhssrl.episodes.EpisodeLog` per episode for :func:`cdhssrl.metrics.compute_metrics`.

Example:
    >>> from cdhssrl.controllers import ReferenceController
    >>> from cdhssrl.metrics import compute_metrics
    >>> logs = evaluate(ReferenceController, "land", episodes=1, dynamics="planar")
    >>> len(logs), compute_metrics(logs)["n_episodes"]
    (1, 1)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .controllers import Controller
from .envs.episodes import BENCHMARKS, POOL_SIZE, SPLITS, split_ids, split_of
from .envs.navigation import NavigationEnv
from .episodes import EpisodeLog

__all__ = ["EVAL_SPLITS", "episode_ids", "evaluate"]

#: Splits :func:`evaluate` accepts: the three of the protocol, and ``"all"`` (every id,
#: for methods that are not trained, e.g. the 50 BARN worlds for a classical controller).
EVAL_SPLITS = (*SPLITS, "all")


def episode_ids(benchmark: str, split: str = "test", world: Any = None) -> np.ndarray:
    """The episode ids of a benchmark split in evaluation order (``"all"``: every id).

    ``world``: the environment's ``world=`` (a user's world has its own pool, e.g. one id
    per world of a BARN npz; :func:`cdhssrl.envs.worlds.split_ids_for`).
    """
    if benchmark not in BENCHMARKS:
        raise ValueError(f"benchmark: unknown benchmark {benchmark!r}; expected one of {', '.join(BENCHMARKS)}")
    if split not in EVAL_SPLITS:
        raise ValueError(f"split: expected one of {', '.join(EVAL_SPLITS)}, got {split!r}")
    if world is not None and not (isinstance(world, str) and world in ("procedural", "sandisland")):
        from types import SimpleNamespace

        from .envs.worlds import parse_world, pool_size, split_ids_for

        opts = SimpleNamespace(benchmark=benchmark, world=parse_world(world, benchmark))
        return np.arange(pool_size(opts)) if split == "all" else split_ids_for(opts, split)
    return np.arange(POOL_SIZE[benchmark]) if split == "all" else split_ids(benchmark, split)


def _episode_seed(seed: int, episode: int) -> int:
    return int(np.random.SeedSequence([int(seed), int(episode)]).generate_state(1)[0])


def evaluate(
    controller_factory: Callable[[], Controller] | Controller | Any,
    benchmark: str,
    *,
    split: str = "test",
    episodes: int | None = 100,
    seed: int = 0,
    dynamics: str = "ode",
    stall_steps: int | None = None,
    **env_kwargs: Any,
) -> list[EpisodeLog]:
    """Runs a controller on the first ``episodes`` episodes of a benchmark split, in id order.

    Args:
        controller_factory: an :class:`~cdhssrl.agents.Agent` (its deterministic
            ``predict(obs, info, state)``, on the environment wrapped by its ``wrap_env``);
            a callable returning a :class:`Controller` (a class such as
            ``ReferenceController``, or ``lambda: ReferenceController(lookahead_max=3)``),
            called once; or a Controller instance.
        benchmark: ``crossdomain`` | ``water`` | ``dynamic_water`` | ``land``.
        split: ``train`` | ``val`` | ``test`` | ``all`` (see :data:`EVAL_SPLITS`).
        episodes: how many episodes of the split (in id order); None for all of them.
        seed: base seed; episode ``k`` resets with a seed derived from ``(seed, k)``, so an
            episode's run does not depend on which episodes ran before it (the seed only
            matters where the environment draws noise, e.g. ``noise_std > 0``).
        dynamics: ``ode`` (default) or ``planar``.
        stall_steps: stop an episode early (a failure, logged as ``time_limit``) when its
            distance to the goal has not come down by 0.5 m below its best for this many
            steps (for validation during training: a stalled policy would otherwise run to
            the 6000-step limit); None (default): every episode runs to its end.
        **env_kwargs: further :class:`~cdhssrl.envs.NavigationEnv` arguments (``task``,
            ``current_speed``, ``noise_std``, ``mode_control``, ``max_steps``, ...).

    Returns:
        One :class:`EpisodeLog` per episode, in id order (``extra["split"]`` names the
        episode's own split).

    Raises:
        ValueError: an unknown benchmark or split, a bad episode count (also: more than
            the split holds), or a bad environment argument.
        TypeError: a factory that is not callable or does not return a Controller, or an
            unknown environment argument.
    """
    ids = episode_ids(benchmark, split, world=env_kwargs.get("world"))
    if episodes is None:
        n = len(ids)
    else:
        if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
            raise ValueError(f"episodes: expected a positive integer or None, got {episodes!r}")
        if episodes > len(ids):
            raise ValueError(f"episodes: the {benchmark} {split} split has {len(ids)} episodes, asked for {episodes}")
        n = int(episodes)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    if stall_steps is not None and (isinstance(stall_steps, bool) or not isinstance(stall_steps, (int, np.integer))
                                    or stall_steps < 1):
        raise ValueError(f"stall_steps: expected None or a positive integer, got {stall_steps!r}")
    from .agents import Agent

    if isinstance(controller_factory, Agent):
        return _evaluate_agent(controller_factory, benchmark, ids[:n], split, seed, dynamics, env_kwargs, stall_steps)
    if isinstance(controller_factory, Controller):
        controller = controller_factory
    elif callable(controller_factory):
        controller = controller_factory()
        if not isinstance(controller, Controller):
            raise TypeError(f"controller_factory: returned {type(controller).__name__}, expected a Controller")
    else:
        raise TypeError("controller_factory: expected a callable or a Controller, got "
                        f"{type(controller_factory).__name__}")
    return _evaluate_agent(_ControllerPolicy(controller), benchmark, ids[:n], split, seed, dynamics, env_kwargs,
                           stall_steps)


class _ControllerPolicy:
    """A :class:`Controller` behind the agent's evaluation interface (bound after each reset)."""

    def __init__(self, controller: Controller) -> None:
        self.controller = controller

    def wrap_env(self, env: Any) -> Any:
        return env

    def bind(self, env: Any) -> None:
        self.controller.reset(env)

    def predict(self, obs: Any, info: Any = None, state: Any = None, deterministic: bool = True) -> tuple[Any, Any]:
        return self.controller.act(obs), None


class _Stall:
    """The early stop of :func:`evaluate` (``stall_steps``)."""

    def __init__(self, steps: int | None) -> None:
        self.steps, self.best, self.since = steps, float("inf"), 0

    def stalled(self, info: Any) -> bool:
        if self.steps is None:
            return False
        d = float(info.get("goal_distance", 0.0))
        if d < self.best - 0.5:
            self.best, self.since = d, 0
        else:
            self.since += 1
        return self.since >= self.steps


def _evaluate_agent(agent: Any, benchmark: str, ids: np.ndarray, split: str, seed: int, dynamics: str,
                    env_kwargs: dict[str, Any], stall_steps: int | None = None) -> list[EpisodeLog]:
    """:func:`evaluate` for an Agent: ``predict(obs, info, state)`` per step, ``state`` None
    at each episode's first step; ``agent.bind(env)`` after each reset (the privileged
    reference only)."""
    base = NavigationEnv(benchmark, dynamics=dynamics, split="test" if split == "all" else split, **env_kwargs)
    env = agent.wrap_env(base)
    logs: list[EpisodeLog] = []
    try:
        for ep in ids:
            obs, info = env.reset(seed=_episode_seed(seed, int(ep)), options={"episode": int(ep)})
            agent.bind(env)
            state = None
            stall = _Stall(stall_steps)
            while True:
                action, state = agent.predict(obs, info, state, deterministic=True)
                obs, _, terminated, truncated, info = env.step(action)
                if terminated or truncated:
                    break
                if stall.stalled(info):
                    info = {"episode_log": env.unwrapped.episode_log()}
                    break
            log = info["episode_log"]
            log.extra["split"] = split_of(int(ep))
            logs.append(log)
    finally:
        env.close()
    return logs
