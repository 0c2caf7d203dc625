"""Small shared helpers of the off-policy trainers (argument checks, env construction)."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["check_int", "check_float", "make_env"]


def check_int(name: str, v: Any, minimum: int = 1) -> int:
    """``v`` as an int >= ``minimum`` (bools refused), else ``ValueError`` naming ``name``."""
    if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < minimum:
        raise ValueError(f"{name}: expected an int >= {minimum}, got {v!r}")
    return int(v)


def check_float(name: str, v: Any, lo: float = 0.0, hi: float = math.inf, *,
                lo_open: bool = False, hi_open: bool = False) -> float:
    """``v`` as a finite float in ``[lo, hi]`` (``lo_open``/``hi_open``: exclusive ends)."""
    try:
        f = float(v)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a number, got {v!r}") from exc
    if (not math.isfinite(f) or f < lo or f > hi or (lo_open and f == lo)
            or (hi_open and f == hi)):
        lb, rb = "(" if lo_open else "[", ")" if hi_open else "]"
        raise ValueError(f"{name}: expected a value in {lb}{lo}, {hi}{rb}, got {v!r}")
    return f


def make_env(env: Any) -> gym.Env:
    """An ``Env`` from an id, a zero-argument factory or an ``Env`` instance."""
    if isinstance(env, str):
        return gym.make(env)
    if not isinstance(env, gym.Env) and callable(env):
        env = env()
    if not isinstance(env, gym.Env):
        raise ValueError(f"env: expected an id, a factory or an Env, got {env!r}")
    return env
