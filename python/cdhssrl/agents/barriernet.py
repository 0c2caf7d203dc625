"""BarrierNet: a policy outputs a reference command and barrier gains through a
differentiable QP layer (``barriernet``), trained with SAC.

Reading (Xiao et al., BarrierNet; REFERENCE.md "BarrierNet"; docs/baselines.md): the
network outputs the reference command ``u_ref`` and positive class-K gains
``p = gain_max * sigmoid(.)`` (``gain_max`` 4, as in the original's ``4 sigmoid``); the
executed command is the solution of the QP

    ``min |a - u_ref|^2  s.t.  A_i a <= p_{kind(i)} b_i  (barrier rows),  A_j a <= b_j  (others),  box``

over the ``rows_kept`` rows nearest to binding at the current state. The rows are the
project's control-barrier rows (:mod:`cdhssrl.safety`; the barrier kinds obstacle, vessel,
shore, grounding and boundary have ``b = gamma h``, so the gain scales the class-K rate
``gamma``: a gain below 1 makes a barrier more conservative, above 1 more permissive);
the QP is solved exactly and differentiably by :func:`cdhssrl.safety.project_torch`.

Training: SAC over the network's output ``(u_ref, gain logits)`` (7 numbers, tanh-squashed;
``p = gain_max (tanh + 1) / 2 = gain_max sigmoid(2 u)``), the critics scoring the
*executed* command ``Q(s, QP_s(u_ref, p))``, the actor's gradient flowing through the QP
into both ``u_ref`` and the gains (the original trains by imitation through the QP; no
expert here, so the RL objective replaces the imitation loss). The target uses the QP at
the next state's rows (stored with each transition).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from ..rl import ReplayBuffer, SACLearner, TwinQCritic
from ..rl.sac import _adam
from ..safety import KIND_CODES, project_torch
from .collection import NStepWriter, StepBatch
from .discrete import RowSource, RowsInfo
from .flat import FlatAgent, OffPolicyConfig, updates_due
from .registry import register_agent

__all__ = ["BARRIER_KINDS", "BarrierNet", "BarrierNetConfig", "BarrierSAC", "barrier_qp", "gains_of"]

#: Row kinds whose right-hand side is a class-K term ``gamma h`` (each gets a gain).
BARRIER_KINDS = ("obstacle", "vessel", "shore", "grounding", "boundary")
_SLOT = np.full(256, len(BARRIER_KINDS), dtype=np.int64)  # kind code -> gain slot (last: gain 1)
for _i, _k in enumerate(BARRIER_KINDS):
    _SLOT[KIND_CODES[_k]] = _i


def gains_of(out: torch.Tensor, gain_max: float) -> torch.Tensor:
    """The positive gains ``(B, G)`` from the network's squashed output ``(B, 2 + G)``:
    ``gain_max (tanh + 1) / 2`` in ``(0, gain_max)``."""
    return gain_max * 0.5 * (out[:, 2:] + 1.0)


def barrier_qp(out: torch.Tensor, rows: torch.Tensor, kinds: torch.Tensor, gain_max: float) -> torch.Tensor:
    """The executed commands ``(B, 2)`` of network outputs ``out (B, 2 + G)`` at states with
    rows ``(B, k, 3)`` (``A_i0, A_i1, b_i``) of kinds ``(B, k)`` (codes; 255 unused):
    the exact QP of the module docstring, differentiable in ``out``."""
    u_ref = out[:, :2]
    g = gains_of(out, gain_max)
    slot = torch.as_tensor(_SLOT, device=out.device)[kinds.long().clamp(0, 255)]  # (B, k)
    g1 = torch.cat([g, torch.ones_like(g[:, :1])], 1)  # slot G: gain 1
    scale = torch.gather(g1, 1, slot)
    A, b = rows[..., :2].to(out.dtype), rows[..., 2].to(out.dtype)
    lo = torch.full((2,), -1.0, dtype=out.dtype, device=out.device)
    hi = torch.full((2,), 1.0, dtype=out.dtype, device=out.device)
    return project_torch(u_ref, A, b * scale, lo=lo, hi=hi, fallback=(0.0, 0.0))


class BarrierSAC(SACLearner):
    """SAC whose actor outputs ``(u_ref, gain logits)`` and whose critics score the QP's
    executed command: ``Q(s, QP_s(pi(s)))`` in the actor loss and the target."""

    def __init__(self, obs_dim: int, n_gains: int, gain_max: float, **kw: Any) -> None:
        super().__init__(obs_dim, 2 + n_gains, **kw)
        gen = torch.Generator().manual_seed(int(kw.get("seed") or 0) + 1)
        hidden = kw.get("hidden", (256, 256))
        act = nn.ReLU
        self.critic = TwinQCritic(obs_dim, 2, hidden, act, generator=gen).to(self.device)
        self.critic_target = TwinQCritic(obs_dim, 2, hidden, act, generator=gen).to(self.device)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())
        self.critic_optimizer = _adam(self._critic_params, self.lr, self.device)
        self.gain_max = float(gain_max)

    def update(self, batch: Any, *args: Any, stats: bool = True,  # type: ignore[override]
               **kw: Any) -> dict[str, torch.Tensor]:
        ex = batch.extras
        rows, kinds, nrows, nkinds = ex["rows"], ex["kinds"], ex["next_rows"], ex["next_kinds"]
        obs, next_obs = batch.obs, batch.next_obs
        alpha = self.log_alpha.detach().exp()
        out_pi, logp_pi = self.actor(obs, generator=self.generator)
        with torch.no_grad():
            out_next, logp_next = self.actor(next_obs, generator=self.generator)
            a_next = barrier_qp(out_next, nrows, nkinds, self.gain_max)
            q_next = self.critic_target.all_q(next_obs, a_next).amin(0)
            y = batch.rewards + batch.discounts * (1.0 - batch.terminated) * (q_next - alpha * logp_next)
        q = self.critic.all_q(obs, batch.actions)
        critic_loss = 0.5 * (q - y).pow(2).mean(1).sum()
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        for p in self._critic_params:
            p.requires_grad_(False)
        q_pi = self.critic.all_q(obs, barrier_qp(out_pi, rows, kinds, self.gain_max)).amin(0)
        for p in self._critic_params:
            p.requires_grad_(True)
        actor_loss = (alpha * logp_pi - q_pi).mean()
        alpha_loss = -(self.log_alpha * (logp_pi.detach() + self.target_entropy)).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        (actor_loss + (alpha_loss if self.learn_alpha else 0.0)).backward()
        self.actor_optimizer.step()
        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._critic_params, self.tau)
        self.n_updates += 1
        if not stats:
            return {}
        return {"critic_loss": critic_loss.detach(), "actor_loss": actor_loss.detach(), "alpha": alpha,
                "q": q.detach().mean(), "entropy": -logp_pi.detach().mean()}


@dataclasses.dataclass
class BarrierNetConfig(OffPolicyConfig):
    """OffPolicyConfig plus the QP layer: ``rows_kept`` rows, gains in ``(0, gain_max)``."""

    rows_kept: int = 8
    gain_max: float = 4.0

    def check(self) -> None:
        super().check()
        if not 1 <= self.rows_kept <= 33:
            raise ValueError(f"agent.rows_kept: expected an integer in [1, 33], got {self.rows_kept!r}")
        if not self.gain_max > 0:
            raise ValueError(f"agent.gain_max: expected a positive value, got {self.gain_max!r}")


_STATS = ("critic_loss", "actor_loss", "alpha", "q", "entropy")


class BarrierNet(FlatAgent):
    """BarrierNet on the flat scaffolding (module docstring)."""

    config_cls: ClassVar[type[OffPolicyConfig]] = BarrierNetConfig
    supported_actions: ClassVar[tuple[str, ...]] = ("box",)
    rows_needed: ClassVar[bool] = True

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        hp = self.hp
        self.n_gains = len(BARRIER_KINDS)
        self.sac = BarrierSAC(self.obs_dim, self.n_gains, hp.gain_max, hidden=tuple(hp.hidden_sizes), lr=hp.lr,
                              tau=hp.tau, init_alpha=hp.init_alpha, device=device, seed=self.seed)
        k = int(hp.rows_kept)
        self.buffer = ReplayBuffer(int(hp.buffer_size), self.obs_dim, 2, device=self.sac.device, seed=self.seed + 11,
                                   extras={"rows": (k, 3), "kinds": (k,), "next_rows": (k, 3), "next_kinds": (k,),
                                           "out": (2 + self.n_gains,)},
                                   gamma=hp.gamma)
        self.nstep = NStepWriter(self.buffer, self.n, int(hp.n_step), float(hp.gamma))
        self._updates = 0
        self._sac_stats = {k: math.nan for k in _STATS}
        self._pending: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._gain_w: list[float] = []

    # ------------------------------------------------------------------ acting
    def _rows_now(self) -> tuple[np.ndarray, np.ndarray]:
        return RowSource.nearest(*self.current_rows(), int(self.hp.rows_kept))

    def _execute(self, out: np.ndarray, rows: np.ndarray, kinds: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            dev = self.sac.device
            a = barrier_qp(torch.as_tensor(out, dtype=torch.float32, device=dev),
                           torch.as_tensor(rows, device=dev), torch.as_tensor(kinds.astype(np.int64), device=dev),
                           self.hp.gain_max)
        return a.cpu().numpy().astype(np.float32)

    def act_batch(self, obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        rows, kinds = self._rows_now()
        if self._steps < self.hp.learning_starts:
            out = self.rng.uniform(-1.0, 1.0, (self.n, 2 + self.n_gains)).astype(np.float32)
        else:
            out = self.sac.act(obs).astype(np.float32)
        self._pending = (rows, kinds, out)
        self._gain_w = (0.5 * self.hp.gain_max * (out[:, 2:] + 1.0)).mean(0).tolist()
        return self._execute(out, rows, kinds)

    def observe(self, step: StepBatch) -> dict[str, float]:
        hp = self.hp
        assert self._pending is not None
        rows, kinds, out = self._pending
        nrows, nkinds = self._rows_now()  # the members' states now (next episodes' first where one ended)
        done = step.done
        if done.any():  # the final state's rows are gone with the reset: the last state's stand in
            nrows, nkinds = nrows.copy(), nkinds.copy()
            nrows[done], nkinds[done] = rows[done], kinds[done]
        self.nstep.add(step.obs, step.a_exec, hp.reward_scale * step.reward, step.real_next, step.terminated, done,
                       {"rows": rows, "kinds": kinds.astype(np.float32), "out": out},
                       {"next_rows": nrows, "next_kinds": nkinds.astype(np.float32)})
        if len(self.buffer) >= hp.batch_size:
            for _ in range(updates_due(self._steps, hp.learning_starts, hp.env_steps_per_update, self._updates)):
                want = (self._updates + 1) % 50 == 0
                b = self.buffer.sample(hp.batch_size)
                s = self.sac.update(b, stats=want)
                self._updates += 1
                if want:
                    self._sac_stats = {k: float(s[k]) for k in _STATS}
        out_stats = {f"sac_{k}": v for k, v in self._sac_stats.items()}
        out_stats["sac_updates"] = float(self._updates)
        for i, name in enumerate(BARRIER_KINDS):
            out_stats[f"gain_{name}"] = float(self._gain_w[i]) if self._gain_w else math.nan
        return out_stats

    def wrap_env(self, env: Any) -> Any:
        return RowsInfo(super().wrap_env(env), int(self.hp.rows_kept))

    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        o = self.check_obs(obs)
        info = info or {}
        if "rows_now" not in info:
            raise ValueError("info: barriernet needs info['rows_now'] and info['row_kinds_now'] "
                             "(wrap the environment with agent.wrap_env)")
        out = self.sac.act(o, deterministic=deterministic)[None].astype(np.float32)
        a = self._execute(out, np.asarray(info["rows_now"], dtype=np.float32)[None],
                          np.asarray(info["row_kinds_now"])[None])
        return a[0], None

    # ------------------------------------------------------------------ state
    def method_state(self) -> dict[str, Any]:
        return {"sac": self.sac.state_dict(), "updates": self._updates}

    def load_method_state(self, state: Mapping[str, Any]) -> None:
        self.sac.load_state_dict(dict(state["sac"]))
        self._updates = int(state["updates"])
        self.nstep.clear()

    def generators(self) -> dict[str, np.random.Generator]:
        return {"replay": self.buffer.rng}


register_agent("barriernet", BarrierNet, overwrite=True)
