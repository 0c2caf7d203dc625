"""The shared base of the flat baselines: vectorised collection, the rule-based mode
switch, the optional safety projection and the discrete action adapter.

A flat method (one policy over the command; the environment's rule-based mode switch,
``mode_control="auto"``, picks the physical mode) subclasses :class:`FlatAgent` and
writes only its update rule::

    class MyMethod(FlatAgent):
        config_cls = MyConfig                  # a FlatConfig subclass
        supported_actions = ("discrete",)      # or ("box",), or both

        def act_batch(self, obs, infos):       # (N, O), the step's infos -> (N,) ints or (N, 2)
            ...                                # infos["action_mask"] (N, K) with the adapter
        def observe(self, step):               # a StepBatch: store, update; -> stats
            ...
        def predict(self, obs, info, state, deterministic=True): ...
        def method_state(self) / load_method_state(state): ...

Per :meth:`FlatAgent.train_step`: ``act_batch`` for all ``num_envs`` members at once; a
discrete index becomes its ``(v, omega)`` pair (:class:`~cdhssrl.agents.discrete.DiscreteActions`);
one native vector step (through :class:`~cdhssrl.safety.SafetyProjectionVec` when
``safety_projection``); with the adapter the masks of the pairs the safety rows forbid at
the members' new states go into ``infos["action_mask"]``; finished episodes go to the
tracker; then ``observe`` gets the :class:`~cdhssrl.agents.collection.StepBatch` (with the
true last observations of ended episodes). Replay methods use
:class:`~cdhssrl.agents.collection.NStepWriter` for n-step storage.

In evaluation :meth:`FlatAgent.wrap_env` applies the same wrappers to the single
environment (the projection, and :class:`~cdhssrl.agents.discrete.ActionMaskInfo` for
``info["action_mask"]``), so ``predict(obs, info)`` sees what ``act_batch`` saw.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch

from .base import Agent, AgentConfig, EpisodeTracker, capture_rng, in_range, positive, restore_rng, to_device
from .collection import StepBatch, field, make_train_vec, real_next_obs
from .discrete import ActionMaskInfo, DiscreteActions, RowSource, check_action_kind

__all__ = ["FlatAgent", "FlatConfig", "OffPolicyConfig", "to_device", "updates_due"]


@dataclasses.dataclass
class FlatConfig(AgentConfig):
    """Collection settings shared by the flat baselines (each method adds its own fields).

    ``action_adapter``: ``"none"`` (the Box command) or ``"discrete"`` (the pairs of the
    ``n_v x n_omega`` grid over ``[v_min, 1] x [-1, 1]``, masked by the safety rows with
    tolerance ``mask_tol``). ``safety_projection``: execute the commands through the
    safety projection (off by default: the baselines run as published, without the
    project's safety layer).
    """

    num_envs: int = 16
    env_threads: int = 1
    train_max_steps: int | None = 1500
    random_start: float = 0.5
    gamma: float = 0.995
    action_adapter: str = "none"
    n_v: int = 3
    n_omega: int = 5
    v_min: float = 0.0
    mask_tol: float = 1e-3
    safety_projection: bool = False
    lambda_safe: float = 1.0
    torch_threads: int = 1

    def check(self) -> None:
        w = "agent"
        for k in ("num_envs", "env_threads", "n_v", "n_omega", "torch_threads"):
            if getattr(self, k) < 1:
                raise ValueError(f"{w}.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        if self.train_max_steps is not None and self.train_max_steps < 1:
            raise ValueError(f"{w}.train_max_steps: expected null or an integer >= 1, got {self.train_max_steps!r}")
        in_range(w, "gamma", self.gamma, 0.0, 1.0)
        in_range(w, "random_start", self.random_start, 0.0, 1.0)
        in_range(w, "v_min", self.v_min, -1.0, 1.0)
        positive(w, lambda_safe=self.lambda_safe)
        if self.mask_tol < 0:
            raise ValueError(f"{w}.mask_tol: expected a value >= 0, got {self.mask_tol!r}")
        if self.action_adapter not in ("none", "discrete"):
            raise ValueError(f"{w}.action_adapter: expected 'none' or 'discrete', got {self.action_adapter!r}")




class FlatAgent(Agent):
    """Base of the flat baselines (module docstring).

    Class attributes:
        supported_actions: the action kinds the method can use (``"box"``, ``"discrete"``);
            a configuration giving another one fails at construction.
        rows_needed: whether ``act_batch`` needs the safety rows of the current states
            (``self.current_rows``) even without the discrete adapter.
    """

    config_cls: ClassVar[type[AgentConfig]] = FlatConfig
    supported_actions: ClassVar[tuple[str, ...]] = ("box",)
    rows_needed: ClassVar[bool] = False

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        hp = self.hp
        check_action_kind(self.name or type(self).__name__, self.supported_actions, hp.action_adapter)
        if config.env.get("mode_control", "auto") != "auto":
            raise ValueError(f"env.mode_control: {config.method} is a flat method and uses the environment's "
                             f"rule-based mode switch ('auto'), got {config.env['mode_control']!r}")
        config.env["mode_control"] = "auto"
        torch.set_num_threads(int(hp.torch_threads))
        self.seed = int(config.seed)
        self.n = int(hp.num_envs)
        probe = env_factory("val")
        self.obs_dim = int(probe.observation_space.shape[0])
        self.obs_layout = dict(probe.unwrapped.obs_layout)
        probe.close()
        self.actions: DiscreteActions | None = None
        if hp.action_adapter == "discrete":
            self.actions = DiscreteActions(hp.n_v, hp.n_omega, v_range=(hp.v_min, 1.0), tol=hp.mask_tol)
        self.row_source = RowSource() if (self.actions is not None or self.rows_needed) else None
        self.rng = np.random.default_rng([self.seed, 5])
        self.tracker = EpisodeTracker()
        self._venv: Any = None
        self._steps = 0
        self._obs: np.ndarray | None = None
        self._infos: dict[str, Any] = {}
        self._rows: tuple[np.ndarray, ...] | None = None
        self._corr_w: deque[float] = deque(maxlen=2000)
        self._t_mark, self._s_mark, self._sps = time.monotonic(), 0, math.nan

    # ------------------------------------------------------------------ environments
    @property
    def discrete(self) -> bool:
        return self.actions is not None

    @property
    def venv(self) -> Any:
        """The training vector environment (built on first use)."""
        if self._venv is None:
            hp = self.hp
            self._venv = make_train_vec(self.config, self.n, threads=hp.env_threads,
                                        train_max_steps=hp.train_max_steps, random_start=hp.random_start,
                                        projection=hp.safety_projection, lambda_safe=hp.lambda_safe)
        return self._venv

    @property
    def members(self) -> list[Any]:
        """The training environments (:class:`~cdhssrl.envs.NavigationEnv`), for methods
        that plan on the members' maps (the evolutionary planners)."""
        return self.venv.unwrapped.envs

    def current_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, b, kind, count)`` of the members' current states (built once per step)."""
        if self._rows is None:
            assert self.row_source is not None, "rows_needed or the discrete adapter builds the row source"
            self._rows = self.row_source.rows(self.members)
        return self._rows

    def _add_masks(self, infos: dict[str, Any]) -> dict[str, Any]:
        self._rows = None
        if self.actions is not None:
            infos["action_mask"] = self.action_masks(*self.current_rows())
        return infos

    def action_masks(self, A: np.ndarray, b: np.ndarray, kind: np.ndarray, count: np.ndarray) -> np.ndarray:
        """``(N, K)`` allowed pairs from the rows of the states (default: every row forbids;
        a method may override it, e.g. to mask by some row kinds only). Training and
        :meth:`wrap_env`'s ``ActionMaskInfo`` both call it."""
        assert self.actions is not None
        return self.actions.masks(A, b, count)

    def wrap_env(self, env: Any) -> Any:
        """Evaluation: the projection (``safety_projection``) and the masks (the adapter)."""
        if self.hp.safety_projection:
            from ..safety import SafetyProjection

            env = SafetyProjection(env, lambda_safe=self.hp.lambda_safe)
        if self.actions is not None:
            env = ActionMaskInfo(env, self.actions, mask_fn=self.action_masks)
        return env

    def to_command(self, action: Any) -> np.ndarray:
        """The environment command of an action: a pair's index with the adapter, else the command."""
        if self.actions is not None:
            return self.actions.command(np.asarray(action, dtype=np.int64))
        return np.asarray(action, dtype=np.float32)

    # ------------------------------------------------------------------ hooks
    def act_batch(self, obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        """The members' actions: ``(N,)`` pair indices (adapter) or ``(N, 2)`` commands."""
        raise NotImplementedError

    def observe(self, step: StepBatch) -> dict[str, float]:
        """Stores the step and updates (the method's rule); returns statistics."""
        raise NotImplementedError

    def on_reset(self, obs: np.ndarray, infos: Mapping[str, Any]) -> None:  # noqa: B027 - optional hook
        """After the initial reset of all members (and after a resume)."""

    def method_state(self) -> dict[str, Any]:
        """The method's own weights, optimisers and counters."""
        return {}

    def load_method_state(self, state: Mapping[str, Any]) -> None:  # noqa: B027 - optional hook
        """Restores :meth:`method_state`."""

    def generators(self) -> dict[str, np.random.Generator]:
        """The method's numpy generators (their states go into checkpoints)."""
        return {}

    # ------------------------------------------------------------------ training
    def _reset(self) -> None:
        obs, infos = self.venv.reset(seed=self.seed + 1000 * int(self.tracker.total))
        self._obs, self._infos = obs, self._add_masks(dict(infos))
        self.on_reset(obs, self._infos)

    def train_step(self) -> dict[str, float]:
        if self._obs is None:
            self._reset()
        obs = self._obs
        assert obs is not None
        action = self.act_batch(obs, self._infos)
        cmd = self.to_command(action)
        next_obs, rew, term, trunc, infos = self.venv.step(cmd)
        self._steps += self.n
        infos = self._add_masks(infos)
        term, trunc = np.asarray(term, dtype=bool), np.asarray(trunc, dtype=bool)
        done = term | trunc
        a_exec = np.asarray(infos.get("safety_a_safe", np.clip(cmd, -1.0, 1.0)), dtype=np.float32)
        self._corr_w.extend(field(infos, "safety_correction", self.n).tolist())
        if done.any():
            finals = infos["final_info"]
            for i in np.flatnonzero(done):
                self.tracker.add_info({"episode_log": finals["episode_log"][i]})
        step = StepBatch(obs, action, a_exec, np.asarray(rew, dtype=np.float64), term, trunc, next_obs,
                         real_next_obs(next_obs, done, infos), infos)
        stats = self.observe(step) or {}
        self._obs, self._infos = next_obs, infos
        return {**self._base_stats(), **stats}

    def _base_stats(self) -> dict[str, float]:
        if self._steps - self._s_mark >= 2000:
            now = time.monotonic()
            self._sps = (self._steps - self._s_mark) / max(now - self._t_mark, 1e-9)
            self._t_mark, self._s_mark = now, self._steps
        c = self._corr_w
        return {"steps_per_s": self._sps, "correction": sum(c) / len(c) if c else math.nan}

    @property
    def env_steps(self) -> int:
        return self._steps

    def check_obs(self, obs: Any) -> np.ndarray:
        """One observation as float32 ``(obs_dim,)`` (``ValueError`` otherwise)."""
        o = np.asarray(obs, dtype=np.float32)
        if o.shape != (self.obs_dim,):
            raise ValueError(f"obs: expected shape ({self.obs_dim},), got {o.shape}")
        return o

    def mask_of(self, info: Mapping[str, Any] | None) -> np.ndarray | None:
        """The ``(K,)`` action mask of a single environment's ``info`` (None without the adapter).

        Raises:
            ValueError: with the adapter, when ``info`` lacks ``action_mask`` (the
                environment was not wrapped by :meth:`wrap_env`).
        """
        if self.actions is None:
            return None
        m = (info or {}).get("action_mask")
        if m is None:
            raise ValueError(f"info: {self.name} masks its discrete actions and needs info['action_mask'] "
                             "(wrap the environment with agent.wrap_env)")
        m = np.asarray(m, dtype=bool)
        if m.shape != (self.actions.n,):
            raise ValueError(f"info['action_mask']: expected shape ({self.actions.n},), got {m.shape}")
        return m

    # ------------------------------------------------------------------ state
    def _all_generators(self) -> dict[str, np.random.Generator]:
        return {"method": self.rng, **self.generators()}

    def state_dict(self) -> dict[str, Any]:
        return {"method": self.name, "env_steps": self._steps, "tracker": self.tracker.state_dict(),
                "actions": None if self.actions is None else self.actions.state_dict(),
                "agent": self.method_state(), "rng": capture_rng(self._all_generators())}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if state.get("method") != self.name:
            raise ValueError(f"checkpoint: holds {state.get('method')!r}, this method is {self.name!r}")
        mine = None if self.actions is None else self.actions.state_dict()
        theirs = state.get("actions")
        if (mine is None) != (theirs is None) or (mine is not None and not np.allclose(
                np.asarray(mine["pairs"]), np.asarray(theirs["pairs"]))):
            raise ValueError("checkpoint: its discrete action set differs from this configuration's")
        self.load_method_state(to_device(state["agent"], self.device))
        self.tracker.load_state_dict(state["tracker"])
        restore_rng(state["rng"], self._all_generators())
        self._steps = int(state["env_steps"])
        self._obs = None  # the episodes in progress restart from fresh resets

    def close(self) -> None:
        if self._venv is not None:
            self._venv.close()


@dataclasses.dataclass
class OffPolicyConfig(FlatConfig):
    """FlatConfig plus the replay settings of the off-policy baselines (SAC, and later
    DQN/DDPG): network sizes, learning rate, batch, buffer, warm-up, update rate, target
    polyak factor, n-step returns, reward scale, the initial SAC temperature."""

    lr: float = 3e-4
    batch_size: int = 256
    hidden_sizes: tuple[int, ...] = (256, 256)
    buffer_size: int = 1_000_000
    learning_starts: int = 5000
    env_steps_per_update: int = 8
    tau: float = 0.005
    n_step: int = 3
    reward_scale: float = 1.0
    init_alpha: float = 0.1

    def check(self) -> None:
        super().check()
        w = "agent"
        for k in ("batch_size", "buffer_size", "env_steps_per_update", "n_step"):
            if getattr(self, k) < 1:
                raise ValueError(f"{w}.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        if self.learning_starts < 0:
            raise ValueError(f"{w}.learning_starts: expected an integer >= 0, got {self.learning_starts!r}")
        positive(w, lr=self.lr, reward_scale=self.reward_scale, init_alpha=self.init_alpha)
        in_range(w, "tau", self.tau, 0.0, 1.0)
        if not self.tau > 0:
            raise ValueError(f"{w}.tau: expected a value in (0, 1], got {self.tau!r}")
        if not self.hidden_sizes or any(h < 1 for h in self.hidden_sizes):
            raise ValueError(f"{w}.hidden_sizes: expected a non-empty list of positive integers, "
                             f"got {self.hidden_sizes!r}")
        if self.batch_size > self.buffer_size:
            raise ValueError(f"{w}.batch_size: {self.batch_size} exceeds buffer_size {self.buffer_size}")


def updates_due(env_steps: int, learning_starts: int, every: int, done: int) -> int:
    """Gradient updates owed: one per ``every`` env steps after ``learning_starts``, less
    the ``done`` ones."""
    if env_steps < learning_starts:
        return 0
    return max((env_steps - learning_starts) // every - done, 0)
