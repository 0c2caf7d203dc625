"""Deep Q-learning: ``QNetwork`` (optional dueling head), ``DQNLearner`` (the update) and
``DQN`` (a trainer for one gymnasium env with a ``Discrete`` action space).

References: Mnih et al., "Human-level control through deep reinforcement learning",
Nature 2015 (target network, Huber loss); van Hasselt et al., "Deep Reinforcement Learning
with Double Q-learning", AAAI 2016, arXiv:1509.06461 (double-DQN target); Wang et al.,
"Dueling Network Architectures for Deep Reinforcement Learning", ICML 2016,
arXiv:1511.06581 (mean-subtracted aggregation); Schaul et al., "Prioritized Experience
Replay", ICLR 2016 (importance weights); Sutton & Barto 2018, ch. 7 (n-step returns).

One update on a ``ReplayBatch`` (``B`` rows, ``d = batch.discounts``: ``gamma`` or
``gamma**m`` for an m-step row of an n-step buffer, whose reward is already the folded
m-step return)::

    a* = argmax_a' [Q(s', a') masked]      (double: the online net; else the target net)
    y  = r + d (1 - term) Qt(s', a*)
    L  = mean_i w_i huber(Q(s_i, a_i) - y_i)        (w: PER importance weights, else 1)

Action masks (``mask (B, K)`` bool, ``True`` = valid): invalid actions get ``-inf`` before
every argmax, when acting and in the target's argmax (and their Q is never bootstrapped);
a next state with no valid action (a terminal one) bootstraps 0. Masks travel through the
replay buffer as the extras ``"mask"`` and ``"next_mask"`` (float 0/1).

Dueling: ``Q(s, a) = V(s) + A(s, a) - mean_a' A(s, a')`` (mean over all ``K`` actions).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ._util import check_float, check_int, make_env
from .buffers import PrioritizedReplayBuffer, ReplayBatch, ReplayBuffer
from .networks import _cat_cond, _check_dim, _init_linear, _linear, mlp, resolve_device
from .sac import _adam, _generators

__all__ = ["QNetwork", "DQNLearner", "DQN", "linear_schedule", "masked_argmax"]


def linear_schedule(start: float, end: float, end_fraction: float) -> Callable[[float], float]:
    """``f(progress_done in [0, 1])``: ``start`` -> ``end`` linearly over the first
    ``end_fraction`` of training, then ``end`` (SB3's exploration schedule)."""
    check_float("end_fraction", end_fraction, 0.0, 1.0)

    def f(done: float) -> float:
        if end_fraction == 0.0:
            return float(end)
        return float(start + min(1.0, max(0.0, done) / end_fraction) * (end - start))
    return f


def _check_mask(mask: torch.Tensor, shape: tuple[int, ...], name: str = "mask") -> torch.Tensor:
    if tuple(mask.shape) != tuple(shape):
        raise ValueError(f"{name}: expected shape {tuple(shape)}, got {tuple(mask.shape)}")
    return mask if mask.dtype == torch.bool else mask > 0.5


def masked_argmax(q: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """``argmax`` over the last axis of ``q (B, K)`` with invalid actions (``mask`` False)
    set to ``-inf`` first; a row with no valid action raises ``ValueError``."""
    if mask is None:
        return q.argmax(-1)
    m = _check_mask(mask, tuple(q.shape))
    if not bool(m.any(-1).all()):
        raise ValueError("mask: a row has no valid action")
    return q.masked_fill(~m, -math.inf).argmax(-1)


class QNetwork(nn.Module):
    """``Q(s, .)``: ``obs (B, O)`` [, ``cond (B, C)``] -> ``(B, K)``.

    Args:
        obs_dim, n_actions: ``O`` and ``K``.
        hidden, activation: the MLP trunk (PyTorch's default init, as SB3's DQN).
        dueling: separate value and advantage heads on the trunk, mean-subtracted
            aggregation (needs ``K >= 2`` and a non-empty ``hidden``).
        encoder: optional module in front (``obs (B, O) -> (B, encoder.out_dim)``), e.g.
            ``SplitEncoder`` with a lidar CNN; the MLP then reads ``encoder.out_dim``.
        cond_dim: size of a conditioning vector concatenated after the (encoded) obs.
        generator: init RNG.
    """

    def __init__(self, obs_dim: int, n_actions: int, hidden: Sequence[int] = (64, 64),
                 activation: type[nn.Module] = nn.ReLU, *, dueling: bool = False,
                 encoder: nn.Module | None = None, cond_dim: int = 0,
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.obs_dim = _check_dim("obs_dim", obs_dim)
        self.n_actions = _check_dim("n_actions", n_actions)
        self.cond_dim = _check_dim("cond_dim", cond_dim, 0)
        self.dueling = bool(dueling)
        hidden = tuple(hidden)
        if self.dueling and self.n_actions < 2:
            raise ValueError(f"n_actions: a dueling head needs at least 2 actions, got {n_actions}")
        if self.dueling and not hidden:
            raise ValueError("hidden: a dueling head needs at least one hidden layer")
        self.encoder = encoder
        feat = self.obs_dim
        if encoder is not None:
            feat = _check_dim("encoder.out_dim", getattr(encoder, "out_dim", 0))
        in_dim = feat + self.cond_dim
        if self.dueling:
            self.trunk = mlp(in_dim, 0, hidden, activation, generator=generator)
            self.value = _linear(hidden[-1], 1)
            self.advantage = _linear(hidden[-1], self.n_actions)
            _init_linear(self.value, None, generator)
            _init_linear(self.advantage, None, generator)
        else:
            self.net = mlp(in_dim, self.n_actions, hidden, activation, generator=generator)

    def forward(self, obs: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        x = self.encoder(obs) if self.encoder is not None else obs
        x = _cat_cond(x, cond, self.cond_dim)
        if not self.dueling:
            return self.net(x)
        h = self.trunk(x)
        adv = self.advantage(h)
        return self.value(h) + adv - adv.mean(-1, keepdim=True)


class DQNLearner:
    """Q network, target network, optimizer and the (double) DQN update.

    Args:
        obs_dim, n_actions: sizes.
        hidden, activation, dueling, encoder, cond_dim: the ``QNetwork``.
        lr: Adam learning rate (SB3: 1e-4).
        double: double-DQN target (online argmax, target evaluation); ``False``: the
            target network's own max (SB3's DQN).
        tau: target update factor, 1.0 = hard copy (SB3 default), < 1 = Polyak.
        target_update_interval: ``sync_target()`` after every this many updates; 0 = only
            when the caller calls it (the ``DQN`` trainer counts env steps, as SB3).
        loss: ``"huber"`` (smooth L1 with ``huber_delta``, SB3) or ``"mse"``.
        max_grad_norm: gradient norm clip (SB3: 10); ``None``: off.
        device, seed: ``"cpu"``/``"cuda"``/``"auto"``; int or ``torch.Generator``
            (network init and the random actions of ``act``).
    """

    def __init__(self, obs_dim: int, n_actions: int, *, hidden: Sequence[int] = (64, 64),
                 activation: type[nn.Module] = nn.ReLU, dueling: bool = False,
                 encoder: nn.Module | None = None, cond_dim: int = 0, lr: float = 1e-4,
                 double: bool = True, tau: float = 1.0, target_update_interval: int = 1,
                 loss: str = "huber", huber_delta: float = 1.0,
                 max_grad_norm: float | None = 10.0, device: str | torch.device = "cpu",
                 seed: int | torch.Generator | None = None) -> None:
        self.lr = check_float("lr", lr, 0.0, lo_open=True)
        self.tau = check_float("tau", tau, 0.0, 1.0, lo_open=True)
        self.target_update_interval = check_int("target_update_interval",
                                                target_update_interval, 0)
        if loss not in ("huber", "mse"):
            raise ValueError(f"loss: expected 'huber' or 'mse', got {loss!r}")
        self.loss = loss
        self.huber_delta = check_float("huber_delta", huber_delta, 0.0, lo_open=True)
        self.max_grad_norm = (None if max_grad_norm is None else
                              check_float("max_grad_norm", max_grad_norm, 0.0, lo_open=True))
        self.double = bool(double)
        self.device = resolve_device(device)
        self.n_actions = _check_dim("n_actions", n_actions)
        self.cond_dim = int(cond_dim)
        init_gen, self.generator = _generators(seed, self.device)
        self.q = QNetwork(obs_dim, n_actions, hidden, activation, dueling=dueling,
                          encoder=encoder, cond_dim=cond_dim, generator=init_gen).to(self.device)
        self.q_target = copy.deepcopy(self.q)
        self.q_target.requires_grad_(False)
        self._params = list(self.q.parameters())
        self._target_params = list(self.q_target.parameters())
        self.optimizer = _adam(self._params, self.lr, self.device)
        self.n_updates = 0

    def sync_target(self) -> None:
        """``Qt <- (1 - tau) Qt + tau Q`` (a copy for ``tau = 1``); buffers are copied."""
        with torch.no_grad():
            if self.tau == 1.0:
                torch._foreach_copy_(self._target_params, self._params)
            else:
                torch._foreach_lerp_(self._target_params, self._params, self.tau)
            for bt, b in zip(self.q_target.buffers(), self.q.buffers()):
                bt.copy_(b)

    def _mask(self, batch: ReplayBatch, given: torch.Tensor | None, key: str
              ) -> torch.Tensor | None:
        m = given if given is not None else batch.extras.get(key)
        if m is None:
            return None
        return _check_mask(m.to(self.device), (batch.obs.shape[0], self.n_actions), key)

    def target(self, batch: ReplayBatch, next_mask: torch.Tensor | None = None,
               next_cond: torch.Tensor | None = None) -> torch.Tensor:
        """The TD target ``y (B,)`` of the module docstring (no gradient)."""
        nm = self._mask(batch, next_mask, "next_mask")
        with torch.no_grad():
            q_t = self.q_target(batch.next_obs, next_cond)
            sel = self.q(batch.next_obs, next_cond) if self.double else q_t
            if nm is not None:
                sel = sel.masked_fill(~nm, -math.inf)
            a_star = sel.argmax(-1, keepdim=True)
            q_next = q_t.gather(-1, a_star).squeeze(-1)
            if nm is not None:  # no valid next action (terminal): nothing to bootstrap
                q_next = torch.where(nm.any(-1), q_next, torch.zeros_like(q_next))
            return batch.rewards + batch.discounts * (1.0 - batch.terminated) * q_next

    def update(self, batch: ReplayBatch, *, next_mask: torch.Tensor | None = None,
               cond: torch.Tensor | None = None, next_cond: torch.Tensor | None = None,
               stats: bool = True) -> dict[str, torch.Tensor]:
        """One gradient step (then ``sync_target`` every ``target_update_interval``).

        ``next_mask (B, K)``: valid actions in ``next_obs`` (default: the batch's extra
        ``"next_mask"`` when the buffer has one). Returns ``td_error (B,)`` (``Q - y``,
        detached: feed it to ``PrioritizedReplayBuffer.update_priorities``) and, with
        ``stats``, 0-dim ``loss`` and ``q`` (mean Q of the taken actions)."""
        y = self.target(batch, next_mask, next_cond)
        q_all = self.q(batch.obs, cond)
        q = q_all.gather(-1, batch.actions.long().reshape(-1, 1)).squeeze(-1)
        td = q - y
        if self.loss == "huber":
            per_row = F.huber_loss(q, y, reduction="none", delta=self.huber_delta)
        else:
            per_row = 0.5 * td.pow(2)
        loss = (batch.weights * per_row).mean()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.max_grad_norm is not None:
            nn.utils.clip_grad_norm_(self._params, self.max_grad_norm)
        self.optimizer.step()
        self.n_updates += 1
        if self.target_update_interval and self.n_updates % self.target_update_interval == 0:
            self.sync_target()
        out = {"td_error": td.detach()}
        if stats:
            out.update(loss=loss.detach(), q=q.detach().mean())
        return out

    @torch.inference_mode()
    def q_values(self, obs: np.ndarray | torch.Tensor, cond: torch.Tensor | None = None
                 ) -> torch.Tensor:
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        return self.q(o.reshape(1, -1) if o.dim() == 1 else o, cond)

    @torch.inference_mode()
    def act(self, obs: np.ndarray | torch.Tensor, epsilon: float = 0.0,
            mask: np.ndarray | torch.Tensor | None = None, cond: torch.Tensor | None = None
            ) -> np.ndarray:
        """Epsilon-greedy action(s): ``obs (O,)`` -> 0-dim int64 array, ``(B, O)`` -> ``(B,)``.

        With probability ``epsilon`` (per row) a uniformly random VALID action (drawn from
        the learner's generator), else the masked argmax of ``Q``. ``mask``: ``(K,)`` or
        ``(B, K)`` bool."""
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        single = o.dim() == 1
        q = self.q(o.reshape(1, -1) if single else o, cond)
        m = None
        if mask is not None:
            m = torch.as_tensor(np.asarray(mask) if not isinstance(mask, torch.Tensor) else mask,
                                device=self.device)
            if single and m.dim() == 1:
                m = m.reshape(1, -1)
            m = _check_mask(m, tuple(q.shape))
        a = masked_argmax(q, m)
        eps = check_float("epsilon", epsilon, 0.0, 1.0)
        if eps > 0.0:
            b = q.shape[0]
            explore = torch.rand(b, generator=self.generator, device=self.device) < eps
            w = torch.ones_like(q) if m is None else m.to(q.dtype)
            rand = torch.multinomial(w, 1, generator=self.generator).squeeze(-1)
            a = torch.where(explore, rand, a)
        out = a.cpu().numpy()
        return out[0] if single else out

    def state_dict(self) -> dict[str, Any]:
        return {"q": self.q.state_dict(), "q_target": self.q_target.state_dict(),
                "optimizer": self.optimizer.state_dict(), "n_updates": self.n_updates,
                "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.q.load_state_dict(state["q"])
        self.q_target.load_state_dict(state["q_target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.n_updates = int(state["n_updates"])
        self.generator.set_state(state["generator"])


class DQN:
    """DQN trainer for a gymnasium env with a flat ``Box`` observation and ``Discrete``
    actions (one env).

    Defaults are SB3's DQN (buffer 1e6, learning_starts 100, batch 32, tau 1, gamma 0.99,
    train_freq 4, gradient_steps 1, target_update_interval 10000 env steps, exploration
    1.0 -> 0.05 over the first 10 % of ``learn``'s steps, Huber loss, max_grad_norm 10,
    lr 1e-4, 64-64 ReLU), except ``double=True`` (set ``double=False`` for SB3's target).

    Args beyond SB3's: ``double``, ``dueling``, ``n_step`` (the buffer folds n-step
    returns), ``prioritized`` (``PrioritizedReplayBuffer`` with ``per_alpha``,
    ``per_beta`` annealed to 1 over ``per_beta_steps`` samples; priorities updated with
    ``|td|`` after every gradient step), ``mask_fn(env) -> (K,) bool`` (valid actions of
    the current state, e.g. ``lambda e: e.unwrapped.action_masks()``; stored in the buffer
    as extras ``mask``/``next_mask``), ``encoder`` (a module in front of the Q MLP).
    ``gradient_steps=-1``: as many gradient steps as env steps since the last training.
    """

    def __init__(self, env: Any, *, learning_rate: float = 1e-4, buffer_size: int = 1_000_000,
                 learning_starts: int = 100, batch_size: int = 32, tau: float = 1.0,
                 gamma: float = 0.99, train_freq: int = 4, gradient_steps: int = 1,
                 target_update_interval: int = 10_000, exploration_fraction: float = 0.1,
                 exploration_initial_eps: float = 1.0, exploration_final_eps: float = 0.05,
                 max_grad_norm: float | None = 10.0, hidden: Sequence[int] = (64, 64),
                 double: bool = True, dueling: bool = False, n_step: int = 1,
                 prioritized: bool = False, per_alpha: float = 0.6, per_beta: float = 0.4,
                 per_beta_steps: int = 100_000,
                 mask_fn: Callable[[gym.Env], np.ndarray] | None = None,
                 encoder: nn.Module | None = None, device: str | torch.device = "cpu",
                 seed: int | None = None) -> None:
        self.env = make_env(env)
        if not isinstance(self.env.action_space, gym.spaces.Discrete):
            raise ValueError("env: DQN needs a Discrete action space")
        obs_space = self.env.observation_space
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError("env: DQN needs a flat Box observation space")
        self.buffer_size = check_int("buffer_size", buffer_size)
        self.learning_starts = check_int("learning_starts", learning_starts, 0)
        self.batch_size = check_int("batch_size", batch_size)
        if self.batch_size > self.buffer_size:
            raise ValueError(f"batch_size: {batch_size} exceeds buffer_size {buffer_size}")
        self.train_freq = check_int("train_freq", train_freq)
        if gradient_steps != -1:
            check_int("gradient_steps", gradient_steps)
        self.gradient_steps = int(gradient_steps)
        self.target_update_interval = check_int("target_update_interval", target_update_interval)
        self.gamma = check_float("gamma", gamma, 0.0, 1.0)
        self.exploration = linear_schedule(check_float("exploration_initial_eps",
                                                       exploration_initial_eps, 0.0, 1.0),
                                           check_float("exploration_final_eps",
                                                       exploration_final_eps, 0.0, 1.0),
                                           check_float("exploration_fraction",
                                                       exploration_fraction, 0.0, 1.0))
        self.mask_fn = mask_fn
        self.seed = seed
        obs_dim = int(obs_space.shape[0])
        self.n_actions = int(self.env.action_space.n)
        self.learner = DQNLearner(obs_dim, self.n_actions, hidden=hidden, dueling=dueling,
                                  encoder=encoder, lr=learning_rate, double=double, tau=tau,
                                  target_update_interval=0, max_grad_norm=max_grad_norm,
                                  device=device, seed=seed)
        extras = {"mask": (self.n_actions,), "next_mask": (self.n_actions,)} if mask_fn else None
        kw = dict(device=self.learner.device, seed=seed, gamma=self.gamma,
                  n_step=check_int("n_step", n_step), extras=extras,
                  next_extras=("next_mask",) if mask_fn else ())
        if prioritized:
            self.buffer: ReplayBuffer = PrioritizedReplayBuffer(
                self.buffer_size, obs_dim, (), alpha=per_alpha, beta=per_beta,
                beta_steps=per_beta_steps, **kw)
        else:
            self.buffer = ReplayBuffer(self.buffer_size, obs_dim, (), **kw)
        self.np_rng = np.random.default_rng(None if seed is None else seed + 7)
        self.num_timesteps = 0
        self.epsilon = float(self.exploration(0.0))
        self._obs: np.ndarray | None = None
        self._mask: np.ndarray | None = None
        self._ep_ret = 0.0
        self._since_train = 0
        self.episode_returns: list[float] = []
        self.last_stats: dict[str, float] = {}

    def _env_mask(self) -> np.ndarray | None:
        if self.mask_fn is None:
            return None
        m = np.asarray(self.mask_fn(self.env), dtype=bool).reshape(-1)
        if m.shape != (self.n_actions,):
            raise ValueError(f"mask_fn: expected {self.n_actions} flags, got shape {m.shape}")
        return m

    def _random_action(self, mask: np.ndarray | None) -> int:
        if mask is None:
            return int(self.np_rng.integers(self.n_actions))
        valid = np.flatnonzero(mask)
        if valid.size == 0:
            raise ValueError("mask_fn: a state with no valid action")
        return int(valid[self.np_rng.integers(valid.size)])

    def _train(self, n_steps: int) -> None:
        learner, buf = self.learner, self.buffer
        per = isinstance(buf, PrioritizedReplayBuffer)
        s: dict[str, torch.Tensor] = {}
        for _ in range(n_steps):
            batch = buf.sample(self.batch_size)
            s = learner.update(batch)
            if per:
                buf.update_priorities(batch.indices, s["td_error"])  # type: ignore[union-attr]
        if s:
            self.last_stats = {k: float(v) for k, v in s.items() if k != "td_error"}

    def learn(self, total_timesteps: int, callback: Callable[[DQN], None] | None = None) -> DQN:
        """``total_timesteps`` env steps: random actions for the first ``learning_starts``
        steps, then epsilon-greedy with the linear schedule over this call's steps; the
        target network is synced every ``target_update_interval`` env steps; after every
        ``train_freq`` steps past ``learning_starts``, ``gradient_steps`` updates."""
        total = check_int("total_timesteps", total_timesteps)
        if self._obs is None:
            self._obs, _ = self.env.reset(seed=self.seed)
            self._mask = self._env_mask()
        obs, mask = self._obs, self._mask
        start = self.num_timesteps
        for _ in range(total):
            self.epsilon = float(self.exploration((self.num_timesteps - start) / total))
            if self.num_timesteps < self.learning_starts or (
                    self.epsilon > 0 and self.np_rng.random() < self.epsilon):
                a = self._random_action(mask)
            else:
                a = int(self.learner.act(obs, 0.0, mask))
            next_obs, r, term, trunc, _info = self.env.step(a)
            next_mask = self._env_mask()
            extras = None
            if mask is not None:
                nm = next_mask if next_mask is not None else np.ones(self.n_actions, bool)
                extras = {"mask": mask.astype(np.float32), "next_mask": nm.astype(np.float32)}
            self.buffer.add(obs, np.float32(a), r, next_obs, term, truncated=trunc, extras=extras)
            self._ep_ret += float(r)
            self.num_timesteps += 1
            self._since_train += 1
            if term or trunc:
                self.episode_returns.append(self._ep_ret)
                self._ep_ret = 0.0
                obs, _ = self.env.reset()
                mask = self._env_mask()
            else:
                obs, mask = next_obs, next_mask
            if self.num_timesteps % self.target_update_interval == 0:
                self.learner.sync_target()
            if (self.num_timesteps > self.learning_starts and len(self.buffer) > 0
                    and self.num_timesteps % self.train_freq == 0):
                n = self._since_train if self.gradient_steps == -1 else self.gradient_steps
                self._train(n)
                self._since_train = 0
            if callback is not None:
                callback(self)
        self._obs, self._mask = obs, mask
        return self

    def act(self, obs: np.ndarray, deterministic: bool = True,
            mask: np.ndarray | None = None) -> int:
        """Greedy (``deterministic``) or epsilon-greedy action at the current epsilon."""
        return int(self.learner.act(obs, 0.0 if deterministic else self.epsilon, mask))

    def state_dict(self) -> dict[str, Any]:
        return {"learner": self.learner.state_dict(), "num_timesteps": self.num_timesteps}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.learner.load_state_dict(state["learner"])
        self.num_timesteps = int(state["num_timesteps"])
