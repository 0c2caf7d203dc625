"""The value-based flat baselines over the discrete ``(v, omega)`` adapter (docs/baselines.md):

- ``ddqn`` (:class:`DDQN`): Double DQN with invalid-action masking (Yang et al., Ocean
  Engineering 2022, 112809; van Hasselt et al. 2016). The base of the others.
- ``rlca`` (:class:`RLCA`): dueling double DQN whose manoeuvres are masked by the give-way
  rule (the native safety builder's ``give_way`` rows: a vessel head-on or crossing from
  starboard forbids turning to port), with category-sampled exploration (Fan, Sun, Wang,
  Sensors 2022, 22(6):2099).
- ``apf_d3qnper`` (:class:`APFD3QNPER`): dueling double DQN, prioritized replay, an LSTM
  over the last ``history`` observations, potential-based shaping with an artificial
  potential field (attractive goal, repulsive lidar returns).
- ``apf_dqn`` (:class:`APFDQN`): DQN fused with the potential field's direction
  (``Q + beta cos(heading_a - angle(F))``) and a learned current predictor.
- ``mp_dql`` (:class:`MPDQL`): DQN over motion primitives held ``hold`` steps, SMDP
  targets ``R + gamma^k max Q``.

All act batched over the training members (one forward pass per vector step), mask with
``infos["action_mask"]`` (:class:`~cdhssrl.agents.flat.FlatAgent`) and store n-step
transitions through :class:`~cdhssrl.agents.collection.NStepWriter` with the mask of the
state each transition ends in (``next_mask``; all-allowed where the episode ended: a
terminated transition does not bootstrap, a truncated one bootstraps over every pair).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch

from ..rl import LSTMEncoder, PrioritizedReplayBuffer, ReplayBuffer
from ..rl.dqn import DQNLearner
from ..safety import KIND_CODES
from .collection import NStepWriter, StepBatch
from .discrete import masked_argmax, masked_uniform
from .flat import FlatAgent, OffPolicyConfig, updates_due
from .registry import register_agent

__all__ = ["APFD3QNPER", "APFD3QNPERConfig", "APFDQN", "APFDQNConfig", "DDQN", "DDQNConfig", "MPDQL",
           "MPDQLConfig", "PotentialField", "RLCA", "RLCAConfig", "apf_prior", "category_uniform",
           "give_way_mask", "shaping"]


# ---------------------------------------------------------------------- configs
@dataclasses.dataclass
class DDQNConfig(OffPolicyConfig):
    """OffPolicyConfig plus the DQN settings. ``eps_*``: epsilon-greedy exploration,
    ``eps_start`` until ``learning_starts``, then linear to ``eps_end`` over ``eps_steps``
    env steps (SB3's DQN: 1.0 -> 0.05); the target network follows the online one by
    Polyak ``tau`` every ``target_update_interval`` updates (``tau`` 1: a hard copy)."""

    action_adapter: str = "discrete"
    lr: float = 1e-4
    double: bool = True
    dueling: bool = False
    prioritized: bool = False
    per_alpha: float = 0.6
    per_beta: float = 0.4
    per_beta_steps: int = 100_000
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_steps: int = 100_000
    target_update_interval: int = 1
    max_grad_norm: float = 10.0

    def check(self) -> None:
        super().check()
        w = "agent"
        for k in ("eps_start", "eps_end", "per_alpha", "per_beta"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ValueError(f"{w}.{k}: expected a value in [0, 1], got {getattr(self, k)!r}")
        for k in ("eps_steps", "per_beta_steps", "target_update_interval"):
            if getattr(self, k) < 1:
                raise ValueError(f"{w}.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        if not self.max_grad_norm > 0:
            raise ValueError(f"{w}.max_grad_norm: expected a positive value, got {self.max_grad_norm!r}")


@dataclasses.dataclass
class RLCAConfig(DDQNConfig):
    """DDQNConfig with dueling on; ``mask_kinds``: the row kinds that mask a manoeuvre
    (the give-way rule; add e.g. ``obstacle`` for collision masking as in ``ddqn``)."""

    dueling: bool = True
    mask_kinds: tuple[str, ...] = ("give_way",)

    def check(self) -> None:
        super().check()
        bad = [k for k in self.mask_kinds if k not in KIND_CODES or k == "box"]
        if bad:
            raise ValueError(f"agent.mask_kinds: unknown row kind(s) {bad}; expected some of "
                             f"{[k for k in KIND_CODES if k != 'box']}")


@dataclasses.dataclass
class _APFFields:
    """The potential field's settings (Khatib 1986: conic attraction ``k_att d``,
    repulsion ``k_rep / 2 (1/r - 1/rho0)^2`` for lidar returns ``r < rho0``)."""

    apf_k_att: float = 1.0
    apf_k_rep: float = 0.05
    apf_rho0: float = 2.0
    apf_r_min: float = 0.2


def _check_apf(cfg: Any) -> None:
    for k in ("apf_k_att", "apf_k_rep", "apf_rho0", "apf_r_min"):
        if not getattr(cfg, k) > 0:
            raise ValueError(f"agent.{k}: expected a positive value, got {getattr(cfg, k)!r}")
    if cfg.apf_r_min >= cfg.apf_rho0:
        raise ValueError(f"agent.apf_r_min: {cfg.apf_r_min} must be below apf_rho0 {cfg.apf_rho0}")


@dataclasses.dataclass
class APFD3QNPERConfig(DDQNConfig, _APFFields):
    """Dueling double DQN with PER, an LSTM (``lstm_hidden``) over the last ``history``
    observations, and the potential-based shaping ``shaping_coef (gamma Phi(s') - Phi(s))``."""

    dueling: bool = True
    prioritized: bool = True
    history: int = 8
    lstm_hidden: int = 64
    shaping_coef: float = 1.0

    def check(self) -> None:
        super().check()
        _check_apf(self)
        for k in ("history", "lstm_hidden"):
            if getattr(self, k) < 1:
                raise ValueError(f"agent.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        if self.shaping_coef < 0:
            raise ValueError(f"agent.shaping_coef: expected a value >= 0, got {self.shaping_coef!r}")


@dataclasses.dataclass
class APFDQNConfig(DDQNConfig, _APFFields):
    """DQN (``double`` off: the target network's max, as the DQN of the paper) fused with
    the APF prior ``apf_beta cos(heading_a - angle(F))``; ``turn_angle``: the heading change
    of a full-turn pair over the look-ahead; the current predictor (an MLP, ``pred_lr``)
    regresses the next step's current (body frame) and its estimate, weighted by
    ``current_comp``, is subtracted from the field (steer against the drift)."""

    double: bool = False
    apf_beta: float = 0.5
    turn_angle: float = 0.7853981633974483
    current_comp: float = 1.0
    pred_lr: float = 1e-3
    pred_hidden: int = 64

    def check(self) -> None:
        super().check()
        _check_apf(self)
        for k in ("apf_beta", "current_comp"):
            if getattr(self, k) < 0:
                raise ValueError(f"agent.{k}: expected a value >= 0, got {getattr(self, k)!r}")
        for k in ("turn_angle", "pred_lr"):
            if not getattr(self, k) > 0:
                raise ValueError(f"agent.{k}: expected a positive value, got {getattr(self, k)!r}")
        if self.pred_hidden < 1:
            raise ValueError(f"agent.pred_hidden: expected an integer >= 1, got {self.pred_hidden!r}")


@dataclasses.dataclass
class MPDQLConfig(DDQNConfig):
    """DQN over the ``n_v x n_omega`` primitives (4 x 4 = 16), each held ``hold`` steps;
    ``n_step`` is unused (a decision's ``k`` steps are its multi-step return)."""

    n_v: int = 4
    n_omega: int = 4
    hold: int = 5

    def check(self) -> None:
        super().check()
        if self.hold < 1:
            raise ValueError(f"agent.hold: expected an integer >= 1, got {self.hold!r}")


# ---------------------------------------------------------------------- pieces
def give_way_mask(actions: Any, A: np.ndarray, b: np.ndarray, kind: np.ndarray, count: np.ndarray,
                  kinds: tuple[str, ...] = ("give_way",)) -> np.ndarray:
    """``(N, K)``: the pairs allowed by the rows of ``kinds`` only (the others ignored)."""
    codes = np.array([KIND_CODES[k] for k in kinds], dtype=np.uint8)
    used = np.arange(b.shape[1])[None, :] < np.asarray(count)[:, None]
    keep = used & np.isin(kind, codes)
    A2 = np.where(keep[:, :, None], A, 0.0)
    b2 = np.where(keep, b, 1.0)
    return actions.masks(A2, b2)


def category_uniform(mask: np.ndarray, omega: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """RLCA's category-sampled exploration: per row of ``mask (N, K)``, a category
    (starboard ``omega < 0``, straight ``omega = 0``, port ``omega > 0``) uniformly among
    those with an allowed pair, then an allowed pair of it uniformly."""
    cat = np.sign(np.asarray(omega)).astype(np.int64) + 1  # (K,) 0, 1, 2
    m = np.asarray(mask, dtype=bool)
    has = np.stack([(m & (cat == c)[None]).any(1) for c in range(3)], 1)  # (N, 3)
    c = np.where(has, rng.random(has.shape), -1.0).argmax(1)
    return masked_uniform(m & (cat[None, :] == c[:, None]), rng)


class PotentialField:
    """An artificial potential field from the observation (Khatib 1986): lidar returns
    ``r_i`` (beams over 360 degrees counter-clockwise from the tail, body frame) and the
    goal's distance ``d`` and bearing.

    ``U(s) = k_att d + k_rep / 2 sum_{r_i < rho0} (1/max(r_i, r_min) - 1/rho0)^2``,
    ``Phi(s) = -U(s)``, and the force ``F = -grad U`` in the body frame:
    ``k_att (cos b, sin b) - sum k_rep (1/r - 1/rho0) / r^2 (cos th_i, sin th_i)``.
    """

    def __init__(self, layout: Mapping[str, slice], lidar_range: float, goal_scale: float,
                 k_att: float, k_rep: float, rho0: float, r_min: float) -> None:
        self.lidar, self.goal = layout["lidar"], layout["goal"]
        n = self.lidar.stop - self.lidar.start
        ang = -math.pi + 2.0 * math.pi * np.arange(n) / n
        self.beam = np.stack([np.cos(ang), np.sin(ang)], 1)  # (n, 2)
        self.lidar_range, self.goal_scale = float(lidar_range), float(goal_scale)
        self.k_att, self.k_rep, self.rho0, self.r_min = float(k_att), float(k_rep), float(rho0), float(r_min)

    def _parts(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        o = np.asarray(obs, dtype=np.float64)
        r = np.maximum(o[:, self.lidar] * self.lidar_range, self.r_min)
        g = o[:, self.goal]
        d = g[:, 0] * self.goal_scale
        bearing = np.stack([g[:, 1], g[:, 2]], 1)
        bearing /= np.maximum(np.linalg.norm(bearing, axis=1, keepdims=True), 1e-9)
        return r, d, bearing

    def potential(self, obs: np.ndarray) -> np.ndarray:
        """``Phi(s) = -U(s)`` per row of ``obs (N, O)``."""
        r, d, _ = self._parts(obs)
        rep = np.where(r < self.rho0, (1.0 / r - 1.0 / self.rho0) ** 2, 0.0).sum(1)
        return -(self.k_att * d + 0.5 * self.k_rep * rep)

    def force(self, obs: np.ndarray) -> np.ndarray:
        """``F = -grad U`` ``(N, 2)`` in the body frame (x forward, y left)."""
        r, _, bearing = self._parts(obs)
        mag = np.where(r < self.rho0, self.k_rep * (1.0 / r - 1.0 / self.rho0) / r ** 2, 0.0)  # (N, n)
        return self.k_att * bearing - mag @ self.beam


def shaping(phi: np.ndarray, phi_next: np.ndarray, terminated: np.ndarray, gamma: float) -> np.ndarray:
    """Potential-based shaping ``F = gamma Phi(s') - Phi(s)`` (Ng, Harada, Russell, ICML 1999),
    ``Phi`` = 0 at a terminal state (the optimal policy is unchanged)."""
    return gamma * np.where(terminated, 0.0, phi_next) - phi


def apf_prior(force: np.ndarray, pairs: np.ndarray, turn_angle: float) -> np.ndarray:
    """``cos(heading_a - angle(F))`` ``(N, K)``: a pair's heading after the look-ahead is
    ``omega turn_angle`` (reversed for ``v < 0``); a standing pair (``v = 0``) gets 0."""
    head = pairs[:, 1].astype(np.float64) * turn_angle + np.where(pairs[:, 0] < 0, math.pi, 0.0)
    ang = np.arctan2(force[:, 1], force[:, 0])
    prior = np.cos(head[None, :] - ang[:, None])
    return np.where(np.abs(pairs[:, 0])[None, :] > 1e-9, prior, 0.0)


_STATS = ("loss", "q")


# ---------------------------------------------------------------------- DDQN (the base)
class DDQN(FlatAgent):
    """Double DQN over the discrete adapter with masking (module docstring).

    Hooks for the variants: :meth:`encode` (the per-step input features of observations),
    ``history`` (``self.W`` > 1: the network reads the last ``W`` encodings, through an
    LSTM), :meth:`shaped_reward`, :meth:`q_prior` (added to Q when acting), :meth:`explore`.
    """

    config_cls: ClassVar[type[OffPolicyConfig]] = DDQNConfig
    supported_actions: ClassVar[tuple[str, ...]] = ("discrete",)

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        hp = self.hp
        assert self.actions is not None
        self.K = self.actions.n
        probe = env_factory("val")
        p = probe.unwrapped._params
        self.lidar_range, self.goal_scale = float(p.lidar_range), float(p.goal_scale)
        probe.close()
        self.setup()
        self.W = int(getattr(hp, "history", 1))
        self.enc_dim = self.encoded_dim()
        self.in_dim = self.enc_dim * self.W
        encoder = (LSTMEncoder(self.enc_dim, int(hp.lstm_hidden), window=self.W,
                               generator=torch.Generator().manual_seed(self.seed + 3)) if self.W > 1 else None)
        self.learner = DQNLearner(self.in_dim, self.K, hidden=tuple(hp.hidden_sizes), dueling=hp.dueling,
                                  encoder=encoder, lr=hp.lr, double=hp.double, tau=hp.tau,
                                  target_update_interval=hp.target_update_interval,
                                  max_grad_norm=hp.max_grad_norm, device=device, seed=self.seed)
        kw = dict(device=self.learner.device, seed=self.seed + 11, extras={"next_mask": (self.K,)}, gamma=hp.gamma)
        if hp.prioritized:
            self.buffer: ReplayBuffer = PrioritizedReplayBuffer(int(hp.buffer_size), self.in_dim, (),
                                                                alpha=hp.per_alpha, beta=hp.per_beta,
                                                                beta_steps=hp.per_beta_steps, **kw)
        else:
            self.buffer = ReplayBuffer(int(hp.buffer_size), self.in_dim, (), **kw)
        self.nstep = NStepWriter(self.buffer, self.n, self.n_step_of(), float(hp.gamma))
        self._win: np.ndarray | None = None  # (N, W, E) the members' windows of encodings
        self._updates = 0
        self._stats = {k: math.nan for k in _STATS}

    # ------------------------------------------------------------------ hooks
    def setup(self) -> None:  # noqa: B027 - optional hook
        """Builds what :meth:`encode` needs (called before the network is built)."""

    def encoded_dim(self) -> int:
        return self.obs_dim

    def encode(self, obs: np.ndarray) -> np.ndarray:
        """``(N, O)`` observations -> ``(N, E)`` float32 network features (default: as is)."""
        return np.asarray(obs, dtype=np.float32)

    def n_step_of(self) -> int:
        return int(self.hp.n_step)

    def shaped_reward(self, step: StepBatch) -> np.ndarray:
        """The stored reward of the step (default ``reward_scale r``)."""
        return self.hp.reward_scale * step.reward

    def q_prior(self, obs: np.ndarray) -> np.ndarray | None:
        """An ``(N, K)`` term added to Q when choosing (None: none)."""
        return None

    def explore(self, mask: np.ndarray) -> np.ndarray:
        """Random allowed pairs for the exploring members (default uniform)."""
        return masked_uniform(mask, self.rng)

    # ------------------------------------------------------------------ acting
    @property
    def epsilon(self) -> float:
        hp = self.hp
        if self._steps < hp.learning_starts:
            return float(hp.eps_start)
        f = min(1.0, (self._steps - hp.learning_starts) / hp.eps_steps)
        return float(hp.eps_start + f * (hp.eps_end - hp.eps_start))

    def _window(self, prev: np.ndarray | None, enc: np.ndarray) -> np.ndarray:
        """The windows ``(N, W, E)`` after appending ``enc (N, E)`` (a fresh one: ``enc`` repeated)."""
        if prev is None:
            return np.repeat(enc[:, None, :], self.W, axis=1)
        return np.concatenate([prev[:, 1:], enc[:, None, :]], axis=1)

    def greedy(self, x: np.ndarray, mask: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The masked argmax of ``Q(x) (+ q_prior(obs))``."""
        q = self.learner.q_values(x).cpu().numpy()
        prior = self.q_prior(obs)
        if prior is not None:
            q = q + prior
        return masked_argmax(q, mask)

    def on_reset(self, obs: np.ndarray, infos: Mapping[str, Any]) -> None:
        self._win = self._window(None, self.encode(obs))
        self.nstep.clear()

    def act_batch(self, obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        mask = np.asarray(infos["action_mask"], dtype=bool)
        assert self._win is not None
        eps = self.epsilon
        a = self.greedy(self._win.reshape(self.n, -1), mask, obs) if eps < 1.0 else np.zeros(self.n, np.int64)
        explore = self.rng.random(self.n) < eps
        if explore.any():
            a = np.where(explore, self.explore(mask), a)
        return a.astype(np.int64)

    def _next_mask(self, step: StepBatch) -> np.ndarray:
        m = np.asarray(step.infos["action_mask"], dtype=bool).copy()
        m[step.done] = True  # the new episode's mask: use all-allowed (module docstring)
        return m.astype(np.float32)

    def observe(self, step: StepBatch) -> dict[str, float]:
        assert self._win is not None
        x = self._win.reshape(self.n, -1)
        nwin = self._window(self._win, self.encode(step.real_next))
        self.nstep.add(x, step.action.astype(np.float32), self.shaped_reward(step), nwin.reshape(self.n, -1),
                       step.terminated, step.done, None, {"next_mask": self._next_mask(step)})
        done = step.done
        if done.any():
            fresh = self._window(None, self.encode(step.next_obs[done]))
            nwin = nwin.copy()
            nwin[done] = fresh
        self._win = nwin
        self.learn_due()
        return self.stats()

    def learn_due(self) -> None:
        hp = self.hp
        if len(self.buffer) < hp.batch_size:
            return
        for _ in range(updates_due(self._steps, hp.learning_starts, hp.env_steps_per_update, self._updates)):
            self.update_once()

    def update_once(self) -> None:
        want = (self._updates + 1) % 50 == 0 or self._updates == 0
        b = self.buffer.sample(self.hp.batch_size)
        s = self.learner.update(b, stats=want)
        if isinstance(self.buffer, PrioritizedReplayBuffer):
            self.buffer.update_priorities(b.indices, s["td_error"])
        self._updates += 1
        if want:
            self._stats = {k: float(s[k]) for k in _STATS}

    def stats(self) -> dict[str, float]:
        return {**{f"dqn_{k}": v for k, v in self._stats.items()}, "dqn_updates": float(self._updates),
                "epsilon": self.epsilon}

    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        """``state``: the window of the last ``history`` encodings (None with ``history`` 1)."""
        o = self.check_obs(obs)[None]
        mask = self.mask_of(info)[None]
        prev = None if state is None else np.asarray(state, dtype=np.float32)[None]
        win = self._window(prev, self.encode(o))
        if not deterministic and self.rng.random() < self.epsilon:
            a = int(self.explore(mask)[0])
        else:
            a = int(self.greedy(win.reshape(1, -1), mask, o)[0])
        return self.to_command(a), (win[0] if self.W > 1 else None)

    # ------------------------------------------------------------------ state
    def method_state(self) -> dict[str, Any]:
        return {"learner": self.learner.state_dict(), "updates": self._updates}

    def load_method_state(self, state: Mapping[str, Any]) -> None:
        self.learner.load_state_dict(dict(state["learner"]))
        self._updates = int(state["updates"])
        self.nstep.clear()

    def generators(self) -> dict[str, np.random.Generator]:
        return {"replay": self.buffer.rng}


# ---------------------------------------------------------------------- RLCA
class RLCA(DDQN):
    """Dueling double DQN, manoeuvres masked by the give-way rule (``mask_kinds``),
    category-sampled exploration (module docstring)."""

    config_cls: ClassVar[type[OffPolicyConfig]] = RLCAConfig

    def action_masks(self, A: np.ndarray, b: np.ndarray, kind: np.ndarray, count: np.ndarray) -> np.ndarray:
        return give_way_mask(self.actions, A, b, kind, count, tuple(self.hp.mask_kinds))

    def explore(self, mask: np.ndarray) -> np.ndarray:
        assert self.actions is not None
        return category_uniform(mask, self.actions.pairs[:, 1], self.rng)


# ---------------------------------------------------------------------- APF-D3QNPER
class APFD3QNPER(DDQN):
    """Dueling double DQN, PER, an LSTM over the last ``history`` observations and the
    potential-based APF shaping (module docstring)."""

    config_cls: ClassVar[type[OffPolicyConfig]] = APFD3QNPERConfig

    def setup(self) -> None:
        hp = self.hp
        self.field = PotentialField(self.obs_layout, self.lidar_range, self.goal_scale, hp.apf_k_att,
                                    hp.apf_k_rep, hp.apf_rho0, hp.apf_r_min)

    def shaped_reward(self, step: StepBatch) -> np.ndarray:
        hp = self.hp
        f = shaping(self.field.potential(step.obs), self.field.potential(step.real_next), step.terminated,
                    float(hp.gamma))
        return hp.reward_scale * (step.reward + hp.shaping_coef * f)


# ---------------------------------------------------------------------- APF-DQN
class APFDQN(DDQN):
    """DQN fused with the APF direction and a current predictor (module docstring). The
    network reads the observation plus ``F`` (2) and the predicted current (2); acting
    adds ``apf_beta cos(heading_a - angle(F))`` to Q."""

    config_cls: ClassVar[type[OffPolicyConfig]] = APFDQNConfig

    def setup(self) -> None:
        hp = self.hp
        self.field = PotentialField(self.obs_layout, self.lidar_range, self.goal_scale, hp.apf_k_att,
                                    hp.apf_k_rep, hp.apf_rho0, hp.apf_r_min)
        self.cur = self.obs_layout["current"]
        gen = torch.Generator().manual_seed(self.seed + 29)
        from ..rl import mlp

        self.predictor = mlp(self.obs_dim, 2, (int(hp.pred_hidden),), generator=gen).to(self.device)
        self.pred_opt = torch.optim.Adam(self.predictor.parameters(), lr=hp.pred_lr)
        self._pred_loss = math.nan
        self._pred_updates = 0

    def encoded_dim(self) -> int:
        return self.obs_dim + 4

    @torch.no_grad()
    def predict_current(self, obs: np.ndarray) -> np.ndarray:
        """The predictor's estimate of the next step's current ``(N, 2)`` (body frame, the
        observation's scale)."""
        return self.predictor(torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)).cpu().numpy()

    def fused_force(self, obs: np.ndarray) -> np.ndarray:
        """The APF force with the predicted current's drift compensated, ``(N, 2)``."""
        return self.field.force(obs) - self.hp.current_comp * self.predict_current(obs)

    def encode(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        f = self.fused_force(o)
        f = f / np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1e-6)
        return np.concatenate([o, f.astype(np.float32), self.predict_current(o).astype(np.float32)], 1)

    def q_prior(self, obs: np.ndarray) -> np.ndarray:
        assert self.actions is not None
        return self.hp.apf_beta * apf_prior(self.fused_force(obs), self.actions.pairs, self.hp.turn_angle)

    def observe(self, step: StepBatch) -> dict[str, float]:
        # the current predictor: regress the current observed after the step (not on resets)
        x = torch.as_tensor(step.obs, device=self.device)
        y = torch.as_tensor(step.real_next[:, self.cur], device=self.device)
        loss = (self.predictor(x) - y).pow(2).sum(1).mean()
        self.pred_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.pred_opt.step()
        self._pred_loss = float(loss.detach())
        self._pred_updates += 1
        return {**super().observe(step), "current_pred_loss": self._pred_loss}

    def method_state(self) -> dict[str, Any]:
        return {**super().method_state(), "predictor": self.predictor.state_dict(),
                "pred_opt": self.pred_opt.state_dict(), "pred_updates": self._pred_updates}

    def load_method_state(self, state: Mapping[str, Any]) -> None:
        super().load_method_state(state)
        self.predictor.load_state_dict(state["predictor"])
        self.pred_opt.load_state_dict(state["pred_opt"])
        self._pred_updates = int(state["pred_updates"])


# ---------------------------------------------------------------------- MP-DQL
class MPDQL(DDQN):
    """DQN over motion primitives held ``hold`` steps, SMDP targets (module docstring).

    A member decides when its primitive has run ``hold`` steps (or its episode ended); the
    decision's transition is ``(s, p, sum_{i<k} gamma^i r_i, s_k, gamma^k)`` with ``k`` the
    steps it ran (fewer at an episode end), stored with that discount. A primitive is
    masked where its command violates a row at the decision state (the arc's first step).
    """

    config_cls: ClassVar[type[OffPolicyConfig]] = MPDQLConfig

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        n = self.n
        self._prim = np.zeros(n, dtype=np.int64)
        self._k = np.zeros(n, dtype=np.int64)  # steps the current primitive has run
        self._R = np.zeros(n)
        self._s0 = np.zeros((n, self.in_dim), dtype=np.float32)
        self._fresh = np.ones(n, dtype=bool)  # members that choose a primitive at their next step
        self._decisions = 0

    def n_step_of(self) -> int:
        return 1

    def on_reset(self, obs: np.ndarray, infos: Mapping[str, Any]) -> None:
        super().on_reset(obs, infos)
        self._k[:] = 0
        self._R[:] = 0.0
        self._fresh = np.ones(self.n, dtype=bool)

    def act_batch(self, obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        decide = self._fresh
        if decide.any():
            chosen = super().act_batch(obs, infos)
            self._prim = np.where(decide, chosen, self._prim)
            assert self._win is not None
            self._s0[decide] = self._win.reshape(self.n, -1)[decide]
            self._R[decide] = 0.0
            self._k[decide] = 0
            self._decisions += int(decide.sum())
            self._fresh = np.zeros(self.n, dtype=bool)
        return self._prim.copy()

    def observe(self, step: StepBatch) -> dict[str, float]:
        hp = self.hp
        assert self._win is not None
        self._R += np.power(hp.gamma, self._k) * hp.reward_scale * step.reward
        self._k += 1
        nwin = self._window(self._win, self.encode(step.real_next))
        ends = step.done | (self._k >= hp.hold)
        idx = np.flatnonzero(ends)
        if len(idx):
            self.buffer.add(self._s0[idx], self._prim[idx].astype(np.float32), self._R[idx],
                            nwin.reshape(self.n, -1)[idx], step.terminated[idx].astype(np.float32),
                            extras={"next_mask": self._next_mask(step)[idx]},
                            discount=np.power(hp.gamma, self._k[idx]).astype(np.float32))
        done = step.done
        if done.any():
            nwin = nwin.copy()
            nwin[done] = self._window(None, self.encode(step.next_obs[done]))
        self._win = nwin
        self._fresh = ends
        self.learn_due()
        return {**self.stats(), "decisions": float(self._decisions)}

    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        """``state``: ``(primitive, steps run)``; a new primitive every ``hold`` steps."""
        if state is not None and int(state[1]) < self.hp.hold:
            p, k = int(state[0]), int(state[1])
            self.check_obs(obs)
            return self.to_command(p), (p, k + 1)
        cmd, _ = super().predict(obs, info, None, deterministic)
        p = int(np.flatnonzero(np.all(np.isclose(self.actions.pairs, cmd), axis=1))[0])  # type: ignore[union-attr]
        return cmd, (p, 1)


register_agent("ddqn", DDQN, overwrite=True)
register_agent("rlca", RLCA, overwrite=True)
register_agent("apf_d3qnper", APFD3QNPER, overwrite=True)
register_agent("apf_dqn", APFDQN, overwrite=True)
register_agent("mp_dql", MPDQL, overwrite=True)
