"""CD-HSSRL (paper Algorithm 1) on the agent API, vectorised, and its ablations.

Collection: ``num_envs`` environments step in one native call
(:func:`cdhssrl.envs.make_vec`), wrapped by :class:`~cdhssrl.safety.SafetyProjectionVec`
(rows and projection of all members in one call each; the executed commands, the rows
nearest to binding and the raw command's per-step risk come back in ``infos``). Per
vector step:

1. options: each member keeps its option ``o`` or (at a termination, :mod:`.options`)
   ``pi_H`` picks one (sampled; the evaluation policy takes the argmax); during the first
   ``warmup_steps`` env steps the options come from the rule-based switch
   (``info["rule_mode"]``: the mode the ground here and ahead suits) while ``pi_L`` learns every mode (a documented departure from
   Algorithm 1; ``warmup_steps=0`` is the joint-from-the-start version);
   With ``warmup_clone``, at the end of the warm-up ``pi_H`` is fitted to the rule's
   choices on the visited states (cross-entropy) and its value function to the warm-up's
   option returns, so PPO starts from the rule instead of from a uniform policy;
2. ``a_raw ~ pi_L(.|s, o)`` for all members in one forward pass (uniform during the first
   ``learning_starts`` env steps);
3. execute ``{"mode": o, "command": Proj(a_raw)}``; the low-level reward is
   ``r_L = reward_scale (r - risk_coef P(s, a_raw) - cross_track_coef |e_ct(s')|)`` (Eq. 19;
   the plan-keeping term ``e_ct``, the observation's clipped cross-track error, is an
   extension, off by default);
4. ``n_step``-step transitions per member (discount ``gamma^k``) go to one replay buffer,
   with the executed action ``a_safe`` (what the critic learns from), the option
   one-hots and the ``rows_kept`` rows nearest to binding at ``s``;
5. SAC updates, one per ``env_steps_per_update`` env steps once ``learning_starts`` env
   steps are done; with ``project_actor`` the actor is scored on the projected action,
   ``Q(s, o, Proj_s(pi(s, o))) - correction_coef |pi - Proj_s(pi)|^2``, through the exact
   differentiable projection (:func:`cdhssrl.safety.project_torch`) of the stored rows, so
   a raw command that the projection cancels earns nothing (without it the actor
   maximises ``Q`` at actions that never ran and pushes into constraints: deadlocks);
6. option transitions of all members feed PPO (``pi_H``, with the switching regulariser
   L_sw) whenever ``hssp_batch`` are stored.

Ablations are flags on this one code path (:data:`ABLATIONS`), each registered as its own
method: ``a1_no_planner`` (greedy local planner), ``a2_flat`` (no HSSP: one SAC policy,
the environment's rule-based mode switch), ``a3_no_projection``, ``a4_no_risk``,
``a5_no_switch_reg``. See docs/agents.md.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
import zlib
from collections import deque
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch

from ..rl import ReplayBuffer, SACLearner, make_generator
from .collection import NStepWriter, make_train_vec, real_next_obs
from .base import Agent, AgentConfig, EpisodeTracker, capture_rng, in_range, positive, restore_rng, to_device
from .hssp import HSSP, OptionTransition
from .options import N_OPTIONS, OPTION_NAMES, TRANSITION, OptionTracker, check_threshold, exclude_option
from .registry import register_agent

__all__ = ["ABLATIONS", "CDHSSRL", "CDHSSRLConfig", "FEEDBACK_DIM", "METHOD_CLASSES", "feedback_of"]

log = logging.getLogger(__name__)


@dataclasses.dataclass
class CDHSSRLConfig(AgentConfig):
    """Hyperparameters of CD-HSSRL and its ablations (docs/agents.md has the reasons)."""

    # collection
    num_envs: int = 16
    env_threads: int = 1
    train_max_steps: int | None = 1500
    random_start: float = 0.5
    random_start_yaw: float = 0.0  # rad: a random start's heading spread (NavigationEnv)
    # horizon and returns
    gamma: float = 0.995
    n_step: int = 3
    reward_scale: float = 1.0
    # SCCC (SAC)
    lr: float = 3e-4
    batch_size: int = 256
    hidden_sizes: tuple[int, ...] = (256, 256)
    buffer_size: int = 1_000_000
    learning_starts: int = 5000
    env_steps_per_update: int = 8
    tau: float = 0.005
    init_alpha: float = 0.1
    # safety
    risk_coef: float = 1.0
    risk_tau: float = 0.5
    # plan-keeping term (extension): minus cross_track_coef per step times the observation's
    # |cross-track error| / cross_track_scale (clipped to 1: 2 m by default) at s'
    cross_track_coef: float = 0.0
    lambda_safe: float = 1.0
    project_actor: bool = True
    correction_coef: float = 1.0
    # the projection's feedback (extension): pi_L's input (actor, critic and replay) is the
    # observation followed by the previous step's raw and executed commands (zeros at an
    # episode's first step), so a policy can tell that the projection is cancelling its
    # command (a bank or shore it is pinned against). Needs the projection; ignored in A3
    feedback_obs: bool = False
    rows_kept: int = 8
    # deadlock rule (extension): no progress along the plan for deadlock_steps steps in the
    # mode asked for (progress_time < deadlock_progress nominal s per step: 10 % of the
    # nominal pace at 20 Hz) ends the option; the next excludes the stalled one, runs at
    # least deadlock_hold steps, and acts stochastically for deadlock_explore steps
    deadlock_steps: int | None = 40
    deadlock_progress: float = 0.005
    deadlock_hold: int = 100
    deadlock_explore: int = 40
    # (extension) a randomised back-up after a deadlock: one random command, v uniform in
    # [-1, 0] (reverse) and omega uniform in [-1, 1], held for deadlock_explore steps instead
    # of the policy's samples (which stay near the command that deadlocked); in training it
    # shows the critic what backing off a bank does, in predict it is drawn from the
    # episode's seeded generator
    deadlock_random: bool = False
    # HSSP (PPO on options)
    termination_threshold: float = 0.5
    max_option_steps: int | None = None
    lambda_sw: float = 0.05
    warmup_steps: int = 0
    warmup_clone: bool = True
    hssp_batch: int = 128
    hssp_epochs: int = 10
    hssp_minibatch: int = 64
    hssp_lr: float = 3e-4
    hssp_clip: float = 0.2
    hssp_ent_coef: float = 0.01
    hssp_vf_coef: float = 0.5
    hssp_max_grad_norm: float = 0.5
    hssp_hidden_sizes: tuple[int, ...] | None = None
    collapse_fraction: float = 0.95
    usage_window: int = 500
    # runtime
    torch_threads: int = 1

    def check(self) -> None:
        w = "agent"
        for k in ("num_envs", "env_threads", "n_step", "batch_size", "buffer_size", "env_steps_per_update",
                  "hssp_batch", "hssp_epochs", "hssp_minibatch", "usage_window", "torch_threads"):
            if getattr(self, k) < 1:
                raise ValueError(f"{w}.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        for k in ("learning_starts", "warmup_steps", "rows_kept", "deadlock_hold", "deadlock_explore"):
            if getattr(self, k) < 0:
                raise ValueError(f"{w}.{k}: expected an integer >= 0, got {getattr(self, k)!r}")
        for k in ("train_max_steps", "max_option_steps", "deadlock_steps"):
            v = getattr(self, k)
            if v is not None and v < 1:
                raise ValueError(f"{w}.{k}: expected null or an integer >= 1, got {v!r}")
        positive(w, lr=self.lr, tau=self.tau, init_alpha=self.init_alpha, risk_tau=self.risk_tau,
                 lambda_safe=self.lambda_safe, hssp_lr=self.hssp_lr, hssp_clip=self.hssp_clip,
                 hssp_max_grad_norm=self.hssp_max_grad_norm, reward_scale=self.reward_scale)
        for k in ("risk_coef", "cross_track_coef", "correction_coef", "lambda_sw", "hssp_ent_coef", "hssp_vf_coef",
                  "deadlock_progress"):
            if getattr(self, k) < 0:
                raise ValueError(f"{w}.{k}: expected a value >= 0, got {getattr(self, k)!r}")
        for k in ("gamma", "random_start", "collapse_fraction", "tau"):
            in_range(w, k, getattr(self, k), 0.0, 1.0)
        in_range(w, "random_start_yaw", self.random_start_yaw, 0.0, math.pi)
        check_threshold(self.termination_threshold)
        for k in ("hidden_sizes", "hssp_hidden_sizes"):
            v = getattr(self, k)
            if v is not None and (not v or any(h < 1 for h in v)):
                raise ValueError(f"{w}.{k}: expected a non-empty list of positive integers, got {v!r}")
        if self.hssp_minibatch > self.hssp_batch:
            raise ValueError(f"{w}.hssp_minibatch: {self.hssp_minibatch} exceeds hssp_batch {self.hssp_batch}")
        if self.batch_size > self.buffer_size:
            raise ValueError(f"{w}.batch_size: {self.batch_size} exceeds buffer_size {self.buffer_size}")
        if self.rows_kept > 33:
            raise ValueError(f"{w}.rows_kept: at most the 33 rows a state can produce, got {self.rows_kept}")


#: Ablation name -> settings that define it (flags and config overrides).
ABLATIONS: dict[str, dict[str, Any]] = {
    "cdhssrl": {},
    "a1_no_planner": {"planner": "greedy"},
    "a2_flat": {"hierarchical": False},
    "a3_no_projection": {"projection": False},
    "a4_no_risk": {"risk_coef": 0.0},
    "a5_no_switch_reg": {"lambda_sw": 0.0},
}
_FLAG_DEFAULTS = {"planner": "dstar", "hierarchical": True, "projection": True}
_SAC_KEYS = ("critic_loss", "actor_loss", "alpha", "q", "entropy")
_HSSP_KEYS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction", "extra_loss")


#: ``feedback_obs``: the previous step's raw command (v, omega) and executed command.
FEEDBACK_DIM = 4


def feedback_of(info: Mapping[str, Any] | None) -> np.ndarray:
    """The projection's feedback from an environment's last ``info``: the raw and the
    executed command of the step that produced it (:class:`~cdhssrl.safety.SafetyProjection`
    puts them in ``info["safety"]``), clipped to the action box; zeros for a reset's info."""
    s = (info or {}).get("safety")
    if not s:
        return np.zeros(FEEDBACK_DIM, dtype=np.float32)
    a = np.concatenate([np.asarray(s["a_raw"], dtype=np.float32).reshape(2),
                        np.asarray(s["a_safe"], dtype=np.float32).reshape(2)])
    return np.clip(a, -1.0, 1.0)


def _backup_command(u: np.ndarray) -> np.ndarray:
    """``deadlock_random``'s command from two uniforms in [0, 1): reverse at speed ``u[0]``
    (v in [-1, 0]), turn command ``2 u[1] - 1``."""
    return np.array([-float(u[0]), 2.0 * float(u[1]) - 1.0])


def _field(infos: Mapping[str, Any], key: str, n: int, default: float = 0.0) -> np.ndarray:
    v = infos.get(key)
    return np.full(n, default) if v is None else np.asarray(v)


def _rule_field(infos: Mapping[str, Any], n: int) -> np.ndarray:
    """The environment rule's mode (``info["rule_mode"]``; an environment without it: the
    mode of the domain under the robot, the codes are equal)."""
    key = "rule_mode" if infos.get("rule_mode") is not None else "domain"
    return _field(infos, key, n).astype(np.int64)


class CDHSSRL(Agent):
    """CD-HSSRL and, through :data:`ABLATIONS`, its ablations (see the module docstring)."""

    config_cls = CDHSSRLConfig
    ablation: ClassVar[str] = "cdhssrl"

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        abl = ABLATIONS[self.ablation]
        self.flags = {k: abl.get(k, v) for k, v in _FLAG_DEFAULTS.items()}
        over = {k: v for k, v in abl.items() if k not in _FLAG_DEFAULTS}
        self.hp = hp = dataclasses.replace(self.hp, **over)
        self.hierarchical = bool(self.flags["hierarchical"])
        needs = {"mode_control": "agent" if self.hierarchical else "auto"}
        if self.flags["planner"] != "dstar":
            needs["planner"] = self.flags["planner"]
        for k, v in needs.items():
            if k in config.env and config.env[k] != v:
                raise ValueError(f"env.{k}: {config.method} needs {v!r}, got {config.env[k]!r}")
        if self.flags["planner"] == "dstar" and config.env.get("planner", "dstar") != "dstar":
            raise ValueError(f"env.planner: {config.method} uses the CD-GRP planner ('dstar'), got "
                             f"{config.env['planner']!r}")
        config.env.update(needs)
        torch.set_num_threads(int(hp.torch_threads))
        self.seed = seed = int(config.seed)
        self.n = n = int(hp.num_envs)
        self._venv: Any = None  # built at the first train_step (evaluation-only agents never need it)
        probe = env_factory("val")
        obs_dim = int(probe.observation_space.shape[0])
        layout = dict(getattr(probe.unwrapped, "obs_layout", {}))
        probe.close()
        if hp.cross_track_coef > 0 and "path" not in layout:
            raise ValueError("agent.cross_track_coef: the observation has no 'path' field "
                             f"(obs_layout: {', '.join(layout) or 'none'})")
        self._path_col = layout["path"].start if "path" in layout else 0
        self.obs_dim = obs_dim
        self._feedback = bool(hp.feedback_obs and self.flags["projection"])
        self.lo_dim = lo_dim = obs_dim + (FEEDBACK_DIM if self._feedback else 0)
        hidden = tuple(hp.hidden_sizes)
        self.sac = SACLearner(lo_dim, 2, hidden=hidden, lr=hp.lr, tau=hp.tau, init_alpha=hp.init_alpha,
                              cond_dim=N_OPTIONS if self.hierarchical else 0, device=device, seed=seed)
        k = int(hp.rows_kept) if self.flags["projection"] and hp.project_actor else 0
        self.rows_kept = k
        extras: dict[str, Any] = {}
        if self.hierarchical:
            extras |= {"cond": N_OPTIONS, "next_cond": N_OPTIONS}
        if k:
            extras["rows"] = (k, 3)
        self.buffer = ReplayBuffer(int(hp.buffer_size), lo_dim, 2, device=self.sac.device, seed=seed + 11,
                                   extras=extras, gamma=hp.gamma)
        self.rng = np.random.default_rng([seed, 5])
        self.hssp: HSSP | None = None
        if self.hierarchical:
            hh = tuple(hp.hssp_hidden_sizes or hidden)
            self.hssp = HSSP(obs_dim, hidden=hh, lr=hp.hssp_lr, clip=hp.hssp_clip, epochs=hp.hssp_epochs,
                             minibatch=hp.hssp_minibatch, batch=hp.hssp_batch, gamma=hp.gamma, gae_lambda=0.0,
                             ent_coef=hp.hssp_ent_coef, vf_coef=hp.hssp_vf_coef,
                             max_grad_norm=hp.hssp_max_grad_norm, lambda_sw=hp.lambda_sw,
                             collapse_fraction=hp.collapse_fraction, usage_window=hp.usage_window, device=device,
                             generator=make_generator(seed + 3), rng=np.random.default_rng([seed, 7]))
        self.tracker = EpisodeTracker()
        self.options = self._option_tracker(n)
        self._eye = np.eye(N_OPTIONS, dtype=np.float32)
        self._steps = 0
        self._updates_done = 0
        self._obs: np.ndarray | None = None
        self._fb = np.zeros((n, FEEDBACK_DIM), dtype=np.float32)  # feedback_obs: last (a_raw, a_safe)
        self._option = np.zeros(n, dtype=np.int64)
        self._cur: list[OptionTransition | None] = [None] * n
        self.nstep = NStepWriter(self.buffer, n, int(hp.n_step), float(hp.gamma))
        self._bc_obs: list[np.ndarray] = []  # warm-up states and the rule's options (warmup_clone)
        self._bc_opt: list[np.ndarray] = []
        self._bc_done = hp.warmup_steps == 0 or not hp.warmup_clone
        self._bc_stats: dict[str, float] = {}
        self._sac_stats = {k: math.nan for k in _SAC_KEYS}
        self._hssp_stats = {k: math.nan for k in _HSSP_KEYS}
        w = 2000
        self._switch_w: deque[float] = deque(maxlen=w)
        self._risk_w: deque[float] = deque(maxlen=w)
        self._corr_w: deque[float] = deque(maxlen=w)
        self._deadlocks = 0
        self._held = np.zeros((n, 2))  # deadlock_random: the held command and its steps left
        self._held_left = np.zeros(n, dtype=np.int64)
        self._t_mark, self._s_mark, self._sps = time.monotonic(), 0, math.nan
        if k:
            lo, hi = torch.full((2,), -1.0, device=self.sac.device), torch.full((2,), 1.0, device=self.sac.device)
            self._box = (lo, hi)

    # ------------------------------------------------------------------ environments
    @property
    def venv(self) -> Any:
        """The training vector environment (built on first use)."""
        if self._venv is None:
            self._venv = self._make_train_env()
        return self._venv

    def _make_train_env(self) -> Any:
        hp = self.hp
        return make_train_vec(self.config, self.n, threads=hp.env_threads, train_max_steps=hp.train_max_steps,
                              random_start=hp.random_start, random_start_yaw=hp.random_start_yaw,
                              projection=bool(self.flags["projection"]), wrap=True,
                              lambda_safe=hp.lambda_safe, rows_kept=self.rows_kept,
                              risk_tau=hp.risk_tau if hp.risk_coef > 0 else None)

    def wrap_env(self, env: Any) -> Any:
        """Evaluation acts through the same safety projection (unless A3)."""
        if not self.flags["projection"]:
            return env
        from ..safety import SafetyProjection

        return SafetyProjection(env, lambda_safe=self.hp.lambda_safe)

    # ------------------------------------------------------------------ options
    def _option_tracker(self, n: int) -> OptionTracker:
        hp = self.hp
        return OptionTracker(hp.termination_threshold, hp.max_option_steps, n=n, deadlock_steps=hp.deadlock_steps,
                             hold_steps=hp.deadlock_hold)

    def _stuck(self, infos: Mapping[str, Any], options: np.ndarray) -> np.ndarray:
        """Steps that made no progress along the plan in the mode the option asks for (a
        mode reconfiguration in progress is not a stall)."""
        n = len(options)
        prog = _field(infos, "progress_time", n, default=1.0)
        mode = _field(infos, "mode", n, default=-1).astype(np.int64)
        return (prog < self.hp.deadlock_progress) & (mode == np.asarray(options, dtype=np.int64))

    def _start_options(self, idx: list[int], obs: np.ndarray, rule_mode: np.ndarray,
                       prev: list[np.ndarray | None], stalled: Mapping[int, int] | None = None) -> None:
        """New options for members ``idx`` at ``obs[idx]`` (``rule_mode``: the environment
        rule's mode per member, the warm-up's options); ``stalled``: member -> the
        option that just deadlocked there, which the new choice excludes (warm-up: the
        transition mode, the one that climbs banks, unless it is the stalled one)."""
        assert self.hssp is not None
        if not idx:
            return
        stalled = stalled or {}
        o_b = obs[idx]
        probs = self.hssp.probs_batch(o_b)
        values = self.hssp.values_batch(o_b)
        warm = self._steps < self.hp.warmup_steps
        rule = np.asarray(rule_mode, dtype=np.int64)[idx] if warm else None
        for j, i in enumerate(idx):
            bad = stalled.get(i)
            if warm:
                o = int(rule[j])
                if bad is not None and o == bad:
                    o = TRANSITION if bad != TRANSITION else int(np.argmax(exclude_option(probs[j], bad)))
                logp = math.log(max(float(probs[j, o]), 1e-12))
                self.hssp.usage.append(o)
            elif bad is not None:
                o, _ = self.hssp.select(o_b[j], exclude_option(probs[j], bad))
                logp = math.log(max(float(probs[j, o]), 1e-12))  # pi_H's own probability (PPO's ratio)
            else:
                o, logp = self.hssp.select(o_b[j], probs[j])
            self._cur[i] = OptionTransition(o_b[j].copy(), o, logp, float(values[j]), prev[j], self.hp.gamma)
            self._option[i] = o

    # ------------------------------------------------------------------ training
    def _reset(self) -> None:
        obs, infos = self.venv.reset(seed=self.seed + 1000 * int(self.tracker.total))
        self._obs = obs
        self._fb[:] = 0.0
        self._held_left[:] = 0
        self.nstep.clear()
        if self.hssp is not None:
            dom = _field(infos, "domain", self.n).astype(np.int64)
            for i in range(self.n):
                self.options.reset(i, {"domain": dom[i], "waypoint_index": _field(infos, "waypoint_index", self.n)[i],
                                       "plan_version": 0})
            self._start_options(list(range(self.n)), obs, _rule_field(infos, self.n), [None] * self.n)

    def _clone_rule(self, epochs: int = 20, batch: int = 512) -> None:
        """End of the warm-up (``warmup_clone``): ``pi_H`` <- the rule by cross-entropy on the
        visited states; ``V`` <- the warm-up option transitions' one-option TD targets."""
        assert self.hssp is not None
        self._bc_done = True
        if not self._bc_obs:
            return
        x = torch.as_tensor(np.concatenate(self._bc_obs), dtype=torch.float32, device=self.hssp.device)
        y = torch.as_tensor(np.concatenate(self._bc_opt), dtype=torch.int64, device=self.hssp.device)
        self._bc_obs, self._bc_opt = [], []
        opt = torch.optim.Adam(self.hssp.actor.parameters(), lr=1e-3)
        g = self.rng
        loss = torch.zeros(())
        for _ in range(epochs):
            perm = torch.as_tensor(g.permutation(len(x)), device=x.device)
            for k in range(0, len(x), batch):
                i = perm[k:k + batch]
                loss = torch.nn.functional.nll_loss(self.hssp.actor(x[i]), y[i])
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
        with torch.no_grad():
            acc = float((self.hssp.actor(x).argmax(-1) == y).float().mean())
        trs = getattr(self, "_bc_trans", []) + self.hssp.done_transitions
        self.hssp.done_transitions = []  # taken under the rule: not pi_H's samples for PPO
        vloss = float("nan")
        if trs:
            o = torch.as_tensor(np.stack([t[0].obs for t in trs]), dtype=torch.float32, device=x.device)
            o2 = torch.as_tensor(np.stack([t[1] for t in trs]), dtype=torch.float32, device=x.device)
            ret = torch.as_tensor([t[0].ret for t in trs], dtype=torch.float32, device=x.device)
            disc = torch.as_tensor([t[0].disc * (not t[2]) for t in trs], dtype=torch.float32, device=x.device)
            vopt = torch.optim.Adam(self.hssp.critic.parameters(), lr=1e-3)
            for _ in range(200):
                with torch.no_grad():
                    target = ret + disc * self.hssp.critic(o2).reshape(-1)
                v = self.hssp.critic(o).reshape(-1)
                lv = (v - target).pow(2).mean()
                vopt.zero_grad(set_to_none=True)
                lv.backward()
                vopt.step()
            vloss = float(lv.detach())
        self._bc_trans = []
        self._bc_stats = {"clone_loss": float(loss.detach()), "clone_accuracy": acc, "clone_value_loss": vloss}
        log.info("CD-HSSRL: pi_H cloned from the rule on %d states (accuracy %.3f)", len(x), acc)

    def _store(self, obs: np.ndarray, a_safe: np.ndarray, r_low: np.ndarray, cond: np.ndarray | None,
               rows: np.ndarray | None, real_next: np.ndarray, term: np.ndarray, done: np.ndarray,
               next_cond: np.ndarray | None) -> None:
        """n-step transitions of all members, in one buffer write per vector step
        (:class:`~cdhssrl.agents.collection.NStepWriter`)."""
        ex: dict[str, np.ndarray] = {}
        nex: dict[str, np.ndarray] = {}
        if self.hierarchical:
            ex["cond"] = cond
            nex["next_cond"] = next_cond
        if self.rows_kept:
            ex["rows"] = rows
        self.nstep.add(obs, a_safe, r_low, real_next, term, done, ex, nex)

    def _low(self, obs: np.ndarray, fb: np.ndarray) -> np.ndarray:
        """pi_L's input: the observation, followed (``feedback_obs``) by the projection's feedback."""
        if not self._feedback:
            return obs
        return np.concatenate([np.asarray(obs, dtype=np.float32), fb], axis=-1)

    def train_step(self) -> dict[str, float]:
        if self._obs is None:
            self._reset()
        hp, n = self.hp, self.n
        obs = self._obs
        assert obs is not None
        cond_np = self._eye[self._option] if self.hierarchical else None
        if self._steps < hp.learning_starts:
            a_raw = self.rng.uniform(-1.0, 1.0, (n, 2))
        else:
            cond = None if cond_np is None else torch.as_tensor(cond_np, device=self.sac.device)
            a_raw = self.sac.act(self._low(obs, self._fb), cond=cond).astype(np.float64)
            held = self._held_left > 0
            if held.any():
                a_raw[held] = self._held[held]
        self._held_left = np.maximum(self._held_left - 1, 0)
        action: Any = {"mode": self._option.copy(), "command": a_raw} if self.hierarchical else a_raw
        next_obs, rew, term, trunc, infos = self.venv.step(action)
        self._steps += n
        a_safe = np.asarray(infos.get("safety_a_safe", np.clip(a_raw, -1.0, 1.0)), dtype=np.float32)
        risk = _field(infos, "risk", n)
        corr = _field(infos, "safety_correction", n)
        rows = infos.get("safety_rows")
        done = np.asarray(term) | np.asarray(trunc)
        real_next = real_next_obs(next_obs, done, infos)
        fb_next = np.concatenate([np.clip(a_raw, -1.0, 1.0), a_safe], axis=1).astype(np.float32)
        r_low = hp.reward_scale * (np.asarray(rew, dtype=np.float64) - hp.risk_coef * risk
                                   - hp.cross_track_coef * self._off_plan(real_next))
        # options
        next_cond = None
        if self.hssp is not None:
            finals = infos.get("final_info", {})
            dom = np.where(done, _field(finals, "domain", n), _field(infos, "domain", n)).astype(np.int64)
            rule = np.where(done, _rule_field(finals, n), _rule_field(infos, n)) if finals else _rule_field(infos, n)
            wp = np.where(done, _field(finals, "waypoint_index", n), _field(infos, "waypoint_index", n))
            pv = np.where(done, _field(finals, "plan_version", n), _field(infos, "plan_version", n))
            warm = self._steps < hp.warmup_steps
            if warm and not self._bc_done and len(self._bc_obs) * n < 100_000:
                self._bc_obs.append(real_next.copy())
                self._bc_opt.append(rule.copy())
            if not warm and not self._bc_done:
                self._clone_rule()
            probs = None if warm else self.hssp.probs_batch(real_next)
            reasons = self.options.step(dom, wp, pv, probs, self._option, self._stuck(infos, self._option))
            if warm:  # the rule: an option ends when the environment's rule asks for another mode
                held = self.options.hold > 0  # a deadlock's replacement option runs its hold out
                reasons = [r if r is not None or rule[i] == self._option[i] or held[i] else "rule"
                           for i, r in enumerate(reasons)]
            old = self._option.copy()
            ended = [i for i in range(n) if not done[i] and reasons[i] is not None]
            self._deadlocks += sum(1 for i in ended if reasons[i] == "deadlock")
            if hp.deadlock_random:
                for i in ended:
                    if reasons[i] == "deadlock":
                        self._held[i] = _backup_command(self.rng.uniform(0.0, 1.0, 2))
                        self._held_left[i] = hp.deadlock_explore
            for i in range(n):
                cur = self._cur[i]
                assert cur is not None
                cur.add(float(rew[i]))
                if done[i] or reasons[i] is not None:
                    if self.hssp.finish(cur, real_next[i], bool(term[i]), bool(trunc[i]) and not bool(term[i])):
                        if not warm or hp.warmup_steps == 0:
                            out = self.hssp.update()
                            self._hssp_stats = {k: out.get(f"hssp_{k}", math.nan) for k in _HSSP_KEYS}
                            self.hssp.check_collapse(self._steps)
                        elif self._bc_done:
                            self.hssp.done_transitions = []  # rule options are not pi_H's: no PPO on them
                        else:  # kept (up to 8 batches) for the value fit of the clone
                            self._bc_trans = getattr(self, "_bc_trans", []) + self.hssp.done_transitions
                            self._bc_trans = self._bc_trans[-8 * self.hssp.batch:]
                            self.hssp.done_transitions = []
            stalled = {i: int(old[i]) for i in ended if reasons[i] == "deadlock"}
            self._start_options(ended, next_obs, rule, [self._cur[i].obs for i in ended], stalled)
            self._switch_w.extend((self._option != old)[~done].astype(float).tolist())
            next_cond = self._eye[self._option]
        else:
            self._switch_w.extend(np.asarray(infos.get("switched", np.zeros(n)), dtype=float)[~done].tolist())
        # store transitions (n-step, all members in one write)
        self._store(self._low(obs, self._fb), a_safe, r_low, cond_np, None if rows is None else np.asarray(rows),
                    self._low(real_next, fb_next), np.asarray(term, dtype=bool), done, next_cond)
        self._fb = np.where(done[:, None], np.float32(0.0), fb_next)  # a new episode starts without feedback
        self._held_left[done] = 0
        # episode ends (the vector env already reset them): new options at the reset obs
        if done.any():
            finals = infos["final_info"]
            for i in np.flatnonzero(done):
                self.tracker.add_info({"episode_log": finals["episode_log"][i]})
            if self.hssp is not None:
                idx = [int(i) for i in np.flatnonzero(done)]
                dom_new = _field(infos, "domain", n).astype(np.int64)
                for i in idx:
                    self.options.reset(i, {"domain": dom_new[i], "waypoint_index": infos["waypoint_index"][i],
                                           "plan_version": 0})
                self._start_options(idx, next_obs, _rule_field(infos, n), [None] * len(idx))
        self._risk_w.extend(risk.tolist())
        self._corr_w.extend(corr.tolist())
        self._obs = next_obs
        # SAC updates
        if self._steps >= hp.learning_starts and len(self.buffer) >= hp.batch_size:
            due = (self._steps - hp.learning_starts) // hp.env_steps_per_update - self._updates_done
            for _ in range(max(int(due), 0)):
                want = (self._updates_done + 1) % 50 == 0
                s = self._update(stats=want)
                self._updates_done += 1
                if want:
                    self._sac_stats = {k: float(s[k]) for k in _SAC_KEYS}
        return self._stats()

    def _off_plan(self, obs: np.ndarray) -> np.ndarray:
        """|cross-track error| / cross_track_scale per member, from the observation's
        ``path`` field (already clipped to [-1, 1] by the environment); zeros when the
        plan-keeping term is off."""
        if self.hp.cross_track_coef == 0.0:
            return np.zeros(len(obs))
        return np.abs(np.asarray(obs, dtype=np.float64)[:, self._path_col])

    def _update(self, stats: bool) -> dict[str, torch.Tensor]:
        b = self.buffer.sample(self.hp.batch_size)
        cond = b.extras.get("cond")
        ncond = b.extras.get("next_cond")
        transform = None
        if self.rows_kept:
            from ..safety import project_torch

            rows = b.extras["rows"]
            A, bb = rows[..., :2], rows[..., 2]
            lo, hi = self._box
            coef = self.hp.correction_coef

            def transform(a_pi: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
                a_exec = project_torch(a_pi, A, bb, lo=lo, hi=hi, fallback=(0.0, 0.0))
                return a_exec, coef * (a_pi - a_exec).pow(2).sum(-1)

        return self.sac.update(b, cond, ncond, stats=stats, actor_transform=transform)

    def _stats(self) -> dict[str, float]:
        if self._steps - self._s_mark >= 2000:
            now = time.monotonic()
            self._sps = (self._steps - self._s_mark) / max(now - self._t_mark, 1e-9)
            self._t_mark, self._s_mark = now, self._steps
        nan = math.nan
        out: dict[str, float] = {"steps_per_s": self._sps, "sac_updates": float(self._updates_done)}
        out |= {f"sac_{k}": v for k, v in self._sac_stats.items()}
        out |= {f"hssp_{k}": v for k, v in self._hssp_stats.items()}
        sw = self._switch_w
        out["switch_rate"] = sum(sw) / len(sw) if sw else nan
        if self.hssp is not None:
            d = self.hssp.durations
            out["option_duration"] = sum(d) / len(d) if d else nan
            u = self.hssp.usage_fractions()
        else:
            out["option_duration"] = nan
            u = np.full(N_OPTIONS, nan)
        for i, name in enumerate(OPTION_NAMES):
            out[f"usage_{name}"] = float(u[i])
        out["risk"] = sum(self._risk_w) / len(self._risk_w) if self._risk_w else nan
        out["correction"] = sum(self._corr_w) / len(self._corr_w) if self._corr_w else nan
        out["deadlocks"] = float(self._deadlocks)
        out |= self._bc_stats
        return out

    @property
    def env_steps(self) -> int:
        return self._steps

    # ------------------------------------------------------------------ acting
    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        """One environment's action; ``state`` carries the option in force and its
        termination tracker (None at an episode's first step). ``info``: the env's last
        info (its reset info at the first step); with the safety projection wrapped in,
        ``info["safety"]["correction"]`` feeds the deadlock rule."""
        info = info or {}
        o = np.asarray(obs, dtype=np.float32)
        if o.shape != (self.obs_dim,):
            raise ValueError(f"obs: expected shape ({self.obs_dim},), got {o.shape}")
        x = self._low(o, feedback_of(info))  # pi_L's input
        if not self.hierarchical:
            return self.sac.act(x, deterministic=deterministic).astype(np.float32), None
        assert self.hssp is not None
        probs = self.hssp.probs_batch(o[None])
        explore, held = 0, None
        if state is None:
            # the deadlock exploration's noise: a generator per episode, seeded from the first
            # observation, so an episode's run does not depend on the episodes before it
            gen = torch.Generator(device=self.sac.device).manual_seed(zlib.crc32(o.tobytes()))
            tracker = self._option_tracker(1)
            tracker.reset(0, {"domain": info.get("domain", 0), "waypoint_index": info.get("waypoint_index", 0),
                              "plan_version": 0 if info.get("plan_version") is None else info["plan_version"]})
            option = int(np.argmax(probs[0])) if deterministic else int(self.hssp.rng.choice(3, p=probs[0]))
        else:
            tracker, option, explore, gen, held = state
            stuck = self._stuck({k: [info[k]] for k in ("progress_time", "mode") if k in info}, np.array([option]))
            reason = tracker.step([info.get("domain", 0)], [info.get("waypoint_index", 0)],
                                  [info.get("plan_version", 0)], probs, np.array([option]), stuck)[0]
            p = probs[0]
            if reason == "deadlock":
                p = exclude_option(p, option)
                explore = int(self.hp.deadlock_explore)
                if self.hp.deadlock_random:  # the randomised back-up, held (seeded per episode)
                    held = _backup_command(torch.rand(2, generator=gen, device=self.sac.device).cpu().numpy())
            if reason is not None:
                option = int(np.argmax(p)) if deterministic else int(self.hssp.rng.choice(3, p=p))
        cond = torch.as_tensor(self._eye[option], device=self.sac.device)
        if explore > 0 and held is not None:
            cmd = np.asarray(held, dtype=np.float32)
        elif deterministic and explore == 0:
            cmd = self.sac.act(x, deterministic=True, cond=cond).astype(np.float32)
        else:
            with torch.no_grad():
                a, _ = self.sac.actor(torch.as_tensor(x, device=self.sac.device)[None], cond[None],
                                      deterministic=False, with_log_prob=False, generator=gen)
            cmd = a[0].cpu().numpy().astype(np.float32)
        if explore <= 1:
            held = None
        return {"mode": option, "command": cmd}, (tracker, option, max(explore - 1, 0), gen, held)

    # ------------------------------------------------------------------ state
    def _generators(self) -> dict[str, np.random.Generator]:
        g = {"method": self.rng, "replay": self.buffer.rng}
        if self.hssp is not None:
            g["hssp"] = self.hssp.rng
        return g

    def state_dict(self) -> dict[str, Any]:
        return {"ablation": self.ablation, "env_steps": self._steps, "updates": self._updates_done,
                "bc_done": bool(self._bc_done),
                "sac": self.sac.state_dict(), "hssp": None if self.hssp is None else self.hssp.state_dict(),
                "tracker": self.tracker.state_dict(), "rng": capture_rng(self._generators())}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if state.get("ablation") != self.ablation:
            raise ValueError(f"checkpoint: holds {state.get('ablation')!r}, this method is {self.ablation!r}")
        dev = self.sac.device
        self.sac.load_state_dict(to_device(state["sac"], dev))
        if self.hssp is not None:
            self.hssp.load_state_dict(to_device(state["hssp"], dev))
        self.tracker.load_state_dict(state["tracker"])
        restore_rng(state["rng"], self._generators())
        self._steps = int(state["env_steps"])
        self._updates_done = int(state["updates"])
        self._bc_done = bool(state.get("bc_done", True))
        self._obs = None  # the episodes in progress restart from fresh resets

    def close(self) -> None:
        if self._venv is not None:
            self._venv.close()


def _make(name: str) -> type[CDHSSRL]:
    if name == "cdhssrl":
        return CDHSSRL
    return type(f"CDHSSRL_{name}", (CDHSSRL,), {"ablation": name, "__doc__": f"CD-HSSRL ablation {name}."})


METHOD_CLASSES: dict[str, type[CDHSSRL]] = {}
for _name in ABLATIONS:
    METHOD_CLASSES[_name] = register_agent(_name, _make(_name), overwrite=True)  # type: ignore[assignment]
