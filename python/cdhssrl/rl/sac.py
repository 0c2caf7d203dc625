"""Soft Actor-Critic (Haarnoja et al., 2018): ``SACLearner`` (the update) and ``SAC`` (trainer).

One update on a ``ReplayBatch`` (``B`` rows)::

    alpha = exp(log_alpha)                                  (value before this update)
    a~, logp~ = pi(s)                                       (reparameterised, tanh-squashed)
    y   = r + d (1 - term) [min_i Qt_i(s', a') - alpha logp(a'|s')],  a' ~ pi(s')
    L_Q = 1/2 sum_i mean((Q_i(s, a) - y)^2)                 -> critic step
    L_pi = mean(alpha logp~ - min_i Q_i(s, a~))             (critic after its step)
    L_alpha = -mean(log_alpha (logp~ + target_entropy))     -> actor+alpha step
    Qt <- (1 - tau) Qt + tau Q

``d`` is ``batch.discounts`` (``gamma`` of the buffer, ``gamma**m`` for n-step rows).
This is the order and the losses of SB3's SAC. Speed: both Q heads are one batched
network (``TwinQCritic``); the actor and ``log_alpha`` share one Adam (per-parameter, so
identical to two Adams with the same settings) and one backward; critic parameters do not
accumulate gradients in the actor loss; fused Adam on CPU and CUDA; the target update is
one ``torch._foreach_lerp_``; statistics are returned as tensors (no host sync) only when
asked.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from .buffers import ReplayBatch, ReplayBuffer
from .networks import SquashedGaussianActor, TwinQCritic, make_generator, resolve_device

__all__ = ["SACLearner", "SAC"]


def _pos(name: str, v: float, lo_open: bool = True, hi: float | None = None) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a number, got {v!r}") from exc
    if not math.isfinite(f) or f < 0 or (lo_open and f == 0) or (hi is not None and f > hi):
        raise ValueError(f"{name}: out of range: {v!r}")
    return f


def _adam(params: list[nn.Parameter], lr: float, device: torch.device) -> torch.optim.Adam:
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError):  # a build without fused Adam for this device
        return torch.optim.Adam(params, lr=lr)


def _generators(seed: int | torch.Generator | None, device: torch.device
                ) -> tuple[torch.Generator | None, torch.Generator]:
    """(CPU generator for the network init, generator on ``device`` for the noise)."""
    if seed is None:
        return None, make_generator(None, device)
    if isinstance(seed, torch.Generator):
        init = seed if seed.device.type == "cpu" else None
        draw = int(torch.randint(0, 2**62, (1,), generator=seed, device=seed.device))
        noise = seed if seed.device == device else make_generator(draw, device)
        return (init if init is not None else make_generator(draw + 1, "cpu")), noise
    return make_generator(seed, "cpu"), make_generator(int(seed) + 1, device)


class SACLearner:
    """SAC networks, optimizers and the update.

    Args:
        obs_dim, act_dim: sizes (actions live in ``(-1, 1)^act_dim``; rescale outside).
        hidden, activation: actor and critic MLPs (SB3: 256-256 ReLU).
        lr: Adam learning rate of actor, critics and alpha (SB3: 3e-4).
        tau: polyak factor of the target critics (0.005).
        init_alpha: initial entropy coefficient (SB3: 1.0).
        target_entropy: ``None`` -> ``-act_dim``.
        learn_alpha: ``False`` keeps alpha at ``init_alpha``.
        cond_dim: size of an optional conditioning input (one-hot option).
        device, seed: ``"cpu"``, ``"cuda"``, ``"auto"``; an int or ``torch.Generator``
            (network init and all sampling noise).
    """

    def __init__(self, obs_dim: int, act_dim: int, *, hidden: Sequence[int] = (256, 256),
                 activation: type[nn.Module] = nn.ReLU, lr: float = 3e-4, tau: float = 0.005,
                 init_alpha: float = 1.0, target_entropy: float | None = None,
                 learn_alpha: bool = True, cond_dim: int = 0,
                 device: str | torch.device = "cpu",
                 seed: int | torch.Generator | None = None) -> None:
        self.lr = _pos("lr", lr)
        self.tau = _pos("tau", tau, hi=1.0)
        _pos("init_alpha", init_alpha)
        self.device = resolve_device(device)
        self.act_dim = int(act_dim)
        self.cond_dim = int(cond_dim)
        init_gen, self.generator = _generators(seed, self.device)
        if activation is nn.ReLU:  # in place: one allocation less per layer, same values
            activation = functools.partial(nn.ReLU, inplace=True)  # type: ignore[assignment]
        self.actor = SquashedGaussianActor(obs_dim, act_dim, hidden, activation, cond_dim,
                                           generator=init_gen).to(self.device)
        self.critic = TwinQCritic(obs_dim, act_dim, hidden, activation, cond_dim,
                                  generator=init_gen).to(self.device)
        self.critic_target = TwinQCritic(obs_dim, act_dim, hidden, activation, cond_dim,
                                         generator=init_gen).to(self.device)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(init_alpha), device=self.device),
                                      requires_grad=learn_alpha)
        self.learn_alpha = bool(learn_alpha)
        self.target_entropy = float(-act_dim if target_entropy is None else target_entropy)
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())
        actor_params = list(self.actor.parameters()) + ([self.log_alpha] if learn_alpha else [])
        self.actor_optimizer = _adam(actor_params, self.lr, self.device)
        self.critic_optimizer = _adam(self._critic_params, self.lr, self.device)
        self.n_updates = 0

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    def update(self, batch: ReplayBatch, cond: torch.Tensor | None = None,
               next_cond: torch.Tensor | None = None, *, stats: bool = True,
               actor_transform: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]] | None = None
               ) -> dict[str, torch.Tensor]:
        """One gradient step of critics, actor and alpha, then the target update.

        ``cond``/``next_cond (B, C)``: conditioning of ``obs``/``next_obs`` when
        ``cond_dim > 0``. ``actor_transform(a_pi) -> (a_exec, penalty)``: the actor is
        scored on the action that would be EXECUTED, ``Q(s, a_exec)`` minus a per-row
        ``penalty (B,)`` (e.g. a differentiable safety projection and its correction
        cost), instead of ``Q(s, a_pi)``. Returns 0-dim tensors (``critic_loss``,
        ``actor_loss``, ``alpha_loss``, ``alpha``, ``q``, ``entropy``) without a host sync;
        ``stats=False`` returns an empty dict.
        """
        obs, next_obs = batch.obs, batch.next_obs
        alpha = self.log_alpha.detach().exp()
        a_pi, logp_pi = self.actor(obs, cond, generator=self.generator)
        with torch.no_grad():
            a_next, logp_next = self.actor(next_obs, next_cond, generator=self.generator)
            q_next = self.critic_target.all_q(next_obs, a_next, next_cond).amin(0)
            y = batch.rewards + batch.discounts * (1.0 - batch.terminated) * (
                q_next - alpha * logp_next)
        q = self.critic.all_q(obs, batch.actions, cond)
        critic_loss = 0.5 * (q - y).pow(2).mean(1).sum()
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()

        for p in self._critic_params:
            p.requires_grad_(False)
        if actor_transform is not None:
            a_exec, penalty = actor_transform(a_pi)
            q_pi = self.critic.all_q(obs, a_exec, cond).amin(0) - penalty
        else:
            q_pi = self.critic.all_q(obs, a_pi, cond).amin(0)
        for p in self._critic_params:
            p.requires_grad_(True)
        actor_loss = (alpha * logp_pi - q_pi).mean()
        loss = actor_loss
        if self.learn_alpha:
            alpha_loss = -(self.log_alpha * (logp_pi.detach() + self.target_entropy)).mean()
            loss = loss + alpha_loss
        self.actor_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.actor_optimizer.step()
        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._critic_params, self.tau)
        self.n_updates += 1
        if not stats:
            return {}
        return {"critic_loss": critic_loss.detach(), "actor_loss": actor_loss.detach(),
                "alpha_loss": (alpha_loss.detach() if self.learn_alpha else torch.zeros(())),
                "alpha": alpha, "q": q.detach().mean(), "entropy": -logp_pi.detach().mean()}

    @torch.inference_mode()
    def act(self, obs: np.ndarray | torch.Tensor, deterministic: bool = False,
            cond: torch.Tensor | None = None) -> np.ndarray:
        """``obs (O,)`` -> ``(A,)``, or ``(B, O)`` -> ``(B, A)``; actions in ``(-1, 1)``."""
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        single = o.dim() == 1
        if single:
            o = o.unsqueeze(0)
            if cond is not None:
                cond = cond.reshape(1, -1)
        a, _ = self.actor(o, cond, deterministic=deterministic, with_log_prob=False,
                          generator=self.generator)
        out = a.cpu().numpy()
        return out[0] if single else out

    def state_dict(self) -> dict[str, Any]:
        """Networks, optimizers, ``log_alpha``, the update count and the generator state."""
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "critic_target": self.critic_target.state_dict(),
                "log_alpha": self.log_alpha.detach().clone(),
                "actor_optimizer": self.actor_optimizer.state_dict(),
                "critic_optimizer": self.critic_optimizer.state_dict(),
                "n_updates": self.n_updates, "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.n_updates = int(state["n_updates"])
        self.generator.set_state(state["generator"])


class SAC:
    """SAC trainer for a gymnasium env with a ``Box`` action space (one env).

    Defaults are SB3's: buffer 1e6, learning_starts 100 (uniform random actions before),
    batch 256, tau 0.005, gamma 0.99, train_freq 1, gradient_steps 1, lr 3e-4, automatic
    entropy with target ``-dim(A)``. Actions are squashed to ``(-1, 1)`` and rescaled
    affinely to the action bounds; the buffer stores the ``(-1, 1)`` action.
    Training statistics are read back every ``stats_every`` updates (``last_stats``).
    """

    def __init__(self, env: Any, *, learning_rate: float = 3e-4, buffer_size: int = 1_000_000,
                 learning_starts: int = 100, batch_size: int = 256, tau: float = 0.005,
                 gamma: float = 0.99, train_freq: int = 1, gradient_steps: int = 1,
                 hidden: Sequence[int] = (256, 256), init_alpha: float = 1.0,
                 target_entropy: float | None = None, stats_every: int = 100,
                 device: str | torch.device = "cpu", seed: int | None = None) -> None:
        if isinstance(env, str):
            env = gym.make(env)
        elif not isinstance(env, gym.Env) and callable(env):
            env = env()
        if not isinstance(env, gym.Env):
            raise ValueError(f"env: expected an id, a factory or an Env, got {env!r}")
        if not isinstance(env.action_space, gym.spaces.Box) or len(env.action_space.shape) != 1:
            raise ValueError("env: SAC needs a flat Box action space")
        if not isinstance(env.observation_space, gym.spaces.Box) or \
                len(env.observation_space.shape) != 1:
            raise ValueError("env: SAC needs a flat Box observation space")
        for name, v, lo in (("buffer_size", buffer_size, 1), ("learning_starts", learning_starts, 0),
                            ("batch_size", batch_size, 1), ("train_freq", train_freq, 1),
                            ("gradient_steps", gradient_steps, 1), ("stats_every", stats_every, 1)):
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < lo:
                raise ValueError(f"{name}: expected an int >= {lo}, got {v!r}")
        if batch_size > buffer_size:
            raise ValueError(f"batch_size: {batch_size} exceeds buffer_size {buffer_size}")
        self.env = env
        obs_dim = int(env.observation_space.shape[0])
        act_dim = int(env.action_space.shape[0])
        self.low = env.action_space.low.astype(np.float64)
        self.high = env.action_space.high.astype(np.float64)
        if not (np.all(np.isfinite(self.low)) and np.all(np.isfinite(self.high))):
            raise ValueError("env: SAC needs finite action bounds")
        self.gamma = _pos("gamma", gamma, lo_open=False, hi=1.0)
        self.learning_starts, self.batch_size = int(learning_starts), int(batch_size)
        self.train_freq, self.gradient_steps = int(train_freq), int(gradient_steps)
        self.stats_every = int(stats_every)
        self.seed = seed
        self.learner = SACLearner(obs_dim, act_dim, hidden=hidden, lr=learning_rate, tau=tau,
                                  init_alpha=init_alpha, target_entropy=target_entropy,
                                  device=device, seed=seed)
        self.buffer = ReplayBuffer(int(buffer_size), obs_dim, act_dim, device=self.learner.device,
                                   seed=seed, gamma=self.gamma)
        self.np_rng = np.random.default_rng(None if seed is None else seed + 7)
        self.num_timesteps = 0
        self._obs: np.ndarray | None = None
        self._ep_ret = 0.0
        self.episode_returns: list[float] = []
        self.last_stats: dict[str, float] = {}

    def _to_env(self, a: np.ndarray) -> np.ndarray:
        return (self.low + 0.5 * (a + 1.0) * (self.high - self.low)).astype(
            self.env.action_space.dtype)

    def learn(self, total_timesteps: int, callback: Callable[[SAC], None] | None = None) -> SAC:
        """Runs ``total_timesteps`` env steps, updating after every ``train_freq`` steps
        once more than ``learning_starts`` steps were taken."""
        if not isinstance(total_timesteps, (int, np.integer)) or total_timesteps < 1:
            raise ValueError(f"total_timesteps: expected an int >= 1, got {total_timesteps!r}")
        if self._obs is None:
            self._obs, _ = self.env.reset(seed=self.seed)
        obs = self._obs
        learner, buf = self.learner, self.buffer
        act_dim = learner.act_dim
        pending: dict[str, torch.Tensor] | None = None
        for _ in range(int(total_timesteps)):
            if self.num_timesteps < self.learning_starts:
                a = self.np_rng.uniform(-1.0, 1.0, act_dim).astype(np.float32)
            else:
                a = learner.act(obs)
            next_obs, r, term, trunc, _info = self.env.step(self._to_env(a))
            buf.add(obs, a, r, next_obs, term, truncated=trunc)
            self._ep_ret += float(r)
            self.num_timesteps += 1
            if term or trunc:
                self.episode_returns.append(self._ep_ret)
                self._ep_ret = 0.0
                obs, _ = self.env.reset()
            else:
                obs = next_obs
            if self.num_timesteps > self.learning_starts and self.num_timesteps % self.train_freq == 0:
                for _ in range(self.gradient_steps):
                    want = (learner.n_updates + 1) % self.stats_every == 0
                    s = learner.update(buf.sample(self.batch_size), stats=want)
                    if want:
                        pending = s
                if pending is not None:
                    self.last_stats = {k: float(v) for k, v in pending.items()}
                    pending = None
            if callback is not None:
                callback(self)
        self._obs = obs
        return self

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Env-scaled action for ``obs (O,)``."""
        return self._to_env(self.learner.act(obs, deterministic))

    def state_dict(self) -> dict[str, Any]:
        return {"learner": self.learner.state_dict(), "num_timesteps": self.num_timesteps}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.learner.load_state_dict(state["learner"])
        self.num_timesteps = int(state["num_timesteps"])
