"""On-policy rollout storage and GAE(lambda) with per-step discounts (PPO, SMDP options).

Shapes: ``T`` steps per rollout, ``N`` parallel environments. Step ``t`` of env ``n``
stores the observation the action was taken in, the action, its log-prob and ``V(obs)``,
the reward received and ``dones[t, n]``: whether the episode ended with that step
(terminated OR truncated). GAE, with ``d_t`` the step's discount factor
(``gamma`` by default, ``gamma**k_t`` for an option that lasted ``k_t`` primitive steps)::

    delta_t = r_t + d_t (1 - done_t) V_{t+1} - V_t
    A_t     = delta_t + d_t lambda (1 - done_t) A_{t+1}
    R_t     = A_t + V_t                                   (value target)

with ``V_T = last_values`` (the value of the observation after the last step).

Time-limit bootstrapping: a truncated episode is cut (``done = 1``) but did not terminate,
so the caller passes ``V(final_obs)`` of the truncated step; ``add`` then adds
``d_t * V(final_obs)`` to that step's reward (``truncated`` and ``final_values``).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from .networks import resolve_device

__all__ = ["RolloutBatch", "RolloutBuffer", "gae"]


def gae(rewards: np.ndarray, values: np.ndarray, dones: np.ndarray, last_values: np.ndarray,
        discounts: np.ndarray | float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """GAE over ``(T, N)`` arrays -> ``(advantages (T, N), returns (T, N))``.

    ``discounts`` is a ``(T, N)`` array of per-step factors or one float; ``last_values``
    ``(N,)`` is ``V`` of the observation after step ``T - 1`` (ignored where
    ``dones[T-1]``).
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    T = rewards.shape[0]
    values = np.asarray(values, dtype=np.float64)
    notdone = 1.0 - np.asarray(dones, dtype=np.float64)
    disc = np.broadcast_to(np.asarray(discounts, dtype=np.float64), rewards.shape)
    adv = np.zeros_like(rewards)
    next_adv = np.zeros(rewards.shape[1:], dtype=np.float64)
    next_v = np.asarray(last_values, dtype=np.float64)
    for t in range(T - 1, -1, -1):
        g = disc[t] * notdone[t]
        delta = rewards[t] + g * next_v - values[t]
        next_adv = delta + g * lam * next_adv
        adv[t] = next_adv
        next_v = values[t]
    return adv, adv + values


@dataclass
class RolloutBatch:
    """A flattened minibatch: ``obs (B, *obs_shape)``, ``actions (B, *action_shape)``,
    ``log_probs (B,)``, ``values (B,)`` (old), ``advantages (B,)``, ``returns (B,)``,
    ``extras`` name -> ``(B, *shape)``, ``indices (B,)`` flat rows ``t * N + n``."""

    obs: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    indices: torch.Tensor
    extras: dict[str, torch.Tensor] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.obs.shape[0])


class RolloutBuffer:
    """``T x N`` on-policy storage with GAE.

    Args:
        n_steps, n_envs: ``T`` and ``N``.
        obs_shape, action_shape: per-env shapes (``()`` for a discrete action).
        gamma, gae_lambda: default discount and lambda.
        device: where ``get`` puts tensors.
        extras: ``{name: shape}`` of additional per-step float fields (e.g. option masks).
        action_dtype: storage dtype of actions (float32; use int64 for discrete).
    """

    def __init__(self, n_steps: int, n_envs: int, obs_shape: int | Sequence[int],
                 action_shape: int | Sequence[int] = (), *, gamma: float = 0.99,
                 gae_lambda: float = 0.95, device: str | torch.device = "cpu",
                 extras: Mapping[str, Sequence[int]] | None = None,
                 action_dtype: np.dtype | type = np.float32) -> None:
        for name, v in (("n_steps", n_steps), ("n_envs", n_envs)):
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma: expected a value in [0, 1], got {gamma!r}")
        if not 0.0 <= gae_lambda <= 1.0:
            raise ValueError(f"gae_lambda: expected a value in [0, 1], got {gae_lambda!r}")
        self.T, self.N = int(n_steps), int(n_envs)
        self.obs_shape = (obs_shape,) if isinstance(obs_shape, int) else tuple(obs_shape)
        self.action_shape = (action_shape,) if isinstance(action_shape, int) else tuple(action_shape)
        self.gamma, self.gae_lambda = float(gamma), float(gae_lambda)
        self.device = resolve_device(device)
        T, N = self.T, self.N
        self.obs = np.zeros((T, N, *self.obs_shape), np.float32)
        self.actions = np.zeros((T, N, *self.action_shape), action_dtype)
        self.log_probs = np.zeros((T, N), np.float32)
        self.values = np.zeros((T, N), np.float32)
        self.rewards = np.zeros((T, N), np.float32)
        self.dones = np.zeros((T, N), np.float32)
        self.discounts = np.full((T, N), self.gamma, np.float32)
        self.extra_shapes = {k: tuple(v) for k, v in (extras or {}).items()}
        self.extras = {k: np.zeros((T, N, *s), np.float32) for k, s in self.extra_shapes.items()}
        self.advantages = np.zeros((T, N), np.float32)
        self.returns = np.zeros((T, N), np.float32)
        self.pos = 0
        self.ready = False

    @property
    def full(self) -> bool:
        return self.pos == self.T

    def reset(self) -> None:
        self.pos = 0
        self.ready = False

    def _arr(self, name: str, x, shape: tuple[int, ...], dtype=np.float32) -> np.ndarray:
        if isinstance(x, torch.Tensor):
            x = x.detach().cpu().numpy()
        a = np.asarray(x, dtype=dtype)
        if a.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
        return a

    def add(self, obs, actions, rewards, dones, values, log_probs, *, discounts=None,
            truncated=None, final_values=None, extras: Mapping[str, np.ndarray] | None = None
            ) -> None:
        """Stores one step of all envs: ``obs (N, *obs_shape)``, ``actions (N, *action_shape)``,
        ``rewards (N,)``, ``dones (N,)`` (terminated or truncated), ``values (N,)``,
        ``log_probs (N,)``; ``discounts (N,)`` per-step factors (default ``gamma``).

        ``truncated (N,)`` bool with ``final_values (N,)`` = ``V(final_obs)``: for each
        truncated env the reward gets ``+ discount * final_value`` (leave ``truncated`` False
        for an env that terminated; its value is not used)."""
        if self.pos >= self.T:
            raise ValueError("add: the buffer is full; call compute_returns_and_advantages, "
                             "then reset")
        N, t = self.N, self.pos
        r = self._arr("rewards", rewards, (N,))
        if not np.all(np.isfinite(r)):
            raise ValueError("rewards: non-finite value")
        disc = (np.full(N, self.gamma, np.float32) if discounts is None
                else self._arr("discounts", discounts, (N,)))
        if np.any(disc < 0) or np.any(disc > 1) or not np.all(np.isfinite(disc)):
            raise ValueError("discounts: expected values in [0, 1]")
        if truncated is not None:
            tr = self._arr("truncated", truncated, (N,), bool)
            if tr.any():
                if final_values is None:
                    raise ValueError("final_values: needed where truncated is True")
                fv = self._arr("final_values", final_values, (N,))
                if not np.all(np.isfinite(fv[tr])):
                    raise ValueError("final_values: non-finite value")
                r = r + np.where(tr, disc * np.where(tr, fv, 0.0), 0.0).astype(np.float32)
        self.obs[t] = self._arr("obs", obs, (N, *self.obs_shape))
        self.actions[t] = self._arr("actions", actions, (N, *self.action_shape),
                                    self.actions.dtype)
        self.rewards[t] = r
        self.dones[t] = self._arr("dones", dones, (N,))
        self.values[t] = self._arr("values", values, (N,))
        self.log_probs[t] = self._arr("log_probs", log_probs, (N,))
        self.discounts[t] = disc
        given = dict(extras or {})
        if set(given) != set(self.extra_shapes):
            raise ValueError(f"extras: expected keys {sorted(self.extra_shapes)}, got {sorted(given)}")
        for k, s in self.extra_shapes.items():
            self.extras[k][t] = self._arr(f"extras[{k!r}]", given[k], (N, *s))
        self.pos += 1

    def compute_returns_and_advantages(self, last_values, dones=None) -> None:
        """GAE over the full buffer. ``last_values (N,)``: ``V`` of the observation after the
        last step; ``dones (N,)``: optional override of the last step's done flags."""
        if not self.full:
            raise ValueError(f"compute_returns_and_advantages: buffer holds {self.pos} of "
                             f"{self.T} steps")
        lv = self._arr("last_values", last_values, (self.N,))
        d = self.dones.copy()
        if dones is not None:
            d[-1] = self._arr("dones", dones, (self.N,))
        adv, ret = gae(self.rewards, self.values, d, lv, self.discounts, self.gae_lambda)
        self.advantages[:] = adv
        self.returns[:] = ret
        self.ready = True

    def get(self, batch_size: int | None = None, generator: np.random.Generator | None = None
            ) -> Iterator[RolloutBatch]:
        """Shuffled minibatches of ``batch_size`` rows over the ``T * N`` flattened steps
        (the last one smaller when it does not divide); ``None``: one batch of all rows."""
        if not self.ready:
            raise ValueError("get: call compute_returns_and_advantages first")
        total = self.T * self.N
        if batch_size is None:
            batch_size = total
        if not isinstance(batch_size, (int, np.integer)) or batch_size < 1 or batch_size > total:
            raise ValueError(f"batch_size: expected an int in [1, {total}], got {batch_size!r}")
        rng = generator if generator is not None else np.random.default_rng()
        perm = rng.permutation(total)
        flat = self.flat_tensors()
        for s in range(0, total, batch_size):
            yield self.index(flat, torch.from_numpy(perm[s:s + batch_size]).to(self.device))

    def flat_tensors(self) -> dict[str, torch.Tensor]:
        """All rows as ``(T * N, ...)`` tensors on the device (row ``t * N + n``)."""
        dev = self.device
        TN = self.T * self.N

        def t(x: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(np.ascontiguousarray(x.reshape(TN, *x.shape[2:]))).to(dev)

        out = {"obs": t(self.obs), "actions": t(self.actions), "log_probs": t(self.log_probs),
               "values": t(self.values), "advantages": t(self.advantages),
               "returns": t(self.returns)}
        for k, v in self.extras.items():
            out["extra:" + k] = t(v)
        return out

    @staticmethod
    def index(flat: dict[str, torch.Tensor], idx: torch.Tensor) -> RolloutBatch:
        """A ``RolloutBatch`` of rows ``idx`` of ``flat_tensors()``."""
        return RolloutBatch(
            obs=flat["obs"][idx], actions=flat["actions"][idx], log_probs=flat["log_probs"][idx],
            values=flat["values"][idx], advantages=flat["advantages"][idx],
            returns=flat["returns"][idx], indices=idx,
            extras={k[6:]: v[idx] for k, v in flat.items() if k.startswith("extra:")})
