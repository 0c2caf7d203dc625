"""pH-DRL: a high level picks a subgoal every K steps by predicted value, a
goal-conditioned SAC below it (``ph_drl``).

Reading (DESIGN.md; the paper was not found; docs/baselines.md):

- **Candidates** (:func:`candidates`): points along and around the plan, from the
  observation alone: each of the next ``n_waypoints`` plan waypoints of the observation
  (body frame) shifted by each of ``candidate_offsets`` metres perpendicular to the plan
  segment that ends there. A candidate is identified by (waypoint slot, offset), so it can
  be followed across steps: when ``info["waypoint_index"]`` advances by ``d`` the slot
  moves down by ``d``; a subgoal whose waypoint has been passed, or a replan
  (``plan_version``), ends it.
- **High level**: ``Q_H(s, g)`` (an MLP over the observation and the candidate's body-frame
  position / ``waypoint_scale``); every ``subgoal_every`` steps, or when the subgoal is
  reached (within ``reach_radius``) or gone, it picks the argmax-value candidate
  (epsilon-greedy in training). ``Q_H`` learns from the SMDP transitions of the decisions:
  ``y = R + gamma^k max_c' Q_H'(s', c')`` with ``R`` the discounted environment reward over
  the ``k`` steps, the target network polyak-averaged.
- **Low level**: SAC conditioned on the subgoal's body-frame position (``cond``, 2 numbers),
  rewarded ``reward_scale (r + subgoal_coef (d_before - d_after) + reach_bonus [reached])``
  (``d``: distance to the subgoal); n-step windows are cut where the subgoal changes.
  Without hindsight relabelling: HER is not in the RL core yet (docs/baselines.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch

from ..rl import ReplayBuffer, SACLearner, make_generator, mlp
from .collection import NStepWriter, StepBatch, field
from .flat import FlatAgent, OffPolicyConfig, updates_due
from .registry import register_agent

__all__ = ["PHDRL", "PHDRLConfig", "candidates", "select_subgoal"]


def candidates(obs: np.ndarray, wp_slice: slice, scale: float, offsets: np.ndarray, n_slots: int) -> np.ndarray:
    """``(N, n_slots * len(offsets), 2)`` candidate positions (metres, body frame) of
    observations ``obs (N, O)``: slot-major, ``[j * len(offsets) + o]``."""
    N = obs.shape[0]
    wps = obs[:, wp_slice].reshape(N, -1, 5)[:, :n_slots, :2].astype(np.float64) * scale  # (N, W, 2)
    prev = np.concatenate([np.zeros((N, 1, 2)), wps[:, :-1]], 1)
    d = wps - prev
    norm = np.linalg.norm(d, axis=2, keepdims=True)
    perp = np.where(norm > 1e-9, np.stack([-d[..., 1], d[..., 0]], -1) / np.maximum(norm, 1e-9), 0.0)
    c = wps[:, :, None, :] + offsets[None, None, :, None] * perp[:, :, None, :]  # (N, W, O, 2)
    return c.reshape(N, -1, 2)


def select_subgoal(values: np.ndarray, epsilon: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """The chosen candidate per row of ``values (N, C)``: the argmax, or with probability
    ``epsilon`` a uniform one (``rng`` needed then)."""
    pick = np.argmax(values, axis=1)
    if epsilon > 0:
        assert rng is not None
        explore = rng.random(len(pick)) < epsilon
        pick = np.where(explore, rng.integers(0, values.shape[1], len(pick)), pick)
    return pick


@dataclasses.dataclass
class PHDRLConfig(OffPolicyConfig):
    """OffPolicyConfig (the low-level SAC) plus the subgoal level."""

    subgoal_every: int = 20
    candidate_offsets: tuple[float, ...] = (-1.5, 0.0, 1.5)
    candidate_slots: int | None = None
    subgoal_coef: float = 1.0
    reach_radius: float = 1.0
    reach_bonus: float = 1.0
    hl_lr: float = 3e-4
    hl_batch: int = 64
    hl_buffer: int = 100_000
    hl_hidden_sizes: tuple[int, ...] = (128, 128)
    hl_epsilon: float = 0.1
    hl_tau: float = 0.01

    def check(self) -> None:
        super().check()
        w = "agent"
        for k in ("subgoal_every", "hl_batch", "hl_buffer"):
            if getattr(self, k) < 1:
                raise ValueError(f"{w}.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        if self.candidate_slots is not None and self.candidate_slots < 1:
            raise ValueError(f"{w}.candidate_slots: expected null or an integer >= 1, got {self.candidate_slots!r}")
        if not self.candidate_offsets:
            raise ValueError(f"{w}.candidate_offsets: expected a non-empty list of metres")
        for k in ("subgoal_coef", "reach_bonus"):
            if getattr(self, k) < 0:
                raise ValueError(f"{w}.{k}: expected a value >= 0, got {getattr(self, k)!r}")
        for k in ("reach_radius", "hl_lr"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{w}.{k}: expected a positive value, got {getattr(self, k)!r}")
        for k in ("hl_epsilon", "hl_tau"):
            if not 0 <= getattr(self, k) <= 1:
                raise ValueError(f"{w}.{k}: expected a value in [0, 1], got {getattr(self, k)!r}")
        if not self.hl_hidden_sizes or any(h < 1 for h in self.hl_hidden_sizes):
            raise ValueError(f"{w}.hl_hidden_sizes: expected a non-empty list of positive integers")


_STATS = ("critic_loss", "actor_loss", "alpha", "q", "entropy")


class PHDRL(FlatAgent):
    """Subgoal level over a goal-conditioned SAC (module docstring)."""

    config_cls: ClassVar[type[OffPolicyConfig]] = PHDRLConfig
    supported_actions: ClassVar[tuple[str, ...]] = ("box",)

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        hp = self.hp
        probe = env_factory("val")
        self.wp_scale = float(probe.unwrapped._params.waypoint_scale)
        probe.close()
        self.wp_slice = self.obs_layout["waypoints"]
        n_wp = (self.wp_slice.stop - self.wp_slice.start) // 5
        self.n_slots = min(int(hp.candidate_slots or n_wp), n_wp)
        self.offsets = np.asarray(hp.candidate_offsets, dtype=np.float64)
        self.n_cand = self.n_slots * len(self.offsets)
        hidden = tuple(hp.hidden_sizes)
        self.sac = SACLearner(self.obs_dim, 2, hidden=hidden, lr=hp.lr, tau=hp.tau, init_alpha=hp.init_alpha,
                              cond_dim=2, device=device, seed=self.seed)
        self.buffer = ReplayBuffer(int(hp.buffer_size), self.obs_dim, 2, device=self.sac.device, seed=self.seed + 11,
                                   extras={"cond": 2, "next_cond": 2}, gamma=hp.gamma)
        self.nstep = NStepWriter(self.buffer, self.n, int(hp.n_step), float(hp.gamma))
        gen = make_generator(self.seed + 41)
        hh = tuple(hp.hl_hidden_sizes)
        self.q_high = mlp(self.obs_dim + 2, 1, hh, generator=gen).to(device)
        self.q_high_target = mlp(self.obs_dim + 2, 1, hh, generator=gen).to(device)
        self.q_high_target.load_state_dict(self.q_high.state_dict())
        self.q_high_target.requires_grad_(False)
        self.hl_opt = torch.optim.Adam(self.q_high.parameters(), lr=hp.hl_lr)
        self.hl_buffer = ReplayBuffer(int(hp.hl_buffer), self.obs_dim, 2, device=device, seed=self.seed + 13,
                                      extras={"next_cands": (self.n_cand, 2)}, gamma=hp.gamma)
        self.hl_rng = np.random.default_rng([self.seed, 43])
        n = self.n
        self._slot = np.zeros(n, dtype=np.int64)  # the subgoal's waypoint slot at its selection
        self._off = np.zeros(n, dtype=np.int64)
        self._wp0 = np.zeros(n, dtype=np.int64)  # waypoint_index and plan_version at the selection
        self._pv0 = np.zeros(n, dtype=np.int64)
        self._k = np.zeros(n, dtype=np.int64)
        self._R = np.zeros(n)
        self._s0 = np.zeros((n, self.obs_dim), dtype=np.float32)
        self._g0 = np.zeros((n, 2), dtype=np.float32)
        self._cond = np.zeros((n, 2), dtype=np.float32)
        self._updates = 0
        self._hl_updates = 0
        self._sac_stats = {k: math.nan for k in _STATS}
        self._hl_loss = math.nan
        self._reached = 0

    # ------------------------------------------------------------------ the subgoal level
    def candidates(self, obs: np.ndarray) -> np.ndarray:
        """``(N, C, 2)`` candidate positions in metres (body frame)."""
        return candidates(np.asarray(obs), self.wp_slice, self.wp_scale, self.offsets, self.n_slots)

    @torch.no_grad()
    def candidate_values(self, obs: np.ndarray, cands: np.ndarray, target: bool = False) -> np.ndarray:
        """``Q_H(s, c)`` ``(N, C)`` for observations ``(N, O)`` and candidates ``(N, C, 2)`` (metres)."""
        net = self.q_high_target if target else self.q_high
        x = self._q_input(torch.as_tensor(obs, dtype=torch.float32, device=self.device),
                          torch.as_tensor(cands / self.wp_scale, dtype=torch.float32, device=self.device))
        return net(x).squeeze(-1).cpu().numpy()

    @staticmethod
    def _q_input(obs: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        N, C, _ = goals.shape
        return torch.cat([obs[:, None, :].expand(N, C, obs.shape[1]), goals], -1)

    def _choose(self, idx: np.ndarray, obs: np.ndarray, wp: np.ndarray, pv: np.ndarray, epsilon: float) -> None:
        if len(idx) == 0:
            return
        c = self.candidates(obs[idx])
        pick = select_subgoal(self.candidate_values(obs[idx], c), epsilon, self.hl_rng)
        self._slot[idx] = pick // len(self.offsets)
        self._off[idx] = pick % len(self.offsets)
        self._wp0[idx], self._pv0[idx] = wp[idx], pv[idx]
        self._k[idx] = 0
        self._R[idx] = 0.0
        self._s0[idx] = obs[idx]
        self._g0[idx] = (c[np.arange(len(idx)), pick] / self.wp_scale).astype(np.float32)

    def _subgoal(self, obs: np.ndarray, slot: np.ndarray, off: np.ndarray, wp0: np.ndarray, pv0: np.ndarray,
                 wp: np.ndarray, pv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The subgoals' body-frame positions (metres) at ``obs`` and whether each still exists."""
        eff = slot - (wp - wp0)
        alive = (eff >= 0) & (pv == pv0)
        c = self.candidates(obs)
        j = np.clip(eff, 0, self.n_slots - 1) * len(self.offsets) + off
        return c[np.arange(len(obs)), j], alive

    # ------------------------------------------------------------------ training
    def _wp(self, infos: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        return (field(infos, "waypoint_index", self.n).astype(np.int64),
                field(infos, "plan_version", self.n).astype(np.int64))

    def on_reset(self, obs: np.ndarray, infos: Mapping[str, Any]) -> None:
        wp, pv = self._wp(infos)
        self._choose(np.arange(self.n), obs, wp, pv, self.hp.hl_epsilon)

    def act_batch(self, obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        wp, pv = self._wp(infos)
        pos, _ = self._subgoal(obs, self._slot, self._off, self._wp0, self._pv0, wp, pv)
        self._cond = np.clip(pos / self.wp_scale, -2.0, 2.0).astype(np.float32)
        if self._steps < self.hp.learning_starts:
            return self.rng.uniform(-1.0, 1.0, (self.n, 2)).astype(np.float32)
        return self.sac.act(obs, cond=torch.as_tensor(self._cond, device=self.sac.device)).astype(np.float32)

    def observe(self, step: StepBatch) -> dict[str, float]:
        hp, n = self.hp, self.n
        done = step.done
        infos = step.infos
        finals = infos.get("final_info", {})
        wp_new, pv_new = self._wp(infos)
        wp_end = np.where(done, field(finals, "waypoint_index", n), wp_new).astype(np.int64)
        pv_end = np.where(done, field(finals, "plan_version", n), pv_new).astype(np.int64)
        pos, alive = self._subgoal(step.real_next, self._slot, self._off, self._wp0, self._pv0, wp_end, pv_end)
        d_before = np.linalg.norm(self._cond * self.wp_scale, axis=1)
        d_after = np.linalg.norm(pos, axis=1)
        reached = alive & (d_after < hp.reach_radius)
        gone = ~alive
        next_cond = np.where(alive[:, None], np.clip(pos / self.wp_scale, -2.0, 2.0), self._cond).astype(np.float32)
        bonus = hp.subgoal_coef * np.where(alive, d_before - d_after, 0.0) + hp.reach_bonus * (reached | gone)
        self._k += 1
        ends = done | reached | gone | (self._k >= hp.subgoal_every)
        r_low = hp.reward_scale * (step.reward + bonus)
        self.nstep.add(step.obs, step.a_exec, r_low, step.real_next, step.terminated, done | ends,
                       {"cond": self._cond}, {"next_cond": next_cond})
        # the decision's SMDP return (environment reward only)
        self._R += np.power(hp.gamma, self._k - 1) * step.reward
        idx = np.flatnonzero(ends)
        if len(idx):
            self._reached += int(reached.sum())
            nc = self.candidates(step.real_next[idx]) / self.wp_scale
            self.hl_buffer.add(self._s0[idx], self._g0[idx], self._R[idx], step.real_next[idx],
                               step.terminated[idx].astype(np.float32), extras={"next_cands": nc},
                               discount=np.power(hp.gamma, self._k[idx]).astype(np.float32))
            for _ in range(len(idx)):
                self._update_high()
            self._choose(idx, step.next_obs, wp_new, pv_new, hp.hl_epsilon)
        if len(self.buffer) >= hp.batch_size:
            for _ in range(updates_due(self._steps, hp.learning_starts, hp.env_steps_per_update, self._updates)):
                want = (self._updates + 1) % 50 == 0
                b = self.buffer.sample(hp.batch_size)
                s = self.sac.update(b, b.extras["cond"], b.extras["next_cond"], stats=want)
                self._updates += 1
                if want:
                    self._sac_stats = {k: float(s[k]) for k in _STATS}
        return {**{f"sac_{k}": v for k, v in self._sac_stats.items()}, "sac_updates": float(self._updates),
                "hl_loss": self._hl_loss, "hl_updates": float(self._hl_updates),
                "subgoals_reached": float(self._reached)}

    def _update_high(self) -> None:
        hp = self.hp
        if len(self.hl_buffer) < hp.hl_batch:
            return
        b = self.hl_buffer.sample(hp.hl_batch)
        with torch.no_grad():
            qn = self.q_high_target(self._q_input(b.next_obs, b.extras["next_cands"])).squeeze(-1).amax(1)
            y = b.rewards + b.discounts * (1.0 - b.terminated) * qn
        q = self.q_high(torch.cat([b.obs, b.actions], -1)).squeeze(-1)
        loss = (q - y).pow(2).mean()
        self.hl_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.hl_opt.step()
        with torch.no_grad():
            for p, pt in zip(self.q_high.parameters(), self.q_high_target.parameters()):
                pt.lerp_(p, hp.hl_tau)
        self._hl_updates += 1
        self._hl_loss = float(loss.detach())

    # ------------------------------------------------------------------ acting
    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        """``state``: the subgoal in force ``(slot, offset, waypoint_index, plan_version, k)``."""
        o = self.check_obs(obs)[None]
        info = info or {}
        wp = np.array([int(info.get("waypoint_index", 0))])
        pv = np.array([int(info.get("plan_version", 0))])
        eps = 0.0 if deterministic else self.hp.hl_epsilon

        def choose() -> tuple[int, int, int, int, int]:
            c = self.candidates(o)
            j = int(select_subgoal(self.candidate_values(o, c), eps, self.hl_rng)[0])
            return j // len(self.offsets), j % len(self.offsets), int(wp[0]), int(pv[0]), 0

        st = choose() if state is None else tuple(state)
        slot, off, wp0, pv0, k = st
        pos, alive = self._subgoal(o, np.array([slot]), np.array([off]), np.array([wp0]), np.array([pv0]), wp, pv)
        if state is not None and (not alive[0] or k >= self.hp.subgoal_every
                                  or np.linalg.norm(pos[0]) < self.hp.reach_radius):
            slot, off, wp0, pv0, k = choose()
            pos, _ = self._subgoal(o, np.array([slot]), np.array([off]), np.array([wp0]), np.array([pv0]), wp, pv)
        cond = torch.as_tensor(np.clip(pos / self.wp_scale, -2.0, 2.0), dtype=torch.float32, device=self.sac.device)
        a = self.sac.act(o[0], deterministic=deterministic, cond=cond[0]).astype(np.float32)
        return a, (slot, off, wp0, pv0, k + 1)

    # ------------------------------------------------------------------ state
    def method_state(self) -> dict[str, Any]:
        return {"sac": self.sac.state_dict(), "q_high": self.q_high.state_dict(),
                "q_high_target": self.q_high_target.state_dict(), "hl_opt": self.hl_opt.state_dict(),
                "updates": self._updates, "hl_updates": self._hl_updates}

    def load_method_state(self, state: Mapping[str, Any]) -> None:
        self.sac.load_state_dict(dict(state["sac"]))
        self.q_high.load_state_dict(state["q_high"])
        self.q_high_target.load_state_dict(state["q_high_target"])
        self.hl_opt.load_state_dict(state["hl_opt"])
        self._updates = int(state["updates"])
        self._hl_updates = int(state["hl_updates"])
        self.nstep.clear()

    def generators(self) -> dict[str, np.random.Generator]:
        return {"replay": self.buffer.rng, "hl_replay": self.hl_buffer.rng, "hl": self.hl_rng}


register_agent("ph_drl", PHDRL, overwrite=True)
