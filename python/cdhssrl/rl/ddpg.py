"""Deterministic policy gradients: ``DeterministicActor``, ``DDPGLearner`` (DDPG, with a TD3
option) and the ``DDPG``/``TD3`` trainers for one gymnasium env with a ``Box`` action space.

References: Lillicrap et al., "Continuous control with deep reinforcement learning", ICLR
2016, arXiv:1509.02971 (DDPG); Fujimoto et al., "Addressing Function Approximation Error in
Actor-Critic Methods", ICML 2018, arXiv:1802.09477 (TD3: clipped double Q, target policy
smoothing, delayed actor updates).

One update on a ``ReplayBatch`` (actions in ``(-1, 1)^A``; ``d = batch.discounts``)::

    a' = mu_t(s')  [TD3: clip(a' + clip(N(0, sigma~^2), -c, c), -1, 1)]
    y  = r + d (1 - term) min_i Qt_i(s', a')         (one critic for DDPG)
    L_Q = sum_i mean(w (Q_i(s, a) - y)^2)            (w: PER importance weights)
    every ``policy_delay`` updates (1 for DDPG, 2 for TD3):
        L_mu = mean(-Q_1(s, mu(s)) + penalty(mu(s), batch))
        mu_t, Qt <- Polyak(tau)

``penalty`` is an optional hook ``(a_pi (B, A), batch) -> (B,)``; ``action_change_penalty``
builds the I-DDPG one, ``coef * ||a_pi - a_prev||^2`` with ``a_prev`` the previous action
stored as the buffer extra ``"prev_action"``.

This is the order and the losses of SB3's TD3 (its DDPG is TD3 with one critic, no
smoothing and ``policy_delay=1``).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from ._util import check_float, check_int, make_env
from .buffers import PrioritizedReplayBuffer, ReplayBatch, ReplayBuffer
from .networks import TwinQCritic, _cat_cond, _check_dim, mlp, resolve_device
from .sac import _adam, _generators

__all__ = ["DeterministicActor", "DDPGLearner", "DDPG", "TD3", "action_change_penalty"]

Penalty = Callable[[torch.Tensor, ReplayBatch], torch.Tensor]


class DeterministicActor(nn.Module):
    """``mu(s) = tanh(mlp(s))``: ``obs (B, O)`` [, ``cond (B, C)``] -> ``(B, A)`` in
    ``(-1, 1)``; optional ``encoder`` in front (``obs -> (B, encoder.out_dim)``)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (400, 300),
                 activation: type[nn.Module] = nn.ReLU, cond_dim: int = 0,
                 encoder: nn.Module | None = None,
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.obs_dim = _check_dim("obs_dim", obs_dim)
        self.act_dim = _check_dim("act_dim", act_dim)
        self.cond_dim = _check_dim("cond_dim", cond_dim, 0)
        self.encoder = encoder
        feat = self.obs_dim if encoder is None else _check_dim(
            "encoder.out_dim", getattr(encoder, "out_dim", 0))
        self.net = mlp(feat + self.cond_dim, act_dim, hidden, activation,
                       output_activation=nn.Tanh, generator=generator)

    def forward(self, obs: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        x = self.encoder(obs) if self.encoder is not None else obs
        return self.net(_cat_cond(x, cond, self.cond_dim))


def action_change_penalty(coef: float, key: str = "prev_action") -> Penalty:
    """The I-DDPG actor penalty ``coef * ||a_pi - a_prev||_2^2`` per row, ``a_prev`` from
    ``batch.extras[key]`` (the action executed one step before ``batch.actions``)."""
    c = check_float("coef", coef)

    def penalty(a_pi: torch.Tensor, batch: ReplayBatch) -> torch.Tensor:
        if key not in batch.extras:
            raise ValueError(f"batch: the penalty needs the buffer extra {key!r}")
        return c * (a_pi - batch.extras[key]).pow(2).sum(-1)
    return penalty


class DDPGLearner:
    """Actor, critic(s), targets, optimizers and the DDPG/TD3 update.

    Args:
        obs_dim, act_dim: sizes (actions in ``(-1, 1)^act_dim``; rescale outside).
        hidden, activation: actor and critic MLPs (SB3's TD3/DDPG: 400-300 ReLU).
        lr: Adam learning rate of actor and critics (SB3: 1e-3).
        tau: Polyak factor of both targets (0.005).
        td3: twin critics (``n_critics=2``), target policy smoothing and
            ``policy_delay=2``; ``False``: DDPG (one critic, no smoothing, delay 1).
        n_critics, policy_delay, target_noise, target_noise_clip: override the TD3/DDPG
            choice (TD3 paper: 2, 2, 0.2, 0.5).
        penalty: optional actor penalty hook (``action_change_penalty``).
        cond_dim: conditioning vector size of actor and critics.
        encoder: optional module in front of the actor (the critics read the raw obs).
        device, seed: as in ``SACLearner``.
    """

    def __init__(self, obs_dim: int, act_dim: int, *, hidden: Sequence[int] = (400, 300),
                 activation: type[nn.Module] = nn.ReLU, lr: float = 1e-3, tau: float = 0.005,
                 td3: bool = True, n_critics: int | None = None, policy_delay: int | None = None,
                 target_noise: float | None = None, target_noise_clip: float = 0.5,
                 penalty: Penalty | None = None, cond_dim: int = 0,
                 encoder: nn.Module | None = None, device: str | torch.device = "cpu",
                 seed: int | torch.Generator | None = None) -> None:
        self.lr = check_float("lr", lr, 0.0, lo_open=True)
        self.tau = check_float("tau", tau, 0.0, 1.0, lo_open=True)
        self.td3 = bool(td3)
        self.n_critics = check_int("n_critics", n_critics if n_critics is not None
                                   else (2 if td3 else 1))
        self.policy_delay = check_int("policy_delay", policy_delay if policy_delay is not None
                                      else (2 if td3 else 1))
        self.target_noise = check_float("target_noise", target_noise if target_noise is not None
                                        else (0.2 if td3 else 0.0))
        self.target_noise_clip = check_float("target_noise_clip", target_noise_clip)
        self.penalty = penalty
        self.device = resolve_device(device)
        self.act_dim = _check_dim("act_dim", act_dim)
        self.cond_dim = int(cond_dim)
        init_gen, self.generator = _generators(seed, self.device)
        self.actor = DeterministicActor(obs_dim, act_dim, hidden, activation, cond_dim,
                                        encoder=encoder, generator=init_gen).to(self.device)
        self.critic = TwinQCritic(obs_dim, act_dim, hidden, activation, cond_dim,
                                  n=self.n_critics, generator=init_gen).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self._critic_params = list(self.critic.parameters())
        self._actor_params = list(self.actor.parameters())
        self._online = self._actor_params + self._critic_params
        self._targets = list(self.actor_target.parameters()) + list(self.critic_target.parameters())
        self.actor_optimizer = _adam(self._actor_params, self.lr, self.device)
        self.critic_optimizer = _adam(self._critic_params, self.lr, self.device)
        self.n_updates = 0

    def smoothed_target_action(self, next_obs: torch.Tensor,
                               next_cond: torch.Tensor | None = None) -> torch.Tensor:
        """``mu_t(s')`` plus the clipped smoothing noise (TD3), clipped to ``[-1, 1]``."""
        a = self.actor_target(next_obs, next_cond)
        if self.target_noise > 0:
            noise = torch.randn(a.shape, generator=self.generator, device=a.device, dtype=a.dtype)
            noise = (noise * self.target_noise).clamp(-self.target_noise_clip,
                                                      self.target_noise_clip)
            a = (a + noise).clamp(-1.0, 1.0)
        return a

    def target(self, batch: ReplayBatch, next_cond: torch.Tensor | None = None) -> torch.Tensor:
        with torch.no_grad():
            a_next = self.smoothed_target_action(batch.next_obs, next_cond)
            q_next = self.critic_target.all_q(batch.next_obs, a_next, next_cond).amin(0)
            return batch.rewards + batch.discounts * (1.0 - batch.terminated) * q_next

    def update(self, batch: ReplayBatch, cond: torch.Tensor | None = None,
               next_cond: torch.Tensor | None = None, *, stats: bool = True
               ) -> dict[str, torch.Tensor]:
        """One critic step; every ``policy_delay``-th call also an actor step and the Polyak
        update of both targets. Returns ``td_error (B,)`` (first critic minus target,
        detached, for PER) and, with ``stats``, 0-dim ``critic_loss``, ``q`` and, when this
        call stepped the actor, ``actor_loss`` and ``penalty`` (mean)."""
        y = self.target(batch, next_cond)
        q = self.critic.all_q(batch.obs, batch.actions, cond)
        critic_loss = (batch.weights * (q - y).pow(2)).mean(1).sum()
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        self.n_updates += 1
        out = {"td_error": (q[0] - y).detach()}
        if self.n_updates % self.policy_delay == 0:
            for p in self._critic_params:
                p.requires_grad_(False)
            a_pi = self.actor(batch.obs, cond)
            q_pi = self.critic.head_q(batch.obs, a_pi, cond, 0)
            for p in self._critic_params:
                p.requires_grad_(True)
            pen = (self.penalty(a_pi, batch) if self.penalty is not None
                   else torch.zeros((), device=q_pi.device))
            actor_loss = (-q_pi + pen).mean()
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_optimizer.step()
            with torch.no_grad():
                torch._foreach_lerp_(self._targets, self._online, self.tau)
            if stats:
                out.update(actor_loss=actor_loss.detach(), penalty=pen.detach().mean())
        if stats:
            out.update(critic_loss=critic_loss.detach(), q=q.detach().mean())
        return out

    @torch.inference_mode()
    def act(self, obs: np.ndarray | torch.Tensor, noise: float = 0.0,
            cond: torch.Tensor | None = None) -> np.ndarray:
        """``mu(obs)`` plus ``N(0, noise^2)`` (drawn from the learner's generator), clipped
        to ``[-1, 1]``: ``obs (O,)`` -> ``(A,)``, ``(B, O)`` -> ``(B, A)``."""
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        single = o.dim() == 1
        if single:
            o = o.unsqueeze(0)
            if cond is not None:
                cond = cond.reshape(1, -1)
        a = self.actor(o, cond)
        if check_float("noise", noise) > 0:
            a = (a + noise * torch.randn(a.shape, generator=self.generator, device=a.device)
                 ).clamp(-1.0, 1.0)
        out = a.cpu().numpy()
        return out[0] if single else out

    def state_dict(self) -> dict[str, Any]:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "actor_target": self.actor_target.state_dict(),
                "critic_target": self.critic_target.state_dict(),
                "actor_optimizer": self.actor_optimizer.state_dict(),
                "critic_optimizer": self.critic_optimizer.state_dict(),
                "n_updates": self.n_updates, "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.n_updates = int(state["n_updates"])
        self.generator.set_state(state["generator"])


class DDPG:
    """DDPG trainer (``td3=True``: TD3) for a gymnasium env with a flat ``Box`` action space.

    Defaults are SB3's DDPG/TD3: buffer 1e6, learning_starts 100 (uniform random actions
    before), batch 256, tau 0.005, gamma 0.99, train_freq 1, gradient_steps 1, lr 1e-3,
    400-300 ReLU networks; exploration: Gaussian noise of std ``action_noise`` (in the
    ``(-1, 1)`` action scale, SB3's ``NormalActionNoise`` on the scaled action; default 0.1)
    added to ``mu(s)`` and clipped.

    ``train_freq``: an int (env steps) or ``"episode"`` (train at each episode end);
    ``gradient_steps=-1``: as many gradient steps as env steps since the last training
    (the zoo's Pendulum setting ``train_freq: [1, "episode"], gradient_steps: -1``).
    ``prioritized``: PER (``per_alpha``, ``per_beta`` annealed to 1 over
    ``per_beta_steps`` samples). ``action_change_coef > 0``: the buffer stores the previous
    executed action (zeros at an episode start) as the extra ``"prev_action"`` and the actor
    pays ``coef * ||mu(s) - a_prev||^2`` (I-DDPG).
    """

    def __init__(self, env: Any, *, td3: bool = False, learning_rate: float = 1e-3,
                 buffer_size: int = 1_000_000, learning_starts: int = 100,
                 batch_size: int = 256, tau: float = 0.005, gamma: float = 0.99,
                 train_freq: int | str = 1, gradient_steps: int = 1,
                 action_noise: float = 0.1, hidden: Sequence[int] = (400, 300),
                 policy_delay: int | None = None, target_noise: float | None = None,
                 target_noise_clip: float = 0.5, n_step: int = 1, prioritized: bool = False,
                 per_alpha: float = 0.6, per_beta: float = 0.4, per_beta_steps: int = 100_000,
                 action_change_coef: float = 0.0, encoder: nn.Module | None = None,
                 device: str | torch.device = "cpu", seed: int | None = None) -> None:
        self.env = make_env(env)
        space = self.env.action_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError("env: DDPG/TD3 needs a flat Box action space")
        obs_space = self.env.observation_space
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError("env: DDPG/TD3 needs a flat Box observation space")
        self.low = space.low.astype(np.float64)
        self.high = space.high.astype(np.float64)
        if not (np.all(np.isfinite(self.low)) and np.all(np.isfinite(self.high))):
            raise ValueError("env: DDPG/TD3 needs finite action bounds")
        buffer_size = check_int("buffer_size", buffer_size)
        self.learning_starts = check_int("learning_starts", learning_starts, 0)
        self.batch_size = check_int("batch_size", batch_size)
        if self.batch_size > buffer_size:
            raise ValueError(f"batch_size: {batch_size} exceeds buffer_size {buffer_size}")
        if train_freq != "episode":
            check_int("train_freq", train_freq)
        self.train_freq = train_freq
        if gradient_steps != -1:
            check_int("gradient_steps", gradient_steps)
        self.gradient_steps = int(gradient_steps)
        self.gamma = check_float("gamma", gamma, 0.0, 1.0)
        self.action_noise = check_float("action_noise", action_noise)
        self.action_change_coef = check_float("action_change_coef", action_change_coef)
        self.seed = seed
        obs_dim = int(obs_space.shape[0])
        self.act_dim = int(space.shape[0])
        penalty = (action_change_penalty(self.action_change_coef)
                   if self.action_change_coef > 0 else None)
        self.learner = DDPGLearner(obs_dim, self.act_dim, hidden=hidden, lr=learning_rate,
                                   tau=tau, td3=td3, policy_delay=policy_delay,
                                   target_noise=target_noise,
                                   target_noise_clip=target_noise_clip, penalty=penalty,
                                   encoder=encoder, device=device, seed=seed)
        extras = {"prev_action": (self.act_dim,)} if penalty is not None else None
        kw = dict(device=self.learner.device, seed=seed, gamma=self.gamma,
                  n_step=check_int("n_step", n_step), extras=extras)
        if prioritized:
            self.buffer: ReplayBuffer = PrioritizedReplayBuffer(
                buffer_size, obs_dim, self.act_dim, alpha=per_alpha, beta=per_beta,
                beta_steps=per_beta_steps, **kw)
        else:
            self.buffer = ReplayBuffer(buffer_size, obs_dim, self.act_dim, **kw)
        self.np_rng = np.random.default_rng(None if seed is None else seed + 7)
        self.num_timesteps = 0
        self._obs: np.ndarray | None = None
        self._prev = np.zeros(self.act_dim, np.float32)
        self._ep_ret = 0.0
        self._since_train = 0
        self.episode_returns: list[float] = []
        self.last_stats: dict[str, float] = {}

    def _to_env(self, a: np.ndarray) -> np.ndarray:
        return (self.low + 0.5 * (a + 1.0) * (self.high - self.low)).astype(
            self.env.action_space.dtype)

    def _train(self, n: int) -> None:
        learner, buf = self.learner, self.buffer
        per = isinstance(buf, PrioritizedReplayBuffer)
        s: dict[str, torch.Tensor] = {}
        for i in range(n):
            batch = buf.sample(self.batch_size)
            s = learner.update(batch, stats=(i == n - 1))
            if per:
                buf.update_priorities(batch.indices, s["td_error"])  # type: ignore[union-attr]
        if s:
            self.last_stats = {k: float(v) for k, v in s.items() if k != "td_error"}

    def learn(self, total_timesteps: int, callback: Callable[[DDPG], None] | None = None
              ) -> DDPG:
        """``total_timesteps`` env steps; trains once more than ``learning_starts`` steps
        were taken, after every ``train_freq`` steps (or episode)."""
        total = check_int("total_timesteps", total_timesteps)
        if self._obs is None:
            self._obs, _ = self.env.reset(seed=self.seed)
        obs = self._obs
        for _ in range(total):
            if self.num_timesteps < self.learning_starts:
                a = self.np_rng.uniform(-1.0, 1.0, self.act_dim).astype(np.float32)
            else:
                a = self.learner.act(obs, self.action_noise)
            next_obs, r, term, trunc, _info = self.env.step(self._to_env(a))
            extras = {"prev_action": self._prev} if self.action_change_coef > 0 else None
            self.buffer.add(obs, a, r, next_obs, term, truncated=trunc, extras=extras)
            self._prev = np.asarray(a, np.float32)
            self._ep_ret += float(r)
            self.num_timesteps += 1
            self._since_train += 1
            done = bool(term or trunc)
            if done:
                self.episode_returns.append(self._ep_ret)
                self._ep_ret = 0.0
                self._prev = np.zeros(self.act_dim, np.float32)
                obs, _ = self.env.reset()
            else:
                obs = next_obs
            due = done if self.train_freq == "episode" else (
                self.num_timesteps % int(self.train_freq) == 0)
            if due and self.num_timesteps > self.learning_starts:
                self._train(self._since_train if self.gradient_steps == -1
                            else self.gradient_steps)
                self._since_train = 0
            elif due:
                self._since_train = 0
            if callback is not None:
                callback(self)
        self._obs = obs
        return self

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Env-scaled action for ``obs (O,)`` (with exploration noise unless deterministic)."""
        return self._to_env(self.learner.act(obs, 0.0 if deterministic else self.action_noise))

    def state_dict(self) -> dict[str, Any]:
        return {"learner": self.learner.state_dict(), "num_timesteps": self.num_timesteps}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.learner.load_state_dict(state["learner"])
        self.num_timesteps = int(state["num_timesteps"])


class TD3(DDPG):
    """``DDPG(env, td3=True, ...)``: twin critics, target policy smoothing (noise 0.2
    clipped to 0.5), actor and targets updated every 2nd critic step."""

    def __init__(self, env: Any, **kwargs: Any) -> None:
        kwargs.setdefault("td3", True)
        super().__init__(env, **kwargs)
