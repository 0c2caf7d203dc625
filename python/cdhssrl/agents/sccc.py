"""SCCC: the low-level option-conditioned SAC policy ``pi_L(a|s, o)`` and its safety layer.

Per step: ``a_raw ~ pi_L(.|s, o)`` in ``[-1, 1]^2`` (normalised ``(v, omega)``); the safety
layer projects it onto the rows ``A a <= b`` of the current state (``ConstraintBuilder``,
``SafetyProjector``, paper Eq. 18); the environment executes ``a_safe``.

What the critics learn from: ``Q(s, o, a_safe)``, the EXECUTED action (it is what caused
``r`` and ``s'``; a critic of ``a_raw`` would learn the projection's effect as part of the
environment and credit actions that never ran). The replay buffer stores ``a_safe`` as the
action and ``a_raw`` as an extra field. The actor maximises ``Q(s, o, pi(s, o))`` like plain
SAC (the projection is not differentiated through); it learns that its raw actions were
corrected from the low-level reward::

    r_L = r - risk_coef * P(collision or grounding | s, a_raw) - correction_coef * |a_raw - a_safe|^2

with ``P`` from :class:`~cdhssrl.safety.RiskModel` (analytic) at the pre-step state for
the raw action. ``o'`` in the target ``Q(s', o', a')`` is the option in force at ``s'``
(after the termination rule and a possible new choice), stored as ``next_cond``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from ..rl import ReplayBuffer, SACLearner
from ..safety import ConstraintBuilder, RiskModel, SafetyProjector
from .options import N_OPTIONS

__all__ = ["SCCC", "SafetyLayer"]


class SafetyLayer:
    """Projection and risk for one environment (preallocated rows; ``project=False``: identity)."""

    def __init__(self, *, project: bool = True, lambda_safe: float = 1.0, risk_tau: float = 0.5) -> None:
        self.builder = ConstraintBuilder()
        lo, hi = self.builder.box()
        self.enabled = bool(project)
        self.projector = SafetyProjector(max_rows=self.builder.max_rows, lambda_safe=lambda_safe, lo=lo, hi=hi)
        self.risk_model = RiskModel(self.builder, tau=risk_tau)
        M = self.builder.max_rows
        self._A = np.zeros((M, 2))
        self._b = np.zeros(M)
        self._kind = np.zeros(M, dtype=np.uint8)
        self.n_projected = 0
        self.n_calls = 0

    def project(self, env: Any, a_raw: np.ndarray) -> np.ndarray:
        """``a_safe`` for the env's current state (``a_raw`` itself when disabled)."""
        self.n_calls += 1
        if not self.enabled:
            return np.asarray(a_raw, dtype=np.float64).copy()
        m = self.builder.rows_into(env, self._A, self._b, self._kind)
        a_safe, rec = self.projector.project(a_raw, self._A[:m], self._b[:m], kinds=self._kind[:m])
        if not rec.was_safe:
            self.n_projected += 1
        return a_safe

    def risk(self, env: Any, a: np.ndarray) -> float:
        """P(collision or grounding at this step | s, a) at the env's current state (the
        risk model's per-step probability, :meth:`RiskModel.step_probability`)."""
        return float(self.risk_model.step_probability(env, np.asarray(a, dtype=np.float64))[0])


class SCCC:
    """``SACLearner`` (``cdhssrl.rl``) conditioned on the option one-hot, with its replay buffer.

    ``conditioned=False`` (ablation A2): a flat SAC policy without the option input.
    """

    def __init__(self, obs_dim: int, *, conditioned: bool = True, hidden: Sequence[int] = (256, 256),
                 lr: float = 3e-4, tau: float = 0.005, gamma: float = 0.99, init_alpha: float = 1.0,
                 buffer_size: int = 1_000_000, batch_size: int = 256, device: torch.device | str = "cpu",
                 seed: int = 0) -> None:
        self.conditioned = bool(conditioned)
        cd = N_OPTIONS if conditioned else 0
        self.learner = SACLearner(obs_dim, 2, hidden=hidden, lr=lr, tau=tau, init_alpha=init_alpha, cond_dim=cd,
                                  device=device, seed=seed)
        extras: dict[str, int] = {"a_raw": 2}
        if conditioned:
            extras |= {"cond": N_OPTIONS, "next_cond": N_OPTIONS}
        self.buffer = ReplayBuffer(int(buffer_size), obs_dim, 2, device=self.learner.device, seed=seed + 11,
                                   extras=extras, gamma=gamma)
        self.batch_size = int(batch_size)
        self._eye = np.eye(N_OPTIONS, dtype=np.float32)
        self._eye_t = torch.eye(N_OPTIONS, device=self.learner.device)

    def act(self, obs: np.ndarray, option: int, deterministic: bool = False) -> np.ndarray:
        cond = self._eye_t[option] if self.conditioned else None
        return self.learner.act(obs, deterministic, cond=cond).astype(np.float64)

    def store(self, obs: np.ndarray, a_safe: np.ndarray, a_raw: np.ndarray, r_low: float, next_obs: np.ndarray,
              terminated: bool, option: int, next_option: int, discount: float | None = None) -> None:
        """One decision's transition; ``discount`` is ``gamma**k`` for a command held k steps."""
        ex = {"a_raw": a_raw}
        if self.conditioned:
            ex |= {"cond": self._eye[option], "next_cond": self._eye[next_option]}
        self.buffer.add(obs, a_safe, r_low, next_obs, terminated, extras=ex,
                        discount=None if discount is None else np.float32(discount))

    def update(self, stats: bool = False) -> dict[str, torch.Tensor]:
        b = self.buffer.sample(self.batch_size)
        if self.conditioned:
            return self.learner.update(b, b.extras["cond"], b.extras["next_cond"], stats=stats)
        return self.learner.update(b, stats=stats)
