"""Vectorised collection shared by CD-HSSRL and the flat baselines.

- :func:`make_train_vec`: the training vector environment of a run (``make_vec`` with the
  run's benchmark, task, dynamics and ``env`` section; the training episode limit and the
  random starts of the agent's configuration; optionally wrapped in
  :class:`~cdhssrl.safety.SafetyProjectionVec`). CD-HSSRL and every baseline build their
  environments through it.
- :class:`NStepWriter`: ``n``-step transitions of all members into one replay buffer, in
  one write per vector step (discount ``gamma^k``, folded short at an episode end; a time
  limit is not a termination). Extra per-transition fields (option one-hots, safety rows,
  goals) travel with the state they belong to.
- :class:`StepBatch` and :func:`real_next_obs`: one vector step's results with the true
  last observation of members whose episode ended (``SAME_STEP`` autoreset puts the next
  episode's first observation in ``obs``).
"""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["NStepWriter", "StepBatch", "field", "make_train_vec", "real_next_obs"]


def field(infos: Mapping[str, Any], key: str, n: int, default: float = 0.0) -> np.ndarray:
    """``infos[key]`` as an array over the ``n`` members (``default`` where absent)."""
    v = infos.get(key)
    return np.full(n, default) if v is None else np.asarray(v)


def real_next_obs(next_obs: np.ndarray, done: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
    """``next_obs`` with the members whose episode ended replaced by their last observation."""
    if not np.any(done):
        return next_obs
    out = next_obs.copy()
    for i in np.flatnonzero(done):
        out[i] = infos["final_obs"][i]
    return out


@dataclasses.dataclass
class StepBatch:
    """One vector step: ``obs`` before it, ``action`` given, ``a_exec`` the commands that
    ran (``(N, 2)``), rewards, termination flags, ``next_obs`` (the next episode's first
    observation where one ended), ``real_next`` (the true last observation there) and the
    step's ``infos``."""

    obs: np.ndarray
    action: Any
    a_exec: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    next_obs: np.ndarray
    real_next: np.ndarray
    infos: dict[str, Any]

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


def make_train_vec(config: Any, num_envs: int, *, threads: int = 1, train_max_steps: int | None = None,
                   random_start: float = 0.0, random_start_yaw: float = 0.0, projection: bool = False, wrap: bool | None = None,
                   lambda_safe: float = 1.0, rows_kept: int = 0, risk_tau: float | None = None) -> Any:
    """The training vector environment of a run (see the module docstring).

    Args:
        config: the run's :class:`~cdhssrl.training.TrainConfig`.
        num_envs, threads: members and native worker threads.
        train_max_steps: training episodes end at the shorter of this and the run's
            ``env.max_steps`` (None: the run's limit).
        random_start: the probability of a random start along the plan, unless the run's
            ``env`` section sets it.
        random_start_yaw: a random start's heading spread (rad), unless the run's ``env``
            section sets it.
        projection: execute the safety projection of the commands (``SafetyProjectionVec``).
        wrap: wrap in ``SafetyProjectionVec`` (default: ``projection``); with
            ``projection=False`` it passes the commands through, still reporting rows and risk.
        lambda_safe, rows_kept: the wrapper's arguments.
        risk_tau: also report the per-step risk of the raw command (``RiskModel(tau)``).
    """
    from ..envs import make_vec

    kw: dict[str, Any] = {"task": config.task, "dynamics": config.dynamics, **config.env}
    if train_max_steps is not None:  # the shorter of the two limits
        kw["max_steps"] = min(int(train_max_steps), int(kw.get("max_steps") or train_max_steps))
    kw.setdefault("random_start", float(random_start))
    if random_start_yaw:
        kw.setdefault("random_start_yaw", float(random_start_yaw))
    venv = make_vec(config.benchmark, int(num_envs), threads=int(threads), split="train", **kw)
    if not (projection if wrap is None else wrap):
        return venv
    from ..safety import RiskModel, SafetyProjectionVec

    risk = RiskModel(tau=risk_tau) if risk_tau is not None else None
    return SafetyProjectionVec(venv, lambda_safe=lambda_safe, rows_kept=int(rows_kept), risk=risk,
                               enabled=bool(projection))


class NStepWriter:
    """``n``-step transitions of ``n_envs`` members into ``buffer`` (a
    :class:`~cdhssrl.rl.ReplayBuffer`), one buffer write per vector step.

    It holds the last (up to) ``n_step`` steps of every member; an entry is emitted when it
    has ``n_step`` rewards after it, or when its member's episode ends (then every entry
    still pending, each with the rewards up to the end). ``extras`` given to :meth:`add`
    are per-member arrays of the state's extra fields (stored with the entry's state);
    ``next_extras`` those of the state the transition ends in (taken at emission).
    """

    def __init__(self, buffer: Any, n_envs: int, n_step: int, gamma: float) -> None:
        if n_step < 1:
            raise ValueError(f"n_step: expected an integer >= 1, got {n_step!r}")
        self.buffer = buffer
        self.n = int(n_envs)
        self.n_step = int(n_step)
        self.gamma = float(gamma)
        self._hist: deque[dict[str, Any]] = deque()

    def clear(self) -> None:
        """Drops pending entries (the episodes in progress restart)."""
        self._hist.clear()

    def add(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray, real_next: np.ndarray,
            terminated: np.ndarray, done: np.ndarray, extras: Mapping[str, np.ndarray] | None = None,
            next_extras: Mapping[str, np.ndarray] | None = None) -> int:
        """Records one vector step; returns the number of transitions written."""
        hist, n_step, g = self._hist, self.n_step, self.gamma
        hist.append({"obs": obs, "a": action, "r": np.asarray(reward, dtype=np.float64),
                     "ex": dict(extras or {}), "alive": np.ones(self.n, dtype=bool)})
        L = len(hist)
        r = np.stack([h["r"] for h in hist])  # (L, N)
        alive = np.stack([h["alive"] for h in hist])
        ret = np.zeros_like(r)
        acc = np.zeros(self.n)
        for j in range(L - 1, -1, -1):  # ret[j] = sum_{m >= j} g^(m - j) r[m]
            acc = r[j] + g * acc
            ret[j] = acc
        emit = alive & done[None, :]
        if L == n_step:
            emit[0] |= alive[0]
        js, ids = np.nonzero(emit)
        if js.size == 0:
            if L == n_step:
                hist.popleft()
            return 0
        ex: dict[str, Any] = {k: np.stack([hist[j]["ex"][k][i] for j, i in zip(js, ids)]) for k in hist[-1]["ex"]}
        for k, v in (next_extras or {}).items():
            ex[k] = np.asarray(v)[ids]
        self.buffer.add(np.stack([hist[j]["obs"][i] for j, i in zip(js, ids)]),
                        np.stack([hist[j]["a"][i] for j, i in zip(js, ids)]),
                        ret[js, ids], real_next[ids], (terminated[ids] & done[ids]).astype(np.float32), extras=ex,
                        discount=np.power(g, (L - js)).astype(np.float32))
        for j, i in zip(js, ids):
            hist[j]["alive"][i] = False
        if L == n_step:
            hist.popleft()
        return int(js.size)
