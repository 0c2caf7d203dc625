"""MORL-based baseline (``morl``): two sub-task PER double DQNs (collision avoidance, goal
reaching) combined by a learned gate (Computational Intelligence and Neuroscience 2023,
2146314; REFERENCE.md; docs/baselines.md).

- **Sub-rewards.** Goal reaching: the environment's reward (progress along the plan, time,
  goal bonus, event penalties), times ``reward_scale``. Avoidance: ``-avoid_coef max(0, 1 -
  r_min / avoid_radius)`` per step (``r_min`` the nearest lidar return after the step)
  and ``-avoid_penalty`` on a collision or grounding.
- **Sub-task networks.** Each a (double, PER) ``DQNLearner`` with its own buffer and
  n-step writer (the same transitions, its own reward), masked like DDQN.
- **Gate.** ``w(s) = softmax(g(s))`` (2 weights, summing to 1);
  ``Q(s, a) = w_avoid(s) Q_avoid(s, a) + w_goal(s) Q_goal(s, a)``. The gate learns by the
  TD error of the combined Q on the environment reward (sub-networks held fixed):
  ``y = r + d (1 - term) Q'(s', argmax_a' [Q(s', a') masked])`` with ``Q'`` the combination
  of the target networks under the gate; acting is the masked argmax of ``Q``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch

from ..rl import PrioritizedReplayBuffer, ReplayBuffer, mlp
from ..rl.dqn import DQNLearner
from .collection import NStepWriter, StepBatch, field
from .discrete import masked_argmax
from .flat import OffPolicyConfig
from .registry import register_agent
from .value_based import DDQN, DDQNConfig

__all__ = ["MORL", "MORLConfig", "gate_weights"]


@dataclasses.dataclass
class MORLConfig(DDQNConfig):
    """DDQNConfig (each sub-task network) plus the gate and the avoidance sub-reward."""

    prioritized: bool = True
    gate_hidden: tuple[int, ...] = (64,)
    gate_lr: float = 1e-4
    avoid_radius: float = 1.0
    avoid_coef: float = 0.1
    avoid_penalty: float = 20.0

    def check(self) -> None:
        super().check()
        for k in ("gate_lr", "avoid_radius"):
            if not getattr(self, k) > 0:
                raise ValueError(f"agent.{k}: expected a positive value, got {getattr(self, k)!r}")
        for k in ("avoid_coef", "avoid_penalty"):
            if getattr(self, k) < 0:
                raise ValueError(f"agent.{k}: expected a value >= 0, got {getattr(self, k)!r}")
        if not self.gate_hidden or any(h < 1 for h in self.gate_hidden):
            raise ValueError("agent.gate_hidden: expected a non-empty list of positive integers")


def gate_weights(gate: torch.nn.Module, obs: torch.Tensor) -> torch.Tensor:
    """``(B, 2)`` softmax weights (avoidance, goal) of the gate at ``obs``."""
    return torch.softmax(gate(obs), dim=-1)


class MORL(DDQN):
    """Sub-task Q-networks combined by a learned gate (module docstring). ``self.learner``
    is the goal network (the base's), ``self.avoid`` the avoidance one."""

    config_cls: ClassVar[type[OffPolicyConfig]] = MORLConfig

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        hp = self.hp
        self.avoid = DQNLearner(self.in_dim, self.K, hidden=tuple(hp.hidden_sizes), dueling=hp.dueling, lr=hp.lr,
                                double=hp.double, tau=hp.tau, target_update_interval=hp.target_update_interval,
                                max_grad_norm=hp.max_grad_norm, device=device, seed=self.seed + 101)
        kw = dict(device=self.learner.device, seed=self.seed + 13, extras={"next_mask": (self.K,)}, gamma=hp.gamma)
        if hp.prioritized:
            self.avoid_buffer: ReplayBuffer = PrioritizedReplayBuffer(int(hp.buffer_size), self.in_dim, (),
                                                                      alpha=hp.per_alpha, beta=hp.per_beta,
                                                                      beta_steps=hp.per_beta_steps, **kw)
        else:
            self.avoid_buffer = ReplayBuffer(int(hp.buffer_size), self.in_dim, (), **kw)
        self.avoid_nstep = NStepWriter(self.avoid_buffer, self.n, int(hp.n_step), float(hp.gamma))
        gen = torch.Generator().manual_seed(self.seed + 103)
        self.gate = mlp(self.in_dim, 2, tuple(hp.gate_hidden), generator=gen).to(self.device)
        self.gate_opt = torch.optim.Adam(self.gate.parameters(), lr=hp.gate_lr)
        self.lidar = self.obs_layout["lidar"]
        self._gate_loss = math.nan
        self._w_avoid = math.nan

    # ------------------------------------------------------------------ the combination
    def combined_q(self, x: torch.Tensor, target: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """``(Q (B, K), w (B, 2))``: the gate's mix of the sub-task Q values (detached)."""
        qa = (self.avoid.q_target if target else self.avoid.q)(x).detach()
        qg = (self.learner.q_target if target else self.learner.q)(x).detach()
        w = gate_weights(self.gate, x)
        return w[:, :1] * qa + w[:, 1:] * qg, w

    def greedy(self, x: np.ndarray, mask: np.ndarray, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            q, _ = self.combined_q(torch.as_tensor(x, dtype=torch.float32, device=self.device))
        return masked_argmax(q.cpu().numpy(), mask)

    def avoid_reward(self, step: StepBatch) -> np.ndarray:
        """The avoidance sub-reward of the step (module docstring)."""
        hp, n = self.hp, self.n
        r_min = step.real_next[:, self.lidar].min(1) * self.lidar_range
        finals = step.infos.get("final_info", {})
        hit = np.zeros(n, dtype=bool)
        for k in ("collision", "grounding"):
            now = field(step.infos, k, n, 0.0).astype(bool)
            end = field(finals, k, n, 0.0).astype(bool) if finals else np.zeros(n, dtype=bool)
            hit |= np.where(step.done, end, now)
        return -hp.avoid_coef * np.maximum(0.0, 1.0 - r_min / hp.avoid_radius) - hp.avoid_penalty * hit

    # ------------------------------------------------------------------ training
    def on_reset(self, obs: np.ndarray, infos: Mapping[str, Any]) -> None:
        super().on_reset(obs, infos)
        self.avoid_nstep.clear()

    def observe(self, step: StepBatch) -> dict[str, float]:
        assert self._win is not None
        x = self._win.reshape(self.n, -1)
        nx = self._window(self._win, self.encode(step.real_next)).reshape(self.n, -1)
        self.avoid_nstep.add(x, step.action.astype(np.float32), self.avoid_reward(step), nx, step.terminated,
                             step.done, None, {"next_mask": self._next_mask(step)})
        out = super().observe(step)  # the goal network's storage and updates
        return {**out, "gate_loss": self._gate_loss, "gate_w_avoid": self._w_avoid}

    def update_once(self) -> None:
        super().update_once()
        hp = self.hp
        b = self.avoid_buffer.sample(hp.batch_size)
        s = self.avoid.update(b, stats=False)
        if isinstance(self.avoid_buffer, PrioritizedReplayBuffer):
            self.avoid_buffer.update_priorities(b.indices, s["td_error"])
        self.update_gate()

    def update_gate(self) -> float:
        """One gate step on a batch of the goal buffer (environment rewards); returns the loss."""
        b = self.buffer.sample(self.hp.batch_size)
        with torch.no_grad():
            q_next, _ = self.combined_q(b.next_obs)
            q_next_t, _ = self.combined_q(b.next_obs, target=True)
            nm = b.extras["next_mask"] > 0.5
            a_star = q_next.masked_fill(~nm, -math.inf).argmax(-1, keepdim=True)
            y = b.rewards + b.discounts * (1.0 - b.terminated) * q_next_t.gather(-1, a_star).squeeze(-1)
        q, w = self.combined_q(b.obs)
        qa = q.gather(-1, b.actions.long().reshape(-1, 1)).squeeze(-1)
        loss = (b.weights * (qa - y).pow(2)).mean()
        self.gate_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.gate_opt.step()
        self._gate_loss = float(loss.detach())
        self._w_avoid = float(w[:, 0].mean().detach())
        return self._gate_loss

    # ------------------------------------------------------------------ state
    def method_state(self) -> dict[str, Any]:
        return {**super().method_state(), "avoid": self.avoid.state_dict(), "gate": self.gate.state_dict(),
                "gate_opt": self.gate_opt.state_dict()}

    def load_method_state(self, state: Mapping[str, Any]) -> None:
        super().load_method_state(state)
        self.avoid.load_state_dict(dict(state["avoid"]))
        self.gate.load_state_dict(state["gate"])
        self.gate_opt.load_state_dict(state["gate_opt"])
        self.avoid_nstep.clear()

    def generators(self) -> dict[str, np.random.Generator]:
        return {**super().generators(), "avoid_replay": self.avoid_buffer.rng}


register_agent("morl", MORL, overwrite=True)
