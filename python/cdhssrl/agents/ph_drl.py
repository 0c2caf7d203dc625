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
- **Low level**: SAC conditioned on the subgoal's body-frame position (``cond``, 2 numbers,
  :func:`subgoal_cond`), rewarded by :meth:`PHDRL.low_reward`: ``reward_scale (r +
  subgoal_coef (d_before - d_after) + reach_bonus [reached or gone])`` (``d``: distance to
  the subgoal); n-step windows are cut where the subgoal changes.
- **Hindsight relabelling** (Andrychowicz et al. 2017, ``future`` strategy,
  :func:`relabel_segment`): when a subgoal's segment ends (reached, gone, ``subgoal_every``
  steps, or the episode's end), each of its transitions ``t`` is stored ``her_k`` more
  times with the goal replaced by the robot's position after a step ``t'`` drawn uniformly
  in ``{t, ..., end}`` of the same segment (from ``info["pose"]``; a fixed world point,
  put in the body frame of each state), the reward recomputed by the same
  :meth:`PHDRL.low_reward` and the n-step window cut at the segment's end and where the
  relabelled goal is reached. ``her_k = 0``: only the real transitions.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import numpy as np
import torch

from ..rl import ReplayBuffer, SACLearner, make_generator, mlp
from ..rl.her import goal_indices
from .collection import NStepWriter, StepBatch, field
from .flat import FlatAgent, OffPolicyConfig, updates_due
from .registry import register_agent

__all__ = ["PHDRL", "PHDRLConfig", "candidates", "relabel_segment", "select_subgoal", "subgoal_cond", "to_body"]

#: The low level's goal input is clipped to this many ``waypoint_scale`` per axis.
COND_CLIP = 2.0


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


def to_body(pose: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """World points ``xy (M, 2)`` in the body frames of poses ``(M, 3)`` (x, y, yaw:
    ``info["pose"]``): forward and left offsets in metres, the frame of the observation's
    waypoints."""
    pose = np.asarray(pose, dtype=np.float64)
    d = np.asarray(xy, dtype=np.float64) - pose[:, :2]
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], 1)


def subgoal_cond(pos: np.ndarray, scale: float) -> np.ndarray:
    """The low level's goal input of body-frame subgoal positions ``pos (M, 2)`` (metres):
    ``pos / scale`` clipped to ``+-COND_CLIP``, float32."""
    return np.clip(np.asarray(pos) / scale, -COND_CLIP, COND_CLIP).astype(np.float32)


def relabel_segment(obs: np.ndarray, actions: np.ndarray, env_rewards: np.ndarray, terminated: np.ndarray,
                    next_obs: np.ndarray, poses: np.ndarray, *, k: int, n_step: int, gamma: float,
                    reward_fn: Callable[..., tuple[np.ndarray, np.ndarray]], scale: float,
                    rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The ``k L`` hindsight transitions of one subgoal segment of ``L`` steps (``future``).

    Args:
        obs, next_obs: ``(L, O)`` the observations before and after each step.
        actions: ``(L, 2)`` the executed commands; ``env_rewards (L,)`` the environment's
            rewards; ``terminated (L,)`` its termination flags.
        poses: ``(L + 1, 3)`` world poses before step 0, after step 0, ..., after step L-1.
        k: relabels per step (>= 1); ``n_step``, ``gamma``: the low level's n-step return.
        reward_fn: ``(env_reward, cond, pos_after, alive) -> (reward, reached)``, the low
            level's own reward (:meth:`PHDRL.low_reward`).
        scale: ``waypoint_scale`` (:func:`subgoal_cond`).
        rng: the goal draws (:func:`cdhssrl.rl.her.goal_indices`).

    Transition ``t``'s copies have goals ``g' = poses[t' + 1, :2]`` (the position reached
    by step ``t' >= t`` of the segment, uniform). Each is an n-step transition from step
    ``t`` over steps ``t .. e``, ``e`` the first of ``t + n_step - 1``, the segment's last
    step and the step that reaches ``g'`` (``reward_fn``'s ``reached``): the discounted
    sum of ``reward_fn(env_rewards[u], cond_u, pos_after_u, True)`` with ``cond_u =
    subgoal_cond(to_body(poses[u], g'))`` and ``pos_after_u = to_body(poses[u + 1], g')``,
    ``next_obs[e]``, ``terminated[e]`` or ``g'`` reached at ``e`` (a reached goal ends the
    low level's option, as a reached subgoal does in :meth:`PHDRL.observe`),
    ``next_cond = subgoal_cond(to_body(poses[e + 1], g'))`` and the discount
    ``gamma^(e - t + 1)``. Returns these (``obs``, ``actions``, ``rewards``, ``next_obs``,
    ``terminated``, ``cond``, ``next_cond``, ``discount``) and ``goals (k L, 2)`` (world),
    ``source`` (``t``), ``goal_index`` (``t'``), ``last`` (``e``), rows ordered
    ``t = 0, 0, ..., 1, 1, ...``.
    """
    L = len(actions)
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape != (L + 1, 3):
        raise ValueError(f"poses: expected shape {(L + 1, 3)}, got {poses.shape}")
    src, gi = goal_indices(L, k, "future", rng)
    goals = poses[gi + 1, :2]
    M = len(src)
    ret = np.zeros(M)
    disc = np.ones(M)
    last = src.copy()
    open_ = np.ones(M, dtype=bool)
    hit = np.zeros(M, dtype=bool)
    cond0 = np.zeros((M, 2), dtype=np.float32)
    alive = np.ones(M, dtype=bool)
    for j in range(int(n_step)):
        u = src + j
        live = open_ & (u < L)
        if not live.any():
            break
        uu = np.minimum(u, L - 1)
        cond = subgoal_cond(to_body(poses[uu], goals), scale)
        r, reached = reward_fn(np.asarray(env_rewards, dtype=np.float64)[uu], cond,
                               to_body(poses[uu + 1], goals), alive)
        if j == 0:
            cond0 = cond
        ret = np.where(live, ret + disc * r, ret)
        disc = np.where(live, disc * gamma, disc)
        last = np.where(live, uu, last)
        hit = np.where(live, reached, hit)
        open_ = live & ~reached
    next_cond = subgoal_cond(to_body(poses[last + 1], goals), scale)
    # reaching the relabelled goal ends the low level's option: no bootstrap past it
    term = np.asarray(terminated, dtype=bool)[last] | hit
    return {"obs": np.asarray(obs)[src], "actions": np.asarray(actions)[src], "rewards": ret,
            "next_obs": np.asarray(next_obs)[last], "terminated": term.astype(np.float32),
            "cond": cond0, "next_cond": next_cond, "discount": disc.astype(np.float32), "goals": goals,
            "source": src, "goal_index": gi, "last": last}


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
    """OffPolicyConfig (the low-level SAC) plus the subgoal level and ``her_k``: the
    hindsight copies stored per low-level transition (goals reached later in the same
    subgoal segment, :func:`relabel_segment`; 0: no relabelling)."""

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
    her_k: int = 4

    def check(self) -> None:
        super().check()
        w = "agent"
        for k in ("subgoal_every", "hl_batch", "hl_buffer"):
            if getattr(self, k) < 1:
                raise ValueError(f"{w}.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        if isinstance(self.her_k, bool) or not isinstance(self.her_k, int) or self.her_k < 0:
            raise ValueError(f"{w}.her_k: expected an integer >= 0 (0: no hindsight relabelling), got {self.her_k!r}")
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
        self.her_rng = np.random.default_rng([self.seed, 47])
        self._pose = np.zeros((n, 3))  # each member's world pose now (info["pose"])
        self._seg: list[list[tuple[Any, ...]]] = [[] for _ in range(n)]  # the segments in progress
        self._her_added = 0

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

    def _poses(self, infos: Mapping[str, Any], what: str = "infos") -> np.ndarray:
        p = infos.get("pose")
        if p is None:
            raise ValueError(f"{what}: ph_drl's hindsight relabelling (agent.her_k > 0) needs info['pose'] "
                             "from the environment (NavigationEnv reports it)")
        return np.asarray(p, dtype=np.float64).reshape(self.n, 3)

    def low_reward(self, env_reward: np.ndarray, cond: np.ndarray, pos_after: np.ndarray,
                   alive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The low level's reward of steps toward subgoals, and whether each reached its subgoal.

        ``env_reward (M,)`` the environment's; ``cond (M, 2)`` the goal input before the step
        (:func:`subgoal_cond`, so ``d_before = |cond| waypoint_scale``); ``pos_after (M, 2)``
        the subgoal's body-frame position after it (metres, ``d_after = |pos_after|``);
        ``alive (M,)`` whether the subgoal still exists. Returns ``reward_scale (r +
        subgoal_coef (d_before - d_after) [alive] + reach_bonus [reached or gone])`` with
        ``reached = alive and d_after < reach_radius``. Real and relabelled transitions
        are both rewarded by it."""
        hp = self.hp
        d_before = np.linalg.norm(np.asarray(cond, dtype=np.float64) * self.wp_scale, axis=1)
        d_after = np.linalg.norm(np.asarray(pos_after, dtype=np.float64), axis=1)
        reached = alive & (d_after < hp.reach_radius)
        bonus = hp.subgoal_coef * np.where(alive, d_before - d_after, 0.0) + hp.reach_bonus * (reached | ~alive)
        return hp.reward_scale * (np.asarray(env_reward, dtype=np.float64) + bonus), reached

    def on_reset(self, obs: np.ndarray, infos: Mapping[str, Any]) -> None:
        if self.hp.her_k > 0:
            self._pose = self._poses(infos)
        self._seg = [[] for _ in range(self.n)]
        wp, pv = self._wp(infos)
        self._choose(np.arange(self.n), obs, wp, pv, self.hp.hl_epsilon)

    def act_batch(self, obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        wp, pv = self._wp(infos)
        pos, _ = self._subgoal(obs, self._slot, self._off, self._wp0, self._pv0, wp, pv)
        self._cond = subgoal_cond(pos, self.wp_scale)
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
        r_low, reached = self.low_reward(step.reward, self._cond, pos, alive)
        gone = ~alive
        next_cond = np.where(alive[:, None], subgoal_cond(pos, self.wp_scale), self._cond).astype(np.float32)
        self._k += 1
        ends = done | reached | gone | (self._k >= hp.subgoal_every)
        # a subgoal reached or gone ends the low level's option: its value does not bootstrap
        # past it (Levy et al., "Learning Multi-Level Hierarchies with Hindsight", ICLR 2019,
        # arXiv:1712.00948: discount 0 at an achieved goal). Bootstrapping there with the
        # finished subgoal let Q grow toward reward_scale (1 + r) / (1 - gamma) (hovering
        # within reach_radius earns reach_bonus at every step): 1,500 at 600k steps.
        low_term = step.terminated | reached | gone
        self.nstep.add(step.obs, step.a_exec, r_low, step.real_next, low_term, done | ends,
                       {"cond": self._cond}, {"next_cond": next_cond})
        if hp.her_k > 0:
            self._hindsight(step, done, ends)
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
                "subgoals_reached": float(self._reached), "her_transitions": float(self._her_added)}

    def _hindsight(self, step: StepBatch, done: np.ndarray, ends: np.ndarray) -> None:
        """Records the step in its member's segment; relabels and stores the segments that end."""
        after = self._poses(step.infos)
        if done.any():
            fin = self._poses(step.infos.get("final_info", {}), "infos['final_info']")
            after = np.where(done[:, None], fin, after)  # the main infos hold the new episode's start
        for i in range(self.n):
            self._seg[i].append((step.obs[i], step.a_exec[i], float(step.reward[i]), bool(step.terminated[i]),
                                 step.real_next[i], self._pose[i], after[i]))
        parts = []
        for i in np.flatnonzero(ends):
            o, a, r, d, no, p0, p1 = zip(*self._seg[i])
            self._seg[i] = []
            poses = np.concatenate([np.asarray(p0[:1]), np.asarray(p1)])
            parts.append(relabel_segment(np.stack(o), np.stack(a), np.asarray(r), np.asarray(d), np.stack(no),
                                         poses, k=int(self.hp.her_k), n_step=int(self.hp.n_step),
                                         gamma=float(self.hp.gamma), reward_fn=self.low_reward,
                                         scale=self.wp_scale, rng=self.her_rng))
        self._pose = self._poses(step.infos)
        if parts:
            rel = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
            self.buffer.add(rel["obs"], rel["actions"], rel["rewards"], rel["next_obs"], rel["terminated"],
                            extras={"cond": rel["cond"], "next_cond": rel["next_cond"]}, discount=rel["discount"])
            self._her_added += len(rel["rewards"])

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
        cond = torch.as_tensor(subgoal_cond(pos, self.wp_scale), device=self.sac.device)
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
        self._seg = [[] for _ in range(self.n)]

    def generators(self) -> dict[str, np.random.Generator]:
        return {"replay": self.buffer.rng, "hl_replay": self.hl_buffer.rng, "hl": self.hl_rng, "her": self.her_rng}


register_agent("ph_drl", PHDRL, overwrite=True)
