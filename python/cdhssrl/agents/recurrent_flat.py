"""The recurrent-PPO flat baselines' shared part (``ippo``, ``clppo_gic``): the PPO and LSTM
settings with their checks, and the collection on the flat scaffolding.

:class:`RecurrentPPOAgent` carries the LSTM state of every member from step to step (zeroed
where an episode starts), stores the rollout in a
:class:`~cdhssrl.rl.recurrent_ppo.RecurrentRolloutBuffer`, bootstraps time-limit ends from
the true last observation and runs :func:`~cdhssrl.rl.recurrent_ppo.recurrent_ppo_update`
when the buffer is full. A method builds its :class:`RecurrentActorCritic` and may change
what the network sees (:meth:`net_input`), what is executed (:meth:`executed`) and what
an episode end resets (:meth:`on_episode_ends`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from ..rl import make_generator
from ..rl.recurrent_ppo import RecurrentActorCritic, RecurrentRolloutBuffer, recurrent_ppo_update
from .base import in_range
from .collection import StepBatch
from .flat import FlatAgent, FlatConfig

__all__ = ["RecurrentPPOConfig", "RecurrentPPOAgent"]

_STATS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction")


@dataclasses.dataclass
class RecurrentPPOConfig(FlatConfig):
    """FlatConfig plus recurrent PPO: ``n_steps`` vector steps per rollout (``seq_len``
    divides it), ``batch_seqs`` chunks per minibatch, ``n_epochs``, ``lr``, ``clip_range``,
    ``ent_coef``, ``vf_coef``, ``gae_lambda``, ``max_grad_norm``, ``target_kl`` (None: no
    early stop); the LSTM and heads: ``lstm_hidden``, ``head_hidden``, ``log_std_init``."""

    n_steps: int = 128
    seq_len: int = 16
    batch_seqs: int = 16
    n_epochs: int = 10
    lr: float = 3e-4
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    gae_lambda: float = 0.95
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    lstm_hidden: int = 128
    head_hidden: tuple[int, ...] = (64,)
    log_std_init: float = -0.5

    def check(self) -> None:
        super().check()
        w = "agent"
        for k in ("n_steps", "seq_len", "batch_seqs", "n_epochs", "lstm_hidden"):
            if getattr(self, k) < 1:
                raise ValueError(f"{w}.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        if self.n_steps % self.seq_len:
            raise ValueError(f"{w}.seq_len: {self.seq_len} does not divide n_steps {self.n_steps}")
        chunks = self.num_envs * self.n_steps // self.seq_len
        if self.batch_seqs > chunks:
            raise ValueError(f"{w}.batch_seqs: {self.batch_seqs} exceeds the rollout's {chunks} chunks "
                             f"(num_envs x n_steps / seq_len)")
        for k in ("lr", "clip_range", "max_grad_norm"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{w}.{k}: expected a positive value, got {getattr(self, k)!r}")
        for k in ("ent_coef", "vf_coef"):
            if getattr(self, k) < 0:
                raise ValueError(f"{w}.{k}: expected a value >= 0, got {getattr(self, k)!r}")
        in_range(w, "gae_lambda", self.gae_lambda, 0.0, 1.0)
        if self.target_kl is not None and not self.target_kl > 0:
            raise ValueError(f"{w}.target_kl: expected null or a positive value, got {self.target_kl!r}")
        if not self.head_hidden or any(h < 1 for h in self.head_hidden):
            raise ValueError(f"{w}.head_hidden: expected a non-empty list of positive integers, "
                             f"got {self.head_hidden!r}")


class RecurrentPPOAgent(FlatAgent):
    """Recurrent-PPO collection and update on the flat scaffolding (module docstring).
    Subclasses call :meth:`setup_ppo` with their network from ``__init__``."""

    def setup_ppo(self, model: RecurrentActorCritic, in_dim: int, shuffle_rng: np.random.Generator) -> None:
        """Installs the network (inputs of width ``in_dim``), its optimiser, the sampling
        generator and the rollout buffer; ``shuffle_rng`` orders the minibatches."""
        hp = self.hp
        self.model = model.to(self.device)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=hp.lr, eps=1e-5)
        self.sample_gen = make_generator(self.seed + 43, self.device)
        self.shuffle_rng = shuffle_rng
        self.buffer = RecurrentRolloutBuffer(int(hp.n_steps), self.n, in_dim, (2,),
                                             state_shape=self.model.state_shape, gamma=hp.gamma,
                                             gae_lambda=hp.gae_lambda, device=self.device)
        self.updates = 0
        self._ppo_stats = {k: math.nan for k in _STATS}
        self._state = self.model.initial_state(self.n, self.device)
        self._starts = np.ones(self.n, np.float32)
        self._pending: tuple[Any, ...] | None = None

    def _t(self, x: Any) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x), dtype=torch.float32, device=self.device)

    # ------------------------------------------------------------------ the method's hooks
    def net_input(self, obs: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """The network's input for observations ``obs`` of all members (``idx`` None) or of
        members ``idx``: the observations themselves here."""
        return np.asarray(obs, dtype=np.float32)

    def executed(self, obs: np.ndarray, a: np.ndarray) -> np.ndarray:
        """The executed commands for the sampled actions ``a``: clipped to the box here."""
        return np.clip(a, -1.0, 1.0)

    def on_episode_ends(self, done: np.ndarray) -> None:
        """Called after each step with the members whose episode ended."""

    def extra_stats(self) -> dict[str, float]:
        """Training statistics of the method beside PPO's."""
        return {}

    # ------------------------------------------------------------------ collection
    def on_reset(self, obs: np.ndarray, infos: Mapping[str, Any]) -> None:
        self._state = self.model.initial_state(self.n, self.device)
        self._starts = np.ones(self.n, np.float32)
        self.buffer.reset()  # a rollout does not span a reset of all members

    @torch.no_grad()
    def act_batch(self, obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        x = self.net_input(obs)
        state, starts = self._state, self._starts
        a, logp, v, new_state = self.model.step(self._t(x), state, self._t(starts), generator=self.sample_gen)
        a_np = a.cpu().numpy().astype(np.float32)
        self._pending = (x, state, starts, a_np, logp.cpu().numpy(), v.cpu().numpy(), new_state)
        return self.executed(obs, a_np)

    @torch.no_grad()
    def _values(self, x: np.ndarray, state: Any, starts: np.ndarray) -> np.ndarray:
        return self.model.value(self._t(x), state, self._t(starts)).cpu().numpy()

    def observe(self, step: StepBatch) -> dict[str, float]:
        assert self._pending is not None
        x, state, starts, a_np, logp, v, new_state = self._pending
        self._pending = None
        done = step.terminated | step.truncated
        trunc_only = step.truncated & ~step.terminated
        fv = None
        if trunc_only.any():  # bootstrap the time limit from the true last observation
            idx = np.flatnonzero(trunc_only)
            fv = np.zeros(self.n, np.float32)
            fv[idx] = self._values(self.net_input(step.real_next[idx], idx),
                                   (new_state[0][:, idx], new_state[1][:, idx]), np.zeros(len(idx), np.float32))
        self.buffer.add(x, a_np, step.reward, done, v, logp, truncated=trunc_only, final_values=fv,
                        episode_starts=starts, state=(state[0].cpu().numpy(), state[1].cpu().numpy()))
        self.on_episode_ends(done)
        self._state, self._starts = new_state, done.astype(np.float32)
        if self.buffer.full:
            self._update(step.next_obs)
        return {**{f"ppo_{k}": v for k, v in self._ppo_stats.items()}, "ppo_updates": float(self.updates),
                **self.extra_stats()}

    def _update(self, next_obs: np.ndarray) -> None:
        hp = self.hp
        self.buffer.compute_returns_and_advantages(self._values(self.net_input(next_obs), self._state,
                                                                self._starts))
        out = recurrent_ppo_update(self.model, self.optimizer, self.buffer, seq_len=hp.seq_len,
                                   batch_seqs=hp.batch_seqs, clip=hp.clip_range, vf_coef=hp.vf_coef,
                                   ent_coef=hp.ent_coef, max_grad_norm=hp.max_grad_norm, epochs=hp.n_epochs,
                                   target_kl=hp.target_kl, generator=self.shuffle_rng)
        self.buffer.reset()
        self.updates += 1
        self._ppo_stats = {k: float(out.get(k, math.nan)) for k in _STATS}

    # ------------------------------------------------------------------ state
    def check_lstm_state(self, h: Any, c: Any) -> tuple[torch.Tensor, torch.Tensor]:
        """One member's ``(h, c)`` from ``predict``'s state as tensors, shapes checked."""
        layers, hidden = self.model.state_shape
        h, c = self._t(h), self._t(c)
        if tuple(h.shape) != (layers, 1, hidden) or tuple(c.shape) != (layers, 1, hidden):
            raise ValueError(f"state: expected (h, c) of shape {(layers, 1, hidden)}, got "
                             f"{tuple(h.shape)}, {tuple(c.shape)}")
        return h, c

    def method_state(self) -> dict[str, Any]:
        return {"model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
                "updates": self.updates, "sample": self.sample_gen.get_state()}

    def load_method_state(self, state: Mapping[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.updates = int(state["updates"])
        self.sample_gen.set_state(state["sample"])
        self.buffer.reset()  # a partial rollout is not kept across a resume
