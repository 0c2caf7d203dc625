"""Recurrent PPO: an LSTM actor-critic, a rollout buffer that keeps the LSTM states and the
episode starts, chunked back-propagation through time, and a trainer.

Rollout: at step ``t`` env ``n`` is given ``(obs_t, state_t, start_t)``; ``state_t`` is
the LSTM state after step ``t-1`` and ``start_t = 1`` when ``obs_t`` begins an episode
(the state is zeroed before the step then). The buffer stores ``state_t`` and
``start_t`` with the usual PPO fields, and GAE is the feed-forward one (``rollout.gae``).

Update: the ``T`` steps of each env are cut into ``T / seq_len`` chunks of ``seq_len``
consecutive steps; every minibatch holds ``batch_seqs`` chunks. A chunk is re-run from
its stored first state with the episode starts applied inside it (the state is zeroed
where an episode begins in the middle of a chunk), the log-probs, entropies and values of
all its steps are computed in one pass, and the loss is the same clipped PPO loss as the
feed-forward update (``ppo.ppo_loss``) over the flattened ``(seq_len * batch_seqs)`` rows.
The stored first state comes from the policy before the update (as in SB3-contrib's
RecurrentPPO; truncated BPTT with stale initial states, Kapturowski et al., ICLR 2019).

References: Schulman et al., "Proximal Policy Optimization Algorithms", 2017,
arXiv:1707.06347; Hochreiter & Schmidhuber 1997 (LSTM).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from ._util import check_float, check_int
from .encoders import LSTMEncoder, LSTMState
from .networks import CategoricalActor, GaussianActor, ValueCritic, make_generator, resolve_device
from .ppo import Schedule, make_vector_env, ppo_loss
from .rollout import RolloutBuffer

__all__ = ["RecurrentActorCritic", "RecurrentRolloutBuffer", "RecurrentBatch",
           "recurrent_ppo_update", "RecurrentPPO"]


class RecurrentActorCritic(nn.Module):
    """``[encoder] -> LSTM -> (policy head, value head)``, one LSTM shared by both heads.

    Args:
        obs_dim: observation width.
        n_actions: ``K`` for a categorical policy, or ``None`` with ``act_dim`` for a
            Gaussian one (state-independent ``log_std``).
        lstm_hidden, lstm_layers: LSTM size.
        hidden, activation: MLPs of both heads on the LSTM output (SB3 defaults 64, tanh).
        encoder: optional feed-forward module before the LSTM (``out_dim`` features), e.g.
            ``SplitEncoder`` with ``SectorAttention`` (IPPO) or ``LidarCNN1d`` (CLPPO-GIC).
        generator: init RNG.
    """

    def __init__(self, obs_dim: int, n_actions: int | None = None, act_dim: int | None = None,
                 *, lstm_hidden: int = 64, lstm_layers: int = 1, hidden: Sequence[int] = (64,),
                 activation: type[nn.Module] = nn.Tanh, encoder: nn.Module | None = None,
                 log_std_init: float = 0.0, generator: torch.Generator | None = None) -> None:
        super().__init__()
        if (n_actions is None) == (act_dim is None):
            raise ValueError("n_actions/act_dim: give exactly one (discrete or continuous)")
        self.obs_dim = check_int("obs_dim", obs_dim)
        self.encoder = encoder
        feat = self.obs_dim if encoder is None else check_int(
            "encoder.out_dim", getattr(encoder, "out_dim", 0))
        self.lstm = LSTMEncoder(feat, lstm_hidden, lstm_layers, generator=generator)
        self.discrete = n_actions is not None
        if self.discrete:
            self.pi: nn.Module = CategoricalActor(lstm_hidden, check_int("n_actions", n_actions),
                                                  hidden, activation, generator=generator)
        else:
            self.pi = GaussianActor(lstm_hidden, check_int("act_dim", act_dim), hidden,
                                    activation, log_std_init=log_std_init, generator=generator)
        self.vf = ValueCritic(lstm_hidden, hidden, activation, generator=generator)

    @property
    def state_shape(self) -> tuple[int, int]:
        return self.lstm.num_layers, self.lstm.hidden_size

    def initial_state(self, batch: int, device: torch.device | str = "cpu") -> LSTMState:
        return self.lstm.initial_state(batch, device)

    def features(self, obs: torch.Tensor, state: LSTMState, episode_starts: torch.Tensor
                 ) -> tuple[torch.Tensor, LSTMState]:
        """``obs (L, B, O)``, ``episode_starts (L, B)`` -> LSTM output ``(L, B, H)``, state."""
        x = self.encoder(obs) if self.encoder is not None else obs
        return self.lstm.forward_sequence(x, state, episode_starts)

    def step(self, obs: torch.Tensor, state: LSTMState, episode_starts: torch.Tensor, *,
             deterministic: bool = False, generator: torch.Generator | None = None
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, LSTMState]:
        """One step of ``B`` envs: ``obs (B, O)``, ``episode_starts (B,)`` ->
        ``(action, log_prob (B,), value (B,), next_state)``."""
        h, new_state = self.features(obs.unsqueeze(0), state, episode_starts.reshape(1, -1))
        h = h[0]
        action, logp = self.pi.sample(h, deterministic=deterministic, generator=generator)
        return action, logp, self.vf(h), new_state

    def value(self, obs: torch.Tensor, state: LSTMState, episode_starts: torch.Tensor
              ) -> torch.Tensor:
        h, _ = self.features(obs.unsqueeze(0), state, episode_starts.reshape(1, -1))
        return self.vf(h[0])

    def evaluate_sequence(self, obs: torch.Tensor, actions: torch.Tensor,
                          episode_starts: torch.Tensor, state: LSTMState
                          ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Chunks ``obs (L, B, O)``, ``actions (L, B, ...)`` from ``state`` ->
        ``(log_prob, entropy, value)``, each ``(L, B)``."""
        L, B = obs.shape[0], obs.shape[1]
        h, _ = self.features(obs, state, episode_starts)
        flat = h.reshape(L * B, -1)
        logp, ent = self.pi.log_prob_entropy(flat, actions.reshape(L * B, *actions.shape[2:]))
        return logp.reshape(L, B), ent.reshape(L, B), self.vf(flat).reshape(L, B)


@dataclass
class RecurrentBatch:
    """``batch_seqs`` chunks of ``L`` steps: ``obs (L, B, *obs_shape)``, ``actions (L, B, ...)``,
    ``log_probs``/``values``/``advantages``/``returns``/``episode_starts`` ``(L, B)``,
    ``state`` ``(h, c)`` each ``(layers, B, H)`` (the stored state before the first step),
    ``indices (B,)`` chunk ids ``k * N + n`` (chunk ``k`` of env ``n``)."""

    obs: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    episode_starts: torch.Tensor
    state: LSTMState
    indices: torch.Tensor

    def __len__(self) -> int:
        return int(self.obs.shape[1])


class RecurrentRolloutBuffer(RolloutBuffer):
    """``RolloutBuffer`` plus ``episode_starts (T, N)`` and the LSTM state fed at every step
    (``h``, ``c``: ``(T, layers, N, H)``). ``add`` takes them as keywords."""

    def __init__(self, n_steps: int, n_envs: int, obs_shape, action_shape=(), *,
                 state_shape: tuple[int, int], **kwargs: Any) -> None:
        super().__init__(n_steps, n_envs, obs_shape, action_shape, **kwargs)
        layers, hidden = (check_int("state_shape", v) for v in state_shape)
        self.state_shape = (layers, hidden)
        self.episode_starts = np.zeros((self.T, self.N), np.float32)
        self.h = np.zeros((self.T, layers, self.N, hidden), np.float32)
        self.c = np.zeros_like(self.h)

    def add(self, obs, actions, rewards, dones, values, log_probs, *, episode_starts=None,
            state: LSTMState | tuple[np.ndarray, np.ndarray] | None = None, **kwargs: Any
            ) -> None:
        """As ``RolloutBuffer.add``, plus ``episode_starts (N,)`` and ``state = (h, c)`` each
        ``(layers, N, H)``: the state given to the policy at this step (before its reset)."""
        if episode_starts is None or state is None:
            raise ValueError("episode_starts/state: a recurrent buffer needs both")
        shape = (self.state_shape[0], self.N, self.state_shape[1])
        st = self._arr("episode_starts", episode_starts, (self.N,))
        h = self._arr("state", state[0], shape)
        c = self._arr("state", state[1], shape)
        t = self.pos
        super().add(obs, actions, rewards, dones, values, log_probs, **kwargs)
        self.episode_starts[t], self.h[t], self.c[t] = st, h, c

    def get_sequences(self, seq_len: int, batch_seqs: int,
                      generator: np.random.Generator | None = None) -> Iterator[RecurrentBatch]:
        """Shuffled minibatches of ``batch_seqs`` chunks of ``seq_len`` steps (``seq_len``
        must divide ``n_steps``; the last minibatch is smaller when ``batch_seqs`` does not
        divide the ``N * T / seq_len`` chunks)."""
        if not self.ready:
            raise ValueError("get_sequences: call compute_returns_and_advantages first")
        seq_len = check_int("seq_len", seq_len)
        if self.T % seq_len:
            raise ValueError(f"seq_len: {seq_len} does not divide n_steps {self.T}")
        K = self.T // seq_len
        total = K * self.N
        batch_seqs = check_int("batch_seqs", batch_seqs)
        if batch_seqs > total:
            raise ValueError(f"batch_seqs: {batch_seqs} exceeds the {total} chunks")
        dev = self.device

        def chunks(x: np.ndarray) -> torch.Tensor:  # (T, N, ...) -> (L, K * N, ...)
            y = x.reshape(K, seq_len, self.N, *x.shape[2:]).swapaxes(0, 1)
            return torch.from_numpy(np.ascontiguousarray(
                y.reshape(seq_len, total, *x.shape[2:]))).to(dev)

        def first(x: np.ndarray) -> torch.Tensor:  # (T, layers, N, H) -> (layers, K * N, H)
            y = x[::seq_len].transpose(1, 0, 2, 3)  # (layers, K, N, H)
            return torch.from_numpy(np.ascontiguousarray(
                y.reshape(self.state_shape[0], total, self.state_shape[1]))).to(dev)

        fields = {k: chunks(getattr(self, k)) for k in
                  ("obs", "actions", "log_probs", "values", "advantages", "returns",
                   "episode_starts")}
        h, c = first(self.h), first(self.c)
        rng = generator if generator is not None else np.random.default_rng()
        perm = torch.from_numpy(rng.permutation(total)).to(dev)
        for s in range(0, total, batch_seqs):
            idx = perm[s:s + batch_seqs]
            yield RecurrentBatch(**{k: v[:, idx] for k, v in fields.items()},
                                 state=(h[:, idx], c[:, idx]), indices=idx)


def recurrent_ppo_update(model: RecurrentActorCritic, optimizer: torch.optim.Optimizer,
                         buffer: RecurrentRolloutBuffer, *, seq_len: int, batch_seqs: int,
                         clip: float = 0.2, vf_coef: float = 0.5, ent_coef: float = 0.0,
                         max_grad_norm: float | None = 0.5, epochs: int = 10,
                         normalize_advantages: bool = True, clip_value: float | None = None,
                         target_kl: float | None = None,
                         generator: np.random.Generator | None = None) -> dict[str, float]:
    """``epochs`` passes over shuffled chunk minibatches (see the module docstring); the
    loss is ``ppo_loss``. Returns the means over minibatches of its statistics plus
    ``loss`` and ``n_updates``."""
    clip = check_float("clip", clip, 0.0, lo_open=True)
    vf_coef = check_float("vf_coef", vf_coef)
    epochs = check_int("epochs", epochs)
    if max_grad_norm is not None:
        max_grad_norm = check_float("max_grad_norm", max_grad_norm, 0.0, lo_open=True)
    params = [p for g in optimizer.param_groups for p in g["params"]]
    rng = generator if generator is not None else np.random.default_rng()
    sums: dict[str, torch.Tensor] = {}
    n = 0
    for _ in range(epochs):
        stop = False
        for mb in buffer.get_sequences(seq_len, batch_seqs, rng):
            logp, ent, v = model.evaluate_sequence(mb.obs, mb.actions, mb.episode_starts,
                                                   mb.state)
            loss, stats = ppo_loss(logp.reshape(-1), ent.reshape(-1), v.reshape(-1),
                                   mb.log_probs.reshape(-1), mb.values.reshape(-1),
                                   mb.advantages.reshape(-1), mb.returns.reshape(-1),
                                   clip=clip, vf_coef=vf_coef, ent_coef=float(ent_coef),
                                   normalize_advantages=normalize_advantages,
                                   clip_value=clip_value)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if max_grad_norm is not None:
                nn.utils.clip_grad_norm_(params, max_grad_norm)
            optimizer.step()
            stats["loss"] = loss.detach()
            for k, st in stats.items():
                sums[k] = sums.get(k, 0.0) + st.float().cpu()
            n += 1
            if target_kl is not None and float(stats["approx_kl"]) > 1.5 * target_kl:
                stop = True
                break
        if stop:
            break
    out = {k: float(s) / n for k, s in sums.items()}
    out["n_updates"] = n
    return out


class RecurrentPPO:
    """Recurrent PPO trainer for gymnasium envs with ``Discrete`` or ``Box`` actions.

    Defaults follow SB3-contrib's RecurrentPPO where it has them (n_steps 128, 10 epochs,
    gamma 0.99, GAE lambda 0.95, clip 0.2, vf_coef 0.5, max_grad_norm 0.5, lr 3e-4, LSTM
    256 -> here 64 to keep it small); ``seq_len`` (chunk length, must divide ``n_steps``)
    and ``batch_seqs`` (chunks per minibatch) define the chunked BPTT. One LSTM is shared by
    the policy and value heads (SB3-contrib's default is a separate critic LSTM).
    """

    def __init__(self, env: Any, *, n_envs: int = 1, n_steps: int = 128, seq_len: int = 16,
                 batch_seqs: int = 4, n_epochs: int = 10, learning_rate: Schedule = 3e-4,
                 gamma: float = 0.99, gae_lambda: float = 0.95, clip_range: float = 0.2,
                 ent_coef: float = 0.0, vf_coef: float = 0.5, max_grad_norm: float | None = 0.5,
                 lstm_hidden: int = 64, lstm_layers: int = 1, hidden: Sequence[int] = (64,),
                 encoder: nn.Module | None = None, adam_eps: float = 1e-5,
                 device: str | torch.device = "cpu", seed: int | None = None) -> None:
        self.env = make_vector_env(env, n_envs)
        self.n_envs = self.env.num_envs
        self.n_steps = check_int("n_steps", n_steps)
        self.seq_len = check_int("seq_len", seq_len)
        if self.n_steps % self.seq_len:
            raise ValueError(f"seq_len: {seq_len} does not divide n_steps {n_steps}")
        self.batch_seqs = check_int("batch_seqs", batch_seqs)
        if self.batch_seqs > self.n_envs * self.n_steps // self.seq_len:
            raise ValueError(f"batch_seqs: {batch_seqs} exceeds the "
                             f"{self.n_envs * self.n_steps // self.seq_len} chunks per rollout")
        self.n_epochs = check_int("n_epochs", n_epochs)
        self.learning_rate = learning_rate
        self._lr(1.0)
        self.clip_range = check_float("clip_range", clip_range, 0.0, lo_open=True)
        self.gamma = check_float("gamma", gamma, 0.0, 1.0)
        self.gae_lambda = check_float("gae_lambda", gae_lambda, 0.0, 1.0)
        self.ent_coef, self.vf_coef = float(ent_coef), check_float("vf_coef", vf_coef)
        self.max_grad_norm = max_grad_norm
        self.device = resolve_device(device)
        self.seed = seed
        self.generator = make_generator(seed, self.device)
        self.np_rng = np.random.default_rng(seed)
        obs_space, act_space = self.env.single_observation_space, self.env.single_action_space
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError("env: RecurrentPPO needs a flat Box observation space")
        obs_dim = int(obs_space.shape[0])
        init_gen = make_generator(seed, "cpu") if seed is not None else None
        if isinstance(act_space, gym.spaces.Discrete):
            self.discrete = True
            kw: dict[str, Any] = {"n_actions": int(act_space.n)}
            action_shape: tuple[int, ...] = ()
            action_dtype: Any = np.int64
        elif isinstance(act_space, gym.spaces.Box) and len(act_space.shape) == 1:
            self.discrete = False
            kw = {"act_dim": int(act_space.shape[0])}
            action_shape, action_dtype = (int(act_space.shape[0]),), np.float32
            self._low, self._high = act_space.low, act_space.high
        else:
            raise ValueError(f"env: unsupported action space {act_space}")
        self.model = RecurrentActorCritic(obs_dim, lstm_hidden=lstm_hidden,
                                          lstm_layers=lstm_layers, hidden=hidden,
                                          encoder=encoder, generator=init_gen, **kw
                                          ).to(self.device)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=self._lr(1.0),
                                          eps=check_float("adam_eps", adam_eps, 0.0, lo_open=True))
        self.buffer = RecurrentRolloutBuffer(self.n_steps, self.n_envs, obs_dim, action_shape,
                                             state_shape=self.model.state_shape,
                                             gamma=self.gamma, gae_lambda=self.gae_lambda,
                                             device=self.device, action_dtype=action_dtype)
        self.num_timesteps = 0
        self._obs: np.ndarray | None = None
        self._state = self.model.initial_state(self.n_envs, self.device)
        self._starts = np.ones(self.n_envs, np.float32)
        self._ep_ret = np.zeros(self.n_envs)
        self.episode_returns: list[float] = []
        self.last_stats: dict[str, float] = {}

    def _lr(self, progress: float) -> float:
        lr = self.learning_rate(progress) if callable(self.learning_rate) else self.learning_rate
        return check_float("learning_rate", lr, 0.0, lo_open=True)

    def _t(self, x: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x), dtype=torch.float32, device=self.device)

    @torch.inference_mode()
    def collect_rollout(self) -> None:
        """``n_steps`` steps of every env with the carried LSTM state, then GAE."""
        if self._obs is None:
            self._obs, _ = self.env.reset(seed=self.seed)
        buf = self.buffer
        buf.reset()
        obs, state, starts = self._obs, self._state, self._starts
        for _ in range(self.n_steps):
            a, logp, v, new_state = self.model.step(self._t(obs), state, self._t(starts),
                                                    generator=self.generator)
            a_np = a.cpu().numpy()
            env_a = a_np if self.discrete else np.clip(a_np, self._low, self._high)
            next_obs, r, term, trunc, info = self.env.step(env_a)
            self._ep_ret += r
            done = np.logical_or(term, trunc)
            trunc_only = np.logical_and(trunc, ~term)
            fv = None
            if trunc_only.any():
                fv = np.zeros(self.n_envs, np.float32)
                idx = np.flatnonzero(trunc_only)
                final = np.stack([info["final_obs"][i] for i in idx])
                sub = (new_state[0][:, idx], new_state[1][:, idx])
                fv[idx] = self.model.value(self._t(final), sub,
                                           torch.zeros(len(idx), device=self.device)).cpu().numpy()
            buf.add(obs, a_np, r, done, v.cpu().numpy(), logp.cpu().numpy(),
                    truncated=trunc_only, final_values=fv, episode_starts=starts,
                    state=(state[0].cpu().numpy(), state[1].cpu().numpy()))
            for i in np.flatnonzero(done):
                self.episode_returns.append(float(self._ep_ret[i]))
                self._ep_ret[i] = 0.0
            obs, state, starts = next_obs, new_state, done.astype(np.float32)
            self.num_timesteps += self.n_envs
        self._obs, self._state, self._starts = obs, state, starts
        last_v = self.model.value(self._t(obs), state, self._t(starts)).cpu().numpy()
        buf.compute_returns_and_advantages(last_v)

    def train(self, progress_remaining: float) -> dict[str, float]:
        for g in self.optimizer.param_groups:
            g["lr"] = self._lr(progress_remaining)
        self.last_stats = recurrent_ppo_update(
            self.model, self.optimizer, self.buffer, seq_len=self.seq_len,
            batch_seqs=self.batch_seqs, clip=self.clip_range, vf_coef=self.vf_coef,
            ent_coef=self.ent_coef, max_grad_norm=self.max_grad_norm, epochs=self.n_epochs,
            generator=self.np_rng)
        return self.last_stats

    def learn(self, total_timesteps: int, callback: Callable[[RecurrentPPO], None] | None = None
              ) -> RecurrentPPO:
        total = check_int("total_timesteps", total_timesteps)
        start = self.num_timesteps
        while self.num_timesteps - start < total:
            progress = 1.0 - (self.num_timesteps - start) / total
            self.collect_rollout()
            self.train(progress)
            if callback is not None:
                callback(self)
        return self

    @torch.inference_mode()
    def act(self, obs: np.ndarray, state: LSTMState | None = None,
            episode_start: bool | np.ndarray = False, deterministic: bool = True
            ) -> tuple[np.ndarray, LSTMState]:
        """Action(s) for ``obs (O,)`` or ``(B, O)`` and the next state (pass it back in;
        ``state=None`` or ``episode_start=True`` starts from zeros)."""
        o = self._t(obs)
        single = o.dim() == 1
        o = o.reshape(1, -1) if single else o
        b = o.shape[0]
        if state is None:
            state = self.model.initial_state(b, self.device)
        st = self._t(np.broadcast_to(np.asarray(episode_start, np.float32), (b,)).copy())
        a, _, _, new_state = self.model.step(o, state, st, deterministic=deterministic,
                                             generator=self.generator)
        out = a.cpu().numpy()
        if not self.discrete:
            out = np.clip(out, self._low, self._high)
        return (out[0] if single else out), new_state

    def state_dict(self) -> dict[str, Any]:
        return {"model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
                "num_timesteps": self.num_timesteps, "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.num_timesteps = int(state["num_timesteps"])
        self.generator.set_state(state["generator"])
