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
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from ..rl import make_generator
from ..rl.encoders import SectorAttention, SplitEncoder
from ..rl.recurrent_ppo import RecurrentActorCritic
from .flat import FlatConfig
from .recurrent_flat import RecurrentPPOAgent, RecurrentPPOConfig
from .registry import register_agent

__all__ = ["IPPO", "IPPOConfig", "build_ippo_model"]


@dataclasses.dataclass
class IPPOConfig(RecurrentPPOConfig):
    """RecurrentPPOConfig (PPO, LSTM and heads) plus the attention: ``n_sectors`` lidar
    tokens, ``d_model``, ``n_heads``, ``ff_dim``, ``attn_layers``, and ``lstm_layers``."""

    n_sectors: int = 8
    d_model: int = 32
    n_heads: int = 4
    ff_dim: int = 64
    attn_layers: int = 1
    lstm_layers: int = 1

    def check(self) -> None:
        super().check()
        w = "agent"
        for k in ("n_sectors", "d_model", "n_heads", "ff_dim", "attn_layers", "lstm_layers"):
            if getattr(self, k) < 1:
                raise ValueError(f"{w}.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        if self.d_model % self.n_heads:
            raise ValueError(f"{w}.n_heads: {self.n_heads} does not divide d_model {self.d_model}")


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


class IPPO(RecurrentPPOAgent):
    """IPPO on the flat scaffolding (module docstring)."""

    config_cls: ClassVar[type[FlatConfig]] = IPPOConfig
    supported_actions: ClassVar[tuple[str, ...]] = ("box",)

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        if "lidar" not in self.obs_layout:
            raise ValueError(f"env: ippo attends over the lidar, the observation layout has none "
                             f"({', '.join(self.obs_layout)})")
        model = build_ippo_model(self.hp, self.obs_dim, self.obs_layout["lidar"], make_generator(self.seed + 41))
        self.setup_ppo(model, self.obs_dim, np.random.default_rng([self.seed, 47]))

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        o = self.check_obs(obs)
        layers, hidden = self.model.state_shape
        if state is None:
            h = c = torch.zeros(layers, 1, hidden, device=self.device)
        else:
            try:
                h, c = state
            except (TypeError, ValueError) as exc:
                raise ValueError(f"state: expected None or the (h, c) pair predict returned, got {state!r}") from exc
            h, c = self.check_lstm_state(h, c)
        a, _, _, (h2, c2) = self.model.step(self._t(o[None]), (h, c), torch.zeros(1, device=self.device),
                                            deterministic=deterministic, generator=self.sample_gen)
        cmd = np.clip(a[0].cpu().numpy().astype(np.float32), -1.0, 1.0)
        return cmd, (h2.cpu().numpy(), c2.cpu().numpy())

    def generators(self) -> dict[str, np.random.Generator]:
        return {"shuffle": self.shuffle_rng}


register_agent("ippo", IPPO, overwrite=True)
