"""I-DDPG (``i_ddpg``): DDPG with prioritized replay and an action-change penalty on the
continuous ``(v, omega)`` command (REFERENCE.md: 256-256 networks, a shared encoder,
prioritized replay, an action-change penalty; docs/baselines.md).

- Actor ``mu(s)`` and critic ``Q(s, a)`` (``DDPGLearner`` with ``td3=False``: one critic,
  no target smoothing, an actor step per critic step), Polyak targets.
- Replay: proportional PER (``per_alpha``, ``per_beta`` annealed to 1), priorities
  ``|td|`` after each critic step; n-step returns by ``NStepWriter``.
- The actor loss adds ``change_coef ||mu(s) - a_prev||^2``, ``a_prev`` the command the
  member executed one step before (stored as the buffer extra ``prev_action``; zero at an
  episode's first step: the robot starts at rest); its gradient pulls ``mu(s)`` toward
  the previous command, ``2 change_coef (mu(s) - a_prev)``.
- Exploration: Gaussian noise ``N(0, action_noise^2)`` on the command, uniform random
  commands before ``learning_starts``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch

from ..rl import PrioritizedReplayBuffer
from ..rl.ddpg import DDPGLearner, action_change_penalty
from .collection import NStepWriter, StepBatch
from .flat import FlatAgent, OffPolicyConfig, updates_due
from .registry import register_agent

__all__ = ["IDDPG", "IDDPGConfig"]


@dataclasses.dataclass
class IDDPGConfig(OffPolicyConfig):
    """OffPolicyConfig (256-256 networks, lr 1e-3: SB3's DDPG) plus PER, the penalty and
    the exploration noise."""

    lr: float = 1e-3
    hidden_sizes: tuple[int, ...] = (256, 256)
    per_alpha: float = 0.6
    per_beta: float = 0.4
    per_beta_steps: int = 100_000
    change_coef: float = 0.1
    action_noise: float = 0.1

    def check(self) -> None:
        super().check()
        for k in ("per_alpha", "per_beta"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ValueError(f"agent.{k}: expected a value in [0, 1], got {getattr(self, k)!r}")
        if self.per_beta_steps < 1:
            raise ValueError(f"agent.per_beta_steps: expected an integer >= 1, got {self.per_beta_steps!r}")
        for k in ("change_coef", "action_noise"):
            if getattr(self, k) < 0:
                raise ValueError(f"agent.{k}: expected a value >= 0, got {getattr(self, k)!r}")


_STATS = ("critic_loss", "q", "actor_loss", "penalty")


class IDDPG(FlatAgent):
    """DDPG + PER + the action-change penalty (module docstring)."""

    config_cls: ClassVar[type[OffPolicyConfig]] = IDDPGConfig
    supported_actions: ClassVar[tuple[str, ...]] = ("box",)

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        hp = self.hp
        self.ddpg = DDPGLearner(self.obs_dim, 2, hidden=tuple(hp.hidden_sizes), lr=hp.lr, tau=hp.tau, td3=False,
                                penalty=action_change_penalty(hp.change_coef), device=device, seed=self.seed)
        self.buffer = PrioritizedReplayBuffer(int(hp.buffer_size), self.obs_dim, 2, alpha=hp.per_alpha,
                                              beta=hp.per_beta, beta_steps=hp.per_beta_steps,
                                              device=self.ddpg.device, seed=self.seed + 11,
                                              extras={"prev_action": 2}, gamma=hp.gamma)
        self.nstep = NStepWriter(self.buffer, self.n, int(hp.n_step), float(hp.gamma))
        self._prev = np.zeros((self.n, 2), dtype=np.float32)
        self._updates = 0
        self._stats = {k: math.nan for k in _STATS}

    def on_reset(self, obs: np.ndarray, infos: Mapping[str, Any]) -> None:
        self._prev = np.zeros((self.n, 2), dtype=np.float32)
        self.nstep.clear()

    def act_batch(self, obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        if self._steps < self.hp.learning_starts:
            return self.rng.uniform(-1.0, 1.0, (self.n, 2)).astype(np.float32)
        return self.ddpg.act(obs, noise=self.hp.action_noise).astype(np.float32)

    def observe(self, step: StepBatch) -> dict[str, float]:
        hp = self.hp
        self.nstep.add(step.obs, step.a_exec, hp.reward_scale * step.reward, step.real_next, step.terminated,
                       step.done, {"prev_action": self._prev})
        self._prev = np.where(step.done[:, None], 0.0, step.a_exec).astype(np.float32)
        if len(self.buffer) >= hp.batch_size:
            for _ in range(updates_due(self._steps, hp.learning_starts, hp.env_steps_per_update, self._updates)):
                want = (self._updates + 1) % 50 == 0 or self._updates == 0
                b = self.buffer.sample(hp.batch_size)
                s = self.ddpg.update(b, stats=want)
                self.buffer.update_priorities(b.indices, s["td_error"])
                self._updates += 1
                if want:
                    self._stats = {k: float(s[k]) for k in _STATS if k in s}
        return {**{f"ddpg_{k}": v for k, v in self._stats.items()}, "ddpg_updates": float(self._updates)}

    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        o = self.check_obs(obs)
        noise = 0.0 if deterministic else self.hp.action_noise
        return self.ddpg.act(o, noise=noise).astype(np.float32), None

    def method_state(self) -> dict[str, Any]:
        return {"ddpg": self.ddpg.state_dict(), "updates": self._updates}

    def load_method_state(self, state: Mapping[str, Any]) -> None:
        self.ddpg.load_state_dict(dict(state["ddpg"]))
        self._updates = int(state["updates"])
        self.nstep.clear()

    def generators(self) -> dict[str, np.random.Generator]:
        return {"replay": self.buffer.rng}


register_agent("i_ddpg", IDDPG, overwrite=True)
