"""Policy evaluation on a gymnasium env: mean return over whole episodes."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["evaluate_policy"]


def evaluate_policy(act: Callable[[np.ndarray], Any], env: str | gym.Env, n_episodes: int = 10,
                    seed: int | None = None) -> list[float]:
    """Undiscounted returns of ``n_episodes`` episodes with ``act(obs (O,)) -> action``.

    ``env``: an id (made and closed here) or an ``Env``. Episode ``i`` is reset with
    ``seed + i`` when ``seed`` is given, so two policies can be compared on the same starts.
    """
    if not isinstance(n_episodes, int) or n_episodes < 1:
        raise ValueError(f"n_episodes: expected an int >= 1, got {n_episodes!r}")
    own = isinstance(env, str)
    e = gym.make(env) if own else env
    returns = []
    try:
        for i in range(n_episodes):
            obs, _ = e.reset(seed=None if seed is None else seed + i)
            done, total = False, 0.0
            while not done:
                obs, r, term, trunc, _ = e.step(act(obs))
                total += float(r)
                done = bool(term or trunc)
            returns.append(total)
    finally:
        if own:
            e.close()
    return returns
