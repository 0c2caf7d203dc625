"""Hindsight experience replay (Andrychowicz et al., "Hindsight Experience Replay",
NeurIPS 2017, arXiv:1707.01495) for goal-conditioned off-policy learners (SAC, DDPG/TD3).

Observations are flat and hold the desired goal at the index range ``goal = (start,
stop)`` (``obs[start:stop]``, the same in ``next_obs``), so every learner of this package
reads a goal-conditioned observation without change. ``achieved_goals[t]`` is the goal
the agent achieved AFTER step ``t`` (read from ``next_obs``/``info`` by the caller).

Relabelling one episode of ``T`` transitions (``her_relabel``), ``k`` new transitions per
transition ``t``, each with a goal ``g'`` chosen by the strategy:

- ``"future"``: ``g' = achieved_goals[t']``, ``t'`` uniform in ``{t, ..., T-1}``;
- ``"final"``: ``g' = achieved_goals[T-1]``;
- ``"episode"``: ``t'`` uniform in ``{0, ..., T-1}``;

then ``obs[t]`` and ``next_obs[t]`` with the goal part replaced by ``g'``, the same
action, ``reward = reward_fn(achieved_goals[t], g')`` and ``terminated =
done_fn(achieved_goals[t], g')`` (or the original flag when ``done_fn`` is ``None``).
``reward_fn``/``done_fn`` are vectorised: ``(M, G), (M, G) -> (M,)``.

``HindsightRelabeler`` wraps a (1-step) ``ReplayBuffer``: ``add`` stores each real
transition at once and keeps the episode; at the episode's end (terminated or truncated)
the ``k * T`` relabelled transitions are added too. This is the offline ("at episode end")
form of the paper's replay with ``k`` extra goals per transition (SB3's ``HerReplayBuffer``
relabels at sampling time instead, with ``her_ratio = k / (k + 1)``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ._util import check_int
from .buffers import ReplayBuffer, _np_generator

__all__ = ["goal_indices", "her_relabel", "HindsightRelabeler", "STRATEGIES"]

GoalFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
STRATEGIES = ("future", "final", "episode")


def _goal_range(goal: tuple[int, int], obs_dim: int) -> tuple[int, int]:
    try:
        start, stop = (int(v) for v in goal)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"goal: expected (start, stop), got {goal!r}") from exc
    if not 0 <= start < stop <= obs_dim:
        raise ValueError(f"goal: expected 0 <= start < stop <= {obs_dim}, got {goal!r}")
    return start, stop


def goal_indices(T: int, k: int, strategy: str = "future",
                 rng: np.random.Generator | int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The draws of ``her_relabel`` alone: ``source (k T,)`` (``t = 0, 0, ..., 1, 1, ...``,
    ``k`` each) and ``goal_index (k T,)`` (``t'`` by the strategy) for an episode (or any
    stretch) of ``T >= 1`` transitions. For learners that build the relabelled transitions
    themselves (e.g. goals in another frame, n-step windows: ``agents.ph_drl``)."""
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy: expected one of {STRATEGIES}, got {strategy!r}")
    T, k = check_int("T", T), check_int("k", k)
    gen = _np_generator(rng)
    src = np.repeat(np.arange(T), k)
    if strategy == "future":
        gi = src + np.floor(gen.random(src.size) * (T - src)).astype(np.int64)
    elif strategy == "final":
        gi = np.full(src.size, T - 1, dtype=np.int64)
    else:
        gi = gen.integers(0, T, size=src.size)
    return src, gi


def her_relabel(obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray,
                terminated: np.ndarray, achieved_goals: np.ndarray, *, goal: tuple[int, int],
                reward_fn: GoalFn, k: int = 4, strategy: str = "future",
                done_fn: GoalFn | None = None,
                rng: np.random.Generator | int | None = None) -> dict[str, np.ndarray]:
    """The ``k * T`` relabelled transitions of one episode (see the module docstring).

    ``obs``/``next_obs (T, O)``, ``actions (T, *A)``, ``terminated (T,)``,
    ``achieved_goals (T, G)`` with ``G = stop - start``. Returns a dict with ``obs``,
    ``actions``, ``rewards``, ``next_obs``, ``terminated``, ``goals (k T, G)`` and
    ``source (k T,)`` (the transition index ``t`` and ``goal_index`` ``t'``), rows ordered
    ``t = 0, 0, ..., 1, 1, ...`` (``k`` per transition).
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy: expected one of {STRATEGIES}, got {strategy!r}")
    k = check_int("k", k)
    obs = np.asarray(obs, dtype=np.float32)
    next_obs = np.asarray(next_obs, dtype=np.float32)
    if obs.ndim != 2 or next_obs.shape != obs.shape:
        raise ValueError(f"obs/next_obs: expected equal (T, O) shapes, got {obs.shape}, "
                         f"{next_obs.shape}")
    T, O = obs.shape
    start, stop = _goal_range(goal, O)
    ag = np.asarray(achieved_goals, dtype=np.float32)
    if ag.shape != (T, stop - start):
        raise ValueError(f"achieved_goals: expected shape {(T, stop - start)}, got {ag.shape}")
    actions = np.asarray(actions, dtype=np.float32)
    term = np.asarray(terminated, dtype=np.float32).reshape(-1)
    if actions.shape[0] != T or term.shape[0] != T:
        raise ValueError(f"actions/terminated: expected {T} rows")
    src, gi = goal_indices(T, k, strategy, _np_generator(rng))
    g = ag[gi]
    o, no = obs[src].copy(), next_obs[src].copy()
    o[:, start:stop] = g
    no[:, start:stop] = g
    r = np.asarray(reward_fn(ag[src], g), dtype=np.float32).reshape(-1)
    if r.shape != (src.size,):
        raise ValueError(f"reward_fn: expected {src.size} rewards, got shape {r.shape}")
    d = term[src] if done_fn is None else np.asarray(done_fn(ag[src], g),
                                                     dtype=np.float32).reshape(-1)
    return {"obs": o, "actions": actions[src], "rewards": r, "next_obs": no, "terminated": d,
            "goals": g, "source": src, "goal_index": gi}


class HindsightRelabeler:
    """Adds real transitions to ``buffer`` and, at each episode end, their hindsight copies.

    Args:
        buffer: a ``ReplayBuffer`` (or prioritised) with ``n_step=1`` and no extras.
        goal: ``(start, stop)`` of the desired goal inside the flat observation.
        reward_fn, done_fn, k, strategy: as in ``her_relabel`` (paper: k = 4, "future").
        seed: int or numpy generator of the goal draws.
    """

    def __init__(self, buffer: ReplayBuffer, goal: tuple[int, int], reward_fn: GoalFn, *,
                 k: int = 4, strategy: str = "future", done_fn: GoalFn | None = None,
                 seed: int | np.random.Generator | None = None) -> None:
        if buffer.n_step != 1:
            raise ValueError("buffer: hindsight relabelling needs a 1-step buffer")
        if buffer.extra_shapes:
            raise ValueError("buffer: extras are not relabelled; use a buffer without extras")
        if len(buffer.obs_shape) != 1:
            raise ValueError("buffer: expected flat observations")
        if strategy not in STRATEGIES:
            raise ValueError(f"strategy: expected one of {STRATEGIES}, got {strategy!r}")
        self.buffer = buffer
        self.goal = _goal_range(goal, buffer.obs_shape[0])
        self.reward_fn, self.done_fn = reward_fn, done_fn
        self.k = check_int("k", k)
        self.strategy = strategy
        self.rng = _np_generator(seed)
        self._episode: list[tuple[Any, ...]] = []

    def add(self, obs, action, reward, next_obs, terminated, truncated, achieved_goal) -> None:
        """One real transition (``achieved_goal``: achieved after it, ``(G,)``); the episode
        is relabelled and flushed when ``terminated or truncated``."""
        self.buffer.add(obs, action, reward, next_obs, terminated)
        self._episode.append((np.asarray(obs, np.float32), np.asarray(action, np.float32),
                              np.asarray(next_obs, np.float32), float(terminated),
                              np.asarray(achieved_goal, np.float32).reshape(-1)))
        if terminated or truncated:
            self.end_episode()

    def end_episode(self) -> None:
        """Relabels and adds the stored episode (no-op when empty)."""
        if not self._episode:
            return
        o, a, no, d, ag = (np.stack(x) for x in zip(*self._episode))
        self._episode = []
        rel = her_relabel(o, a, no, d, ag, goal=self.goal, reward_fn=self.reward_fn, k=self.k,
                          strategy=self.strategy, done_fn=self.done_fn, rng=self.rng)
        self.buffer.add(rel["obs"], rel["actions"], rel["rewards"], rel["next_obs"],
                        rel["terminated"])
