"""Clipped PPO (Schulman et al., 2017): the update (``ppo_update``) and a trainer (``PPO``).

``ppo_update`` is duck-typed so the hierarchical agent can reuse it:

- ``policy``: has ``evaluate_actions(batch) -> (log_prob (B,), entropy (B,))``, or else
  ``log_prob_entropy(obs, actions) -> (log_prob, entropy)`` (``GaussianActor``,
  ``CategoricalActor``);
- ``value``: has ``evaluate_values(batch) -> (B,)``, or else is called as ``value(obs)``
  (``ValueCritic``); ``None`` when ``policy`` also provides ``evaluate_values``.
- ``extra_loss(batch, policy) -> scalar tensor`` is added to the PPO loss of every
  minibatch (e.g. the switching regulariser).

Loss per minibatch (advantages normalised per minibatch when asked)::

    L = -mean(min(r A, clip(r, 1-eps, 1+eps) A)) + vf_coef * mean((R - V)^2)
        - ent_coef * mean(H) + extra_loss

``PPO`` defaults are Stable-Baselines3's (n_steps 2048, batch 64, 10 epochs, gamma 0.99,
GAE lambda 0.95, clip 0.2, vf_coef 0.5, max_grad_norm 0.5, Adam eps 1e-5, lr 3e-4,
separate 64-64 tanh policy and value networks with orthogonal init).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from .networks import (CategoricalActor, GaussianActor, ValueCritic, make_generator,
                       resolve_device)
from .rollout import RolloutBatch, RolloutBuffer

__all__ = ["ppo_loss", "ppo_update", "PPO", "make_vector_env"]

Schedule = float | Callable[[float], float]


def _positive(name: str, v: float, allow_zero: bool = False) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a number, got {v!r}") from exc
    if not math.isfinite(f) or f < 0 or (f == 0 and not allow_zero):
        raise ValueError(f"{name}: expected a {'non-negative' if allow_zero else 'positive'} "
                         f"finite number, got {v!r}")
    return f


def _int(name: str, v: int, minimum: int = 1) -> int:
    if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < minimum:
        raise ValueError(f"{name}: expected an int >= {minimum}, got {v!r}")
    return int(v)


def _evaluate(policy: Any, value: Any, mb: RolloutBatch
              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    if hasattr(policy, "evaluate_actions"):
        logp, ent = policy.evaluate_actions(mb)
    else:
        logp, ent = policy.log_prob_entropy(mb.obs, mb.actions)
    v_owner = policy if value is None else value
    if hasattr(v_owner, "evaluate_values"):
        v = v_owner.evaluate_values(mb)
    else:
        v = v_owner(mb.obs)
    return logp, ent, v


def ppo_loss(logp: torch.Tensor, entropy: torch.Tensor, values: torch.Tensor,
             old_log_probs: torch.Tensor, old_values: torch.Tensor, advantages: torch.Tensor,
             returns: torch.Tensor, *, clip: float, vf_coef: float = 0.5, ent_coef: float = 0.0,
             normalize_advantages: bool = True, clip_value: float | None = None,
             weights: torch.Tensor | None = None
             ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The clipped PPO loss of one minibatch (shared by ``ppo_update`` and the recurrent
    update). All inputs are ``(B,)`` tensors (the recurrent update flattens its ``(L, B)``
    chunks); ``weights (B,)``: optional 0/1 (or fractional) row weights, e.g. padding masks
    of sequence chunks (``None``: all rows count equally).

    ``L = -mean(min(r A, clip(r, 1-eps, 1+eps) A)) + vf_coef mean((R - V)^2) - ent_coef mean(H)``
    with ``r = exp(logp - old_logp)``, ``A`` normalised over the (weighted) rows when asked.
    Returns ``(loss, stats)`` with 0-dim detached ``policy_loss``, ``value_loss``,
    ``entropy``, ``approx_kl`` (``mean((r - 1) - log r)``) and ``clip_fraction``.
    """
    if weights is None:
        def mean(x: torch.Tensor) -> torch.Tensor:
            return x.mean()
        n_rows = advantages.numel()
    else:
        w_sum = weights.sum().clamp_min(1e-8)

        def mean(x: torch.Tensor) -> torch.Tensor:
            return (x * weights).sum() / w_sum
        n_rows = int((weights > 0).sum())
    adv = advantages
    if normalize_advantages and n_rows > 1:
        if weights is None:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        else:
            mu = mean(adv)
            std = mean((adv - mu).pow(2)).mul(n_rows / (n_rows - 1)).sqrt()  # unbiased
            adv = (adv - mu) / (std + 1e-8)
    log_ratio = logp - old_log_probs
    ratio = log_ratio.exp()
    pg = -mean(torch.min(adv * ratio, adv * ratio.clamp(1 - clip, 1 + clip)))
    v = values
    if clip_value is not None:
        v = old_values + (v - old_values).clamp(-clip_value, clip_value)
    vl = mean((returns - v).pow(2))
    el = mean(entropy)
    loss = pg + vf_coef * vl - ent_coef * el
    with torch.no_grad():
        stats = {"policy_loss": pg.detach(), "value_loss": vl.detach(), "entropy": el.detach(),
                 "approx_kl": mean((ratio - 1) - log_ratio),
                 "clip_fraction": mean(((ratio - 1).abs() > clip).to(ratio.dtype))}
    return loss, stats


def ppo_update(policy: Any, value: Any, optimizer: torch.optim.Optimizer,
               buffer: RolloutBuffer, *, clip: float = 0.2, vf_coef: float = 0.5,
               ent_coef: float = 0.0, max_grad_norm: float | None = 0.5, epochs: int = 10,
               minibatch: int = 64, normalize_advantages: bool = True,
               clip_value: float | None = None, target_kl: float | None = None,
               extra_loss: Callable[[RolloutBatch, Any], torch.Tensor] | None = None,
               generator: np.random.Generator | None = None) -> dict[str, float]:
    """``epochs`` passes of shuffled minibatches of ``minibatch`` rows over ``buffer``
    (GAE already computed). Gradients are clipped to ``max_grad_norm`` (``None``: off)
    over every parameter of ``optimizer``. ``clip_value``: optional clipping of the value
    prediction around the old value (off by default, as in SB3). ``target_kl``: stop
    the epochs early once a minibatch's approx KL exceeds ``1.5 * target_kl``.

    Returns means over minibatches: ``policy_loss``, ``value_loss``, ``entropy``,
    ``approx_kl`` (``mean((r - 1) - log r)``), ``clip_fraction``, ``extra_loss``,
    ``loss``, and ``n_updates`` (minibatches used), ``explained_variance``.
    """
    clip = _positive("clip", clip)
    vf_coef = _positive("vf_coef", vf_coef, allow_zero=True)
    ent_coef = float(ent_coef)
    if not math.isfinite(ent_coef):
        raise ValueError(f"ent_coef: expected a finite number, got {ent_coef!r}")
    if max_grad_norm is not None:
        max_grad_norm = _positive("max_grad_norm", max_grad_norm)
    epochs = _int("epochs", epochs)
    minibatch = _int("minibatch", minibatch)
    total = buffer.T * buffer.N
    if minibatch > total:
        raise ValueError(f"minibatch: {minibatch} exceeds the rollout size {total}")
    if clip_value is not None:
        clip_value = _positive("clip_value", clip_value)
    params = [p for g in optimizer.param_groups for p in g["params"]]
    rng = generator if generator is not None else np.random.default_rng()
    sums: dict[str, torch.Tensor] = {}
    n = 0
    stop = False
    for _ in range(epochs):
        for mb in buffer.get(minibatch, rng):
            logp, ent, v = _evaluate(policy, value, mb)
            loss, stats = ppo_loss(logp, ent, v, mb.log_probs, mb.values, mb.advantages,
                                   mb.returns, clip=clip, vf_coef=vf_coef, ent_coef=ent_coef,
                                   normalize_advantages=normalize_advantages,
                                   clip_value=clip_value)
            xl = extra_loss(mb, policy) if extra_loss is not None else torch.zeros(())
            if extra_loss is not None:
                if not isinstance(xl, torch.Tensor) or xl.numel() != 1:
                    raise ValueError("extra_loss: must return a scalar tensor")
                loss = loss + xl.reshape(())
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if max_grad_norm is not None:
                nn.utils.clip_grad_norm_(params, max_grad_norm)
            optimizer.step()
            stats["extra_loss"] = xl.detach().reshape(())
            stats["loss"] = loss.detach()
            for k, st in stats.items():
                sums[k] = sums.get(k, 0.0) + st.detach().float().cpu()
            n += 1
            if target_kl is not None and float(stats["approx_kl"]) > 1.5 * target_kl:
                stop = True
                break
        if stop:
            break
    out = {k: float(s) / n for k, s in sums.items()}
    out["n_updates"] = n
    var = float(np.var(buffer.returns))
    out["explained_variance"] = (float("nan") if var == 0 else
                                 1.0 - float(np.var(buffer.returns - buffer.values)) / var)
    return out


def make_vector_env(env: Any, n_envs: int = 1) -> gym.vector.VectorEnv:
    """A ``SyncVectorEnv`` with same-step autoreset (``info["final_obs"]``) from an env id,
    a zero-argument env factory or one env instance (``n_envs`` must then be 1); a
    ``VectorEnv`` is returned as it is (it must use ``AutoresetMode.SAME_STEP``)."""
    mode = gym.vector.AutoresetMode.SAME_STEP
    if isinstance(env, gym.vector.VectorEnv):
        if env.metadata.get("autoreset_mode") != mode:
            raise ValueError("env: a VectorEnv must use autoreset_mode=AutoresetMode.SAME_STEP")
        return env
    n_envs = _int("n_envs", n_envs)
    if isinstance(env, str):
        fns = [lambda: gym.make(env) for _ in range(n_envs)]
    elif isinstance(env, gym.Env):
        if n_envs != 1:
            raise ValueError("n_envs: one env instance gives one env; pass a factory for more")
        fns = [lambda: env]
    elif callable(env):
        fns = [env for _ in range(n_envs)]
    else:
        raise ValueError(f"env: expected an id, a factory, an Env or a VectorEnv, got {env!r}")
    return gym.vector.SyncVectorEnv(fns, autoreset_mode=mode)


class PPO:
    """PPO trainer for gymnasium envs with ``Discrete`` or ``Box`` actions.

    ``env``: an env id, a factory, an ``Env`` or a same-step-autoreset ``VectorEnv``
    (``n_envs`` copies are made from an id or factory). ``learning_rate`` and
    ``clip_range`` are floats or schedules of the remaining progress (1 -> 0), as in SB3.
    Box actions: Gaussian with a state-independent ``log_std``; the env gets the action
    clipped to its bounds, the buffer keeps the unclipped sample.
    """

    def __init__(self, env: Any, *, n_envs: int = 1, n_steps: int = 2048, batch_size: int = 64,
                 n_epochs: int = 10, learning_rate: Schedule = 3e-4, gamma: float = 0.99,
                 gae_lambda: float = 0.95, clip_range: Schedule = 0.2, ent_coef: float = 0.0,
                 vf_coef: float = 0.5, max_grad_norm: float | None = 0.5,
                 normalize_advantages: bool = True, hidden: Sequence[int] = (64, 64),
                 activation: type[nn.Module] = nn.Tanh, ortho_init: bool = True,
                 log_std_init: float = 0.0, adam_eps: float = 1e-5,
                 extra_loss: Callable[[RolloutBatch, Any], torch.Tensor] | None = None,
                 device: str | torch.device = "cpu", seed: int | None = None) -> None:
        self.env = make_vector_env(env, n_envs)
        self.n_envs = self.env.num_envs
        self.n_steps = _int("n_steps", n_steps)
        self.batch_size = _int("batch_size", batch_size)
        if self.batch_size > self.n_steps * self.n_envs:
            raise ValueError(f"batch_size: {batch_size} exceeds n_steps * n_envs = "
                             f"{self.n_steps * self.n_envs}")
        self.n_epochs = _int("n_epochs", n_epochs)
        self.learning_rate = learning_rate
        self.clip_range = clip_range
        self._lr(1.0)
        self._clip(1.0)
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma: expected a value in [0, 1], got {gamma!r}")
        self.gamma, self.gae_lambda = float(gamma), float(gae_lambda)
        self.ent_coef, self.vf_coef = float(ent_coef), _positive("vf_coef", vf_coef, True)
        self.max_grad_norm = max_grad_norm
        self.normalize_advantages = normalize_advantages
        self.extra_loss = extra_loss
        self.device = resolve_device(device)
        self.seed = seed
        self.generator = make_generator(seed, self.device)
        self.np_rng = np.random.default_rng(seed)
        obs_space = self.env.single_observation_space
        act_space = self.env.single_action_space
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError("env: PPO needs a flat Box observation space")
        obs_dim = int(obs_space.shape[0])
        init_gen = make_generator(seed, "cpu") if seed is not None else None
        if isinstance(act_space, gym.spaces.Discrete):
            self.discrete = True
            self.actor: nn.Module = CategoricalActor(obs_dim, int(act_space.n), hidden, activation,
                                                     ortho_init=ortho_init, generator=init_gen)
            action_shape: tuple[int, ...] = ()
            action_dtype: Any = np.int64
        elif isinstance(act_space, gym.spaces.Box) and len(act_space.shape) == 1:
            self.discrete = False
            self.actor = GaussianActor(obs_dim, int(act_space.shape[0]), hidden, activation,
                                       log_std_init=log_std_init, ortho_init=ortho_init,
                                       generator=init_gen)
            action_shape = (int(act_space.shape[0]),)
            action_dtype = np.float32
            self._low, self._high = act_space.low, act_space.high
        else:
            raise ValueError(f"env: unsupported action space {act_space}")
        self.critic = ValueCritic(obs_dim, hidden, activation, ortho_init=ortho_init,
                                  generator=init_gen)
        self.actor.to(self.device)
        self.critic.to(self.device)
        self.optimizer = torch.optim.Adam(
            [*self.actor.parameters(), *self.critic.parameters()], lr=self._lr(1.0),
            eps=_positive("adam_eps", adam_eps))
        self.buffer = RolloutBuffer(self.n_steps, self.n_envs, obs_dim, action_shape,
                                    gamma=self.gamma, gae_lambda=self.gae_lambda,
                                    device=self.device, action_dtype=action_dtype)
        self.num_timesteps = 0
        self._obs: np.ndarray | None = None
        self._ep_ret = np.zeros(self.n_envs)
        self.episode_returns: list[float] = []
        self.last_stats: dict[str, float] = {}

    def _lr(self, progress: float) -> float:
        lr = self.learning_rate(progress) if callable(self.learning_rate) else self.learning_rate
        return _positive("learning_rate", lr)

    def _clip(self, progress: float) -> float:
        c = self.clip_range(progress) if callable(self.clip_range) else self.clip_range
        return _positive("clip_range", c)

    @torch.inference_mode()
    def _policy_step(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        a, logp = self.actor.sample(o, generator=self.generator)
        v = self.critic(o)
        return a.cpu().numpy(), logp.cpu().numpy(), v.cpu().numpy()

    @torch.inference_mode()
    def _values(self, obs: np.ndarray) -> np.ndarray:
        return self.critic(torch.as_tensor(obs, dtype=torch.float32, device=self.device)).cpu().numpy()

    @torch.inference_mode()
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Env action(s) for ``obs (O,)`` or ``(B, O)`` (Box: clipped to the bounds)."""
        o = torch.as_tensor(np.asarray(obs), dtype=torch.float32, device=self.device)
        single = o.dim() == 1
        a, _ = self.actor.sample(o.reshape(1, -1) if single else o, deterministic=deterministic,
                                 generator=self.generator)
        out = a.cpu().numpy()
        if not self.discrete:
            out = np.clip(out, self._low, self._high)
        return out[0] if single else out

    def collect_rollout(self) -> None:
        """Fills the buffer with ``n_steps`` steps of every env and computes GAE."""
        if self._obs is None:
            self._obs, _ = self.env.reset(seed=self.seed)
        buf = self.buffer
        buf.reset()
        obs = self._obs
        for _ in range(self.n_steps):
            a, logp, v = self._policy_step(obs)
            env_a = a if self.discrete else np.clip(a, self._low, self._high)
            next_obs, r, term, trunc, info = self.env.step(env_a)
            self._ep_ret += r
            done = np.logical_or(term, trunc)
            trunc_only = np.logical_and(trunc, ~term)
            fv = None
            if trunc_only.any():
                fv = np.zeros(self.n_envs, np.float32)
                idx = np.flatnonzero(trunc_only)
                fv[idx] = self._values(np.stack([info["final_obs"][i] for i in idx]))
            buf.add(obs, a, r, done, v, logp, truncated=trunc_only, final_values=fv)
            for i in np.flatnonzero(done):
                self.episode_returns.append(float(self._ep_ret[i]))
                self._ep_ret[i] = 0.0
            obs = next_obs
            self.num_timesteps += self.n_envs
        self._obs = obs
        buf.compute_returns_and_advantages(self._values(obs))

    def train(self, progress_remaining: float) -> dict[str, float]:
        """One PPO update on the collected rollout at the given remaining progress."""
        for g in self.optimizer.param_groups:
            g["lr"] = self._lr(progress_remaining)
        self.last_stats = ppo_update(
            self.actor, self.critic, self.optimizer, self.buffer,
            clip=self._clip(progress_remaining), vf_coef=self.vf_coef, ent_coef=self.ent_coef,
            max_grad_norm=self.max_grad_norm, epochs=self.n_epochs, minibatch=self.batch_size,
            normalize_advantages=self.normalize_advantages, extra_loss=self.extra_loss,
            generator=self.np_rng)
        return self.last_stats

    def learn(self, total_timesteps: int) -> PPO:
        """Alternates rollouts and updates until ``total_timesteps`` env steps (all envs)."""
        total = _int("total_timesteps", total_timesteps)
        start = self.num_timesteps
        while self.num_timesteps - start < total:
            # schedules are read at the progress before the rollout (always > 0; SB3 reads
            # them after it, one rollout later, which can go below 0 at the end)
            progress = 1.0 - (self.num_timesteps - start) / total
            self.collect_rollout()
            self.train(progress)
        return self

    def state_dict(self) -> dict[str, Any]:
        """Networks, optimizer, counters and the torch generator state (torch.save-able,
        loadable with ``weights_only=True``)."""
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "optimizer": self.optimizer.state_dict(), "num_timesteps": self.num_timesteps,
                "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.num_timesteps = int(state["num_timesteps"])
        self.generator.set_state(state["generator"])
