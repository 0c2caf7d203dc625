"""IPPO (``ippo``): recurrent PPO with self-attention over the lidar sectors and an LSTM.

Reading (paper not found; REFERENCE.md: "PPO with self-attention over lidar sectors and an
LSTM(128); recurrent PPO on 16-32 step chunks"; docs/baselines.md):

- **Network** (:class:`~cdhssrl.rl.RecurrentActorCritic`): the observation's lidar
  (``obs_layout["lidar"]``, 32 beams) is cut into ``n_sectors`` sectors of consecutive
  beams, each sector a token (its beams' ranges, a linear embedding plus a learned
  position embedding); ``attn_layers`` pre-LN self-attention blocks
  (:class:`~cdhssrl.rl.encoders.SectorAttention`, ``n_heads`` heads, feed-forward
  ``ff_dim``) and a mean over the tokens give ``d_model`` lidar features, concatenated
  with the rest of the observation (:class:`~cdhssrl.rl.encoders.SplitEncoder`) ->
  LSTM(``lstm_hidden`` = 128) -> a Gaussian policy head and a value head (MLPs
  ``head_hidden``, tanh), one LSTM shared by both.
- **Collection** (the flat scaffolding, :class:`~cdhssrl.agents.flat.FlatAgent`): the
  ``num_envs`` members step together; the LSTM state of every member is carried from
  step to step and zeroed where an episode begins (``episode_starts``); each step stores
  the observation, the sampled (unclipped) action, its log-prob, ``V``, the state fed in
  and the start flag (:class:`~cdhssrl.rl.RecurrentRolloutBuffer`). The command executed
  is the sample clipped to ``[-1, 1]^2``; the physical mode comes from the environment's
  rule-based switch. A time-limit truncation bootstraps with ``V`` of the true last
  observation (from the member's state after the step).
- **Update**: every ``n_steps`` vector steps, GAE(``gae_lambda``) and ``n_epochs`` passes
  of clipped PPO over shuffled minibatches of ``batch_seqs`` chunks of ``seq_len``
  consecutive steps (``recurrent_ppo_update``: truncated BPTT from each chunk's stored
  first state, the state zeroed inside a chunk where an episode begins).
- **Acting** (:meth:`IPPO.predict`): ``state`` is the LSTM state ``(h, c)`` (numpy arrays
  ``(layers, 1, lstm_hidden)``); ``None`` at an episode's first step starts from zeros.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from ..rl import make_generator
from ..rl.encoders import SectorAttention, SplitEncoder
from ..rl.recurrent_ppo import RecurrentActorCritic, RecurrentRolloutBuffer, recurrent_ppo_update
from .collection import StepBatch
from .flat import FlatAgent, FlatConfig
from .registry import register_agent

__all__ = ["IPPO", "IPPOConfig", "build_ippo_model"]

_STATS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction")


@dataclasses.dataclass
class IPPOConfig(FlatConfig):
    """FlatConfig plus recurrent PPO and the network.

    PPO: ``n_steps`` vector steps per rollout (``n_steps x num_envs`` env steps), chunks of
    ``seq_len`` steps (must divide ``n_steps``), ``batch_seqs`` chunks per minibatch,
    ``n_epochs``, ``lr``, ``clip_range``, ``ent_coef``, ``vf_coef``, ``gae_lambda``,
    ``max_grad_norm``, ``target_kl`` (None: no early stop). Network: ``n_sectors`` lidar
    tokens, ``d_model``, ``n_heads``, ``ff_dim``, ``attn_layers``, ``lstm_hidden``,
    ``lstm_layers``, ``head_hidden``, ``log_std_init``.
    """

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
    n_sectors: int = 8
    d_model: int = 32
    n_heads: int = 4
    ff_dim: int = 64
    attn_layers: int = 1
    lstm_hidden: int = 128
    lstm_layers: int = 1
    head_hidden: tuple[int, ...] = (64,)
    log_std_init: float = -0.5

    def check(self) -> None:
        super().check()
        w = "agent"
        for k in ("n_steps", "seq_len", "batch_seqs", "n_epochs", "n_sectors", "d_model", "n_heads", "ff_dim",
                  "attn_layers", "lstm_hidden", "lstm_layers"):
            if getattr(self, k) < 1:
                raise ValueError(f"{w}.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        if self.n_steps % self.seq_len:
            raise ValueError(f"{w}.seq_len: {self.seq_len} does not divide n_steps {self.n_steps}")
        chunks = self.num_envs * self.n_steps // self.seq_len
        if self.batch_seqs > chunks:
            raise ValueError(f"{w}.batch_seqs: {self.batch_seqs} exceeds the {chunks} chunks of a rollout "
                             f"(num_envs x n_steps / seq_len)")
        if self.d_model % self.n_heads:
            raise ValueError(f"{w}.n_heads: {self.n_heads} does not divide d_model {self.d_model}")
        for k in ("lr", "clip_range", "max_grad_norm"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{w}.{k}: expected a positive value, got {getattr(self, k)!r}")
        for k in ("ent_coef", "vf_coef"):
            if getattr(self, k) < 0:
                raise ValueError(f"{w}.{k}: expected a value >= 0, got {getattr(self, k)!r}")
        if not 0.0 <= self.gae_lambda <= 1.0:
            raise ValueError(f"{w}.gae_lambda: expected a value in [0, 1], got {self.gae_lambda!r}")
        if self.target_kl is not None and not self.target_kl > 0:
            raise ValueError(f"{w}.target_kl: expected null or a positive value, got {self.target_kl!r}")
        if not self.head_hidden or any(h < 1 for h in self.head_hidden):
            raise ValueError(f"{w}.head_hidden: expected a non-empty list of positive integers, "
                             f"got {self.head_hidden!r}")


def build_ippo_model(hp: IPPOConfig, obs_dim: int, lidar: slice, generator: torch.Generator
                     ) -> RecurrentActorCritic:
    """The actor-critic of the module docstring for observations of width ``obs_dim`` whose
    lidar occupies ``lidar`` (a slice of ``obs_layout``).

    Raises:
        ValueError: ``agent.n_sectors`` not dividing the lidar's beams.
    """
    start, stop = int(lidar.start), int(lidar.stop)
    beams = stop - start
    if beams % hp.n_sectors:
        raise ValueError(f"agent.n_sectors: {hp.n_sectors} does not divide the lidar's {beams} beams")
    att = SectorAttention(hp.n_sectors, beams // hp.n_sectors, d_model=hp.d_model, n_heads=hp.n_heads,
                          ff_dim=hp.ff_dim, n_layers=hp.attn_layers, generator=generator)
    enc = SplitEncoder(obs_dim, (start, stop), att)
    return RecurrentActorCritic(obs_dim, act_dim=2, lstm_hidden=hp.lstm_hidden, lstm_layers=hp.lstm_layers,
                                hidden=tuple(hp.head_hidden), activation=nn.Tanh, encoder=enc,
                                log_std_init=hp.log_std_init, generator=generator)


class IPPO(FlatAgent):
    """IPPO on the flat scaffolding (module docstring)."""

    config_cls: ClassVar[type[FlatConfig]] = IPPOConfig
    supported_actions: ClassVar[tuple[str, ...]] = ("box",)

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        hp = self.hp
        if "lidar" not in self.obs_layout:
            raise ValueError(f"env: ippo attends over the lidar, the observation layout has none "
                             f"({', '.join(self.obs_layout)})")
        self.model = build_ippo_model(hp, self.obs_dim, self.obs_layout["lidar"],
                                      make_generator(self.seed + 41)).to(device)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=hp.lr, eps=1e-5)
        self.sample_gen = make_generator(self.seed + 43, device)
        self.shuffle_rng = np.random.default_rng([self.seed, 47])
        self.buffer = RecurrentRolloutBuffer(int(hp.n_steps), self.n, self.obs_dim, (2,),
                                             state_shape=self.model.state_shape, gamma=hp.gamma,
                                             gae_lambda=hp.gae_lambda, device=device)
        self.updates = 0
        self._ppo_stats = {k: math.nan for k in _STATS}
        self._state = self.model.initial_state(self.n, device)
        self._starts = np.ones(self.n, np.float32)
        self._pending: tuple[Any, ...] | None = None

    def _t(self, x: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x), dtype=torch.float32, device=self.device)

    # ------------------------------------------------------------------ collection
    def on_reset(self, obs: np.ndarray, infos: Mapping[str, Any]) -> None:
        self._state = self.model.initial_state(self.n, self.device)
        self._starts = np.ones(self.n, np.float32)
        self.buffer.reset()  # a rollout does not span a reset of all members

    @torch.inference_mode()
    def act_batch(self, obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        state, starts = self._state, self._starts
        a, logp, v, new_state = self.model.step(self._t(obs), state, self._t(starts), generator=self.sample_gen)
        a_np = a.cpu().numpy().astype(np.float32)
        self._pending = (state, starts, a_np, logp.cpu().numpy(), v.cpu().numpy(), new_state)
        return np.clip(a_np, -1.0, 1.0)

    @torch.inference_mode()
    def _values(self, obs: np.ndarray, state: Any, starts: np.ndarray) -> np.ndarray:
        return self.model.value(self._t(obs), state, self._t(starts)).cpu().numpy()

    def observe(self, step: StepBatch) -> dict[str, float]:
        assert self._pending is not None
        state, starts, a_np, logp, v, new_state = self._pending
        self._pending = None
        done = step.terminated | step.truncated
        trunc_only = step.truncated & ~step.terminated
        fv = None
        if trunc_only.any():  # bootstrap the time limit from the true last observation
            idx = np.flatnonzero(trunc_only)
            fv = np.zeros(self.n, np.float32)
            fv[idx] = self._values(step.real_next[idx], (new_state[0][:, idx], new_state[1][:, idx]),
                                   np.zeros(len(idx), np.float32))
        self.buffer.add(step.obs, a_np, step.reward, done, v, logp, truncated=trunc_only, final_values=fv,
                        episode_starts=starts, state=(state[0].cpu().numpy(), state[1].cpu().numpy()))
        self._state, self._starts = new_state, done.astype(np.float32)
        if self.buffer.full:
            self._update(step.next_obs)
        return {**{f"ppo_{k}": v for k, v in self._ppo_stats.items()}, "ppo_updates": float(self.updates)}

    def _update(self, next_obs: np.ndarray) -> None:
        hp = self.hp
        self.buffer.compute_returns_and_advantages(self._values(next_obs, self._state, self._starts))
        out = recurrent_ppo_update(self.model, self.optimizer, self.buffer, seq_len=hp.seq_len,
                                   batch_seqs=hp.batch_seqs, clip=hp.clip_range, vf_coef=hp.vf_coef,
                                   ent_coef=hp.ent_coef, max_grad_norm=hp.max_grad_norm, epochs=hp.n_epochs,
                                   target_kl=hp.target_kl, generator=self.shuffle_rng)
        self.buffer.reset()
        self.updates += 1
        self._ppo_stats = {k: float(out[k]) for k in _STATS}

    # ------------------------------------------------------------------ acting
    @torch.inference_mode()
    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        o = self.check_obs(obs)
        layers, hidden = self.model.state_shape
        if state is None:
            h = c = torch.zeros(layers, 1, hidden, device=self.device)
        else:
            try:
                h, c = (self._t(s) for s in state)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"state: expected None or the (h, c) pair predict returned, got {state!r}") from exc
            if tuple(h.shape) != (layers, 1, hidden) or tuple(c.shape) != (layers, 1, hidden):
                raise ValueError(f"state: expected (h, c) of shape {(layers, 1, hidden)}, got "
                                 f"{tuple(h.shape)}, {tuple(c.shape)}")
        a, _, _, (h2, c2) = self.model.step(self._t(o[None]), (h, c), torch.zeros(1, device=self.device),
                                            deterministic=deterministic, generator=self.sample_gen)
        cmd = np.clip(a[0].cpu().numpy().astype(np.float32), -1.0, 1.0)
        return cmd, (h2.cpu().numpy(), c2.cpu().numpy())

    # ------------------------------------------------------------------ state
    def method_state(self) -> dict[str, Any]:
        return {"model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
                "updates": self.updates, "sample": self.sample_gen.get_state()}

    def load_method_state(self, state: Mapping[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.updates = int(state["updates"])
        self.sample_gen.set_state(state["sample"])
        self.buffer.reset()  # a partial rollout is not kept across a resume

    def generators(self) -> dict[str, np.random.Generator]:
        return {"shuffle": self.shuffle_rng}


register_agent("ippo", IPPO, overwrite=True)
