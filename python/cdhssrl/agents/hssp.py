"""HSSP: the high-level option policy ``pi_H(o|s)`` trained by clipped PPO on option transitions.

One transition per option EXECUTION (semi-MDP): ``(s, o, R, k, s', done)`` with ``s`` the
state where ``o`` was chosen, ``k >= 1`` the primitive steps it lasted,
``R = sum_{i<k} gamma^i r_{t+i}`` (the task reward of the environment) and ``s'`` the state
where it terminated. GAE runs over the option transitions in order with the per-transition
discount ``gamma^k`` (:func:`cdhssrl.rl.gae`)::

    delta_j = R_j + gamma^k_j (1 - done_j) V(s'_j) - V(s_j)
    A_j     = delta_j + gamma^k_j lambda (1 - done_j) A_{j+1}

A truncated episode (time limit) bootstraps ``V(s')``; a terminated one does not. The
PPO update (``cdhssrl.rl.ppo_update``) runs when ``hssp_batch`` transitions are stored,
with the switching regulariser as ``extra_loss``::

    L_sw = lambda_sw * mean_j ||pi_H(.|s_j) - pi_H(.|s_prev_j)||^2

over the decision states ``s_j`` that have a previous decision ``s_prev_j`` in the same
episode (the first decision of an episode has none and is left out of the mean).
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from ..rl import CategoricalActor, RolloutBuffer, ValueCritic, ppo_update
from .options import N_OPTIONS

__all__ = ["HSSP", "OptionTransition", "smdp_return", "switching_loss"]

log = logging.getLogger("cdhssrl.agents")


def smdp_return(rewards: Sequence[float], gamma: float) -> tuple[float, float]:
    """``(sum_i gamma^i r_i, gamma^k)`` of an option's primitive rewards."""
    ret, disc = 0.0, 1.0
    for r in rewards:
        ret += disc * float(r)
        disc *= gamma
    return ret, disc


def switching_loss(policy: CategoricalActor, obs: torch.Tensor, prev_obs: torch.Tensor, has_prev: torch.Tensor,
                   lambda_sw: float) -> torch.Tensor:
    """``lambda_sw * mean ||pi(.|obs) - pi(.|prev_obs)||^2`` over the rows with ``has_prev``
    (0 if none); differentiable through both distributions."""
    mask = has_prev.reshape(-1).to(obs.dtype)
    if lambda_sw == 0.0 or float(mask.sum()) == 0.0:
        return torch.zeros((), device=obs.device)
    p = policy(obs).exp()
    q = policy(prev_obs).exp()
    d = (p - q).pow(2).sum(-1)
    return lambda_sw * (d * mask).sum() / mask.sum()


class OptionTransition:
    """An option execution in progress (or finished): see the module docstring."""

    __slots__ = ("obs", "option", "log_prob", "value", "prev_obs", "has_prev", "ret", "disc", "k", "_gamma")

    def __init__(self, obs: np.ndarray, option: int, log_prob: float, value: float, prev_obs: np.ndarray | None,
                 gamma: float) -> None:
        self.obs = obs
        self.option = int(option)
        self.log_prob = float(log_prob)
        self.value = float(value)
        self.has_prev = prev_obs is not None
        self.prev_obs = obs if prev_obs is None else prev_obs
        self.ret = 0.0
        self.disc = 1.0
        self.k = 0
        self._gamma = gamma

    def add(self, r: float) -> None:
        """One primitive step's reward."""
        self.ret += self.disc * float(r)
        self.disc *= self._gamma
        self.k += 1


class HSSP:
    """The high-level policy, its value function, PPO optimiser and option buffer.

    Args:
        obs_dim: observation size.
        hidden: both networks (tanh MLPs, orthogonal init).
        lr, clip, epochs, minibatch, gamma, gae_lambda, ent_coef, vf_coef, max_grad_norm:
            PPO settings.
        batch: option transitions per update.
        lambda_sw: switching-regulariser weight (0 disables it).
        collapse_fraction, usage_window: a warning is logged when one option's share of
            the last ``usage_window`` decisions exceeds ``collapse_fraction``.
    """

    def __init__(self, obs_dim: int, *, hidden: Sequence[int] = (256, 256), lr: float = 3e-4, clip: float = 0.2,
                 epochs: int = 10, minibatch: int = 64, batch: int = 128, gamma: float = 0.99,
                 gae_lambda: float = 0.95, ent_coef: float = 0.01, vf_coef: float = 0.5,
                 max_grad_norm: float = 0.5, lambda_sw: float = 0.05, collapse_fraction: float = 0.95,
                 usage_window: int = 500, device: torch.device | str = "cpu",
                 generator: torch.Generator | None = None, rng: np.random.Generator | None = None) -> None:
        self.obs_dim = int(obs_dim)
        self.device = torch.device(device)
        self.actor = CategoricalActor(obs_dim, N_OPTIONS, hidden, generator=generator).to(self.device)
        self.critic = ValueCritic(obs_dim, hidden, generator=generator).to(self.device)
        self.optimizer = torch.optim.Adam([*self.actor.parameters(), *self.critic.parameters()], lr=lr, eps=1e-5)
        self.clip, self.epochs, self.minibatch, self.batch = float(clip), int(epochs), int(minibatch), int(batch)
        if self.minibatch > self.batch:
            raise ValueError(f"hssp_minibatch: {self.minibatch} exceeds hssp_batch {self.batch}")
        self.gamma, self.gae_lambda = float(gamma), float(gae_lambda)
        self.ent_coef, self.vf_coef, self.max_grad_norm = float(ent_coef), float(vf_coef), float(max_grad_norm)
        self.lambda_sw = float(lambda_sw)
        self.collapse_fraction = float(collapse_fraction)
        self.rng = rng if rng is not None else np.random.default_rng()
        self.generator = generator
        self.done_transitions: list[tuple[OptionTransition, np.ndarray, bool, bool]] = []
        self.usage: deque[int] = deque(maxlen=int(usage_window))
        self.durations: deque[int] = deque(maxlen=int(usage_window))
        self.n_updates = 0
        self.last_stats: dict[str, float] = {}
        self._warned_at = -1

    # ------------------------------------------------------------------ acting
    @torch.inference_mode()
    def probs(self, obs: np.ndarray) -> np.ndarray:
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device).unsqueeze(0)
        return self.actor(o)[0].exp().cpu().numpy().astype(np.float64)

    @torch.inference_mode()
    def probs_batch(self, obs: np.ndarray) -> np.ndarray:
        """``pi_H(.|obs)`` for a batch ``(N, obs_dim)`` -> ``(N, 3)``."""
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        return self.actor(o).exp().cpu().numpy().astype(np.float64)

    @torch.inference_mode()
    def values_batch(self, obs: np.ndarray) -> np.ndarray:
        """``V(obs)`` for a batch ``(N, obs_dim)`` -> ``(N,)``."""
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        return self.critic(o).reshape(-1).cpu().numpy().astype(np.float64)

    @torch.inference_mode()
    def value(self, obs: np.ndarray) -> float:
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device).unsqueeze(0)
        return float(self.critic(o)[0])

    def select(self, obs: np.ndarray, probs: np.ndarray | None = None, *, deterministic: bool = False
               ) -> tuple[int, float]:
        """An option at ``obs`` and its log-probability (``probs``: ``pi_H(.|obs)`` if known)."""
        p = self.probs(obs) if probs is None else probs
        if deterministic:
            o = int(np.argmax(p))
        else:
            o = int(self.rng.choice(N_OPTIONS, p=p / p.sum()))
        self.usage.append(o)
        return o, math.log(max(float(p[o]), 1e-12))

    # ------------------------------------------------------------------ storage
    def finish(self, tr: OptionTransition, next_obs: np.ndarray, terminated: bool, truncated: bool) -> bool:
        """Stores a finished option execution; returns whether the buffer is ready."""
        self.done_transitions.append((tr, next_obs, bool(terminated), bool(truncated)))
        self.durations.append(tr.k)
        return len(self.done_transitions) >= self.batch

    def usage_fractions(self) -> np.ndarray:
        if not self.usage:
            return np.full(N_OPTIONS, math.nan)
        return np.bincount(np.fromiter(self.usage, dtype=np.int64), minlength=N_OPTIONS) / len(self.usage)

    def check_collapse(self, step: int) -> bool:
        """Logs a warning (at most once per window) when one option dominates the window."""
        if len(self.usage) < self.usage.maxlen:
            return False
        frac = self.usage_fractions()
        if frac.max() > self.collapse_fraction:
            if self._warned_at < 0 or step - self._warned_at >= self.usage.maxlen:
                log.warning("HSSP: option %d took %.1f%% of the last %d decisions (step %d): possible option "
                            "collapse", int(frac.argmax()), 100 * frac.max(), len(self.usage), step)
                self._warned_at = step
            return True
        return False

    # ------------------------------------------------------------------ update
    def update(self, last_obs: np.ndarray | None = None) -> dict[str, float]:
        """PPO on the stored option transitions (then cleared)."""
        trs = self.done_transitions
        n = len(trs)
        buf = RolloutBuffer(n, 1, self.obs_dim, (), gamma=self.gamma, gae_lambda=self.gae_lambda,
                            device=self.device, extras={"prev_obs": (self.obs_dim,), "has_prev": (1,)},
                            action_dtype=np.int64)
        next_obs = np.stack([t[1] for t in trs]).astype(np.float32)
        with torch.inference_mode():
            v_next = self.critic(torch.as_tensor(next_obs, device=self.device)).cpu().numpy()
        for j, (tr, _, term, trunc) in enumerate(trs):
            # Every option transition bootstraps from its own s' (V(s') unless it terminated
            # the episode): the transitions of N environments interleave in the list, so a
            # GAE chain through the next entry would mix environments. Each row is marked
            # done, and non-terminal rows "truncated" with final value V(s'): the advantage
            # is the one-option TD error R + gamma^k V(s') - V(s).
            buf.add(tr.obs[None], np.array([tr.option]), np.array([tr.ret]), np.array([1.0]),
                    np.array([tr.value]), np.array([tr.log_prob]), discounts=np.array([tr.disc]),
                    truncated=np.array([not term]), final_values=np.array([v_next[j]]),
                    extras={"prev_obs": tr.prev_obs[None], "has_prev": np.array([[float(tr.has_prev)]])})
        buf.compute_returns_and_advantages(np.zeros(1))
        lam = self.lambda_sw

        def extra(mb: Any, policy: CategoricalActor) -> torch.Tensor:
            return switching_loss(policy, mb.obs, mb.extras["prev_obs"], mb.extras["has_prev"], lam)

        out = ppo_update(self.actor, self.critic, self.optimizer, buf, clip=self.clip, vf_coef=self.vf_coef,
                         ent_coef=self.ent_coef, max_grad_norm=self.max_grad_norm, epochs=self.epochs,
                         minibatch=min(self.minibatch, n), extra_loss=extra if lam > 0 else None,
                         generator=self.rng)
        self.done_transitions = []
        self.n_updates += 1
        self.last_stats = {f"hssp_{k}": float(v) for k, v in out.items()}
        return self.last_stats

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "optimizer": self.optimizer.state_dict(), "n_updates": self.n_updates,
                "usage": list(self.usage), "durations": list(self.durations)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.n_updates = int(state["n_updates"])
        self.usage.clear()
        self.usage.extend(int(x) for x in state["usage"])
        self.durations.clear()
        self.durations.extend(int(x) for x in state["durations"])
        self.done_transitions = []
