"""CD-HSSRL (paper Algorithm 1) as a training method, and its ablations.

Per episode the environment plans waypoints with CD-GRP (D* Lite, at reset). Per step:

1. keep the option ``o`` in force, or (at a termination, :mod:`.options`) let ``pi_H``
   pick one (sampled; the evaluation controller takes the argmax);
2. ``a_raw ~ pi_L(.|s, o)`` (uniform in ``[-1, 1]^2`` during the first
   ``learning_starts`` steps), ``a_safe = Proj(a_raw)`` (:mod:`.sccc`);
3. execute ``{"mode": o, "command": a_safe}``; store the SAC transition with
   ``r_L = r - risk_coef P(s, a_raw) - correction_coef |a_raw - a_safe|^2`` and add ``r``
   to the running option transition (SMDP return, :mod:`.hssp`);
4. one SAC update per env step once ``learning_starts`` steps are done; one PPO update of
   ``pi_H`` whenever ``hssp_batch`` option transitions are stored.

Ablations are flags on this one code path, each registered as its own method:

=================  ==============================================================
``cdhssrl``        the full method
``a1_no_planner``  the env's guidance comes from a myopic greedy planner
                   (``NavigationEnv(planner="greedy")``) instead of CD-GRP
``a2_flat``        no HSSP: one flat SAC policy (no option input), the env's
                   rule-based mode switch (``mode_control="auto"``)
``a3_no_projection``  ``a_safe = a_raw`` (no safety projection)
``a4_no_risk``     ``risk_coef = 0``
``a5_no_switch_reg``  ``lambda_sw = 0``
=================  ==============================================================

An ablation's defining setting overrides the ``agent`` section. The method sets the
environment options it needs (``mode_control`` and, for A1, ``planner``) in
``config.env``, so that the evaluation environments and the checkpoint's stored
configuration match the training environment; a conflicting value given in ``env``
raises ``ValueError``.

Checkpoints hold every network, optimiser, ``log_alpha``, counter and random state, not
the replay buffer (up to 1e6 transitions): a resumed run refills it, and SAC updates
resume once it holds ``batch_size`` transitions.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch

from ..controllers import Controller
from ..rl import make_generator
from ..training.config import load_preset
from ..training.methods import EpisodeTracker, Method, capture_rng, register_method, restore_rng
from .hssp import HSSP, OptionTransition
from .options import N_OPTIONS, OPTION_NAMES, OptionTracker, check_threshold
from .sccc import SCCC, SafetyLayer

__all__ = ["AGENT_DEFAULTS", "ABLATIONS", "CDHSSRL", "CDHSSRLController", "resolve_agent_config"]

#: Hyperparameters and their defaults (``config.agent`` overrides them; see docs/agents.md).
AGENT_DEFAULTS: dict[str, Any] = {
    # shared preset keys
    "num_envs": 1, "gamma": 0.99, "lr": 3e-4, "batch_size": 256, "hidden_sizes": [256, 256],
    # SCCC (SAC)
    "buffer_size": 1_000_000, "learning_starts": 1000, "tau": 0.005, "init_alpha": 1.0,
    "risk_coef": 1.0, "correction_coef": 0.01, "risk_tau": 0.5, "lambda_safe": 1.0, "stats_every": 100,
    # one SAC update every train_freq env steps (1: Algorithm 1's every step; the quick
    # preset uses 4 to fit its 10-minute budget on one core, docs/agents.md)
    "train_freq": 1,
    # env steps one low-level command is held for (each step still projected on its own
    # rows); 1: the paper's 20 Hz decisions. The quick preset uses 4 (5 Hz decisions).
    "action_repeat": 1,
    # time limit of the training episodes (control steps; None: the benchmark's own, e.g.
    # 6000 on crossdomain). Shorter training episodes give more starts per budget;
    # evaluation always uses the benchmark's limit.
    "train_max_steps": None,
    # HSSP (PPO on options)
    "termination_threshold": 0.5, "max_option_steps": None, "lambda_sw": 0.05, "hssp_batch": 128, "hssp_epochs": 10,
    "hssp_minibatch": 64, "hssp_lr": 3e-4, "hssp_clip": 0.2, "hssp_ent_coef": 0.01, "hssp_gae_lambda": 0.95,
    "hssp_vf_coef": 0.5, "hssp_max_grad_norm": 0.5, "hssp_hidden_sizes": None,
    "collapse_fraction": 0.95, "usage_window": 500,
    # runtime
    "torch_threads": 1,
}
_INT_KEYS = ("num_envs", "batch_size", "buffer_size", "learning_starts", "stats_every", "train_freq", "action_repeat",
             "hssp_batch",
             "hssp_epochs",
             "hssp_minibatch", "usage_window", "torch_threads")
_NONNEG_FLOAT = ("risk_coef", "correction_coef", "lambda_sw", "hssp_ent_coef", "hssp_vf_coef")
_POS_FLOAT = ("lr", "tau", "init_alpha", "risk_tau", "lambda_safe", "hssp_lr", "hssp_clip", "hssp_max_grad_norm")

#: Ablation name -> (agent overrides, flags).
ABLATIONS: dict[str, dict[str, Any]] = {
    "cdhssrl": {},
    "a1_no_planner": {"planner": "greedy"},
    "a2_flat": {"hierarchical": False},
    "a3_no_projection": {"projection": False},
    "a4_no_risk": {"risk_coef": 0.0},
    "a5_no_switch_reg": {"lambda_sw": 0.0},
}
_FLAG_DEFAULTS = {"planner": "dstar", "hierarchical": True, "projection": True}


def resolve_agent_config(agent: Mapping[str, Any], preset: str | None = None,
                         ablation: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The full hyperparameters: defaults <- ``agent`` <- the ablation's settings, checked.

    Keys that are neither CD-HSSRL's nor in the preset's ``agent`` section (defaults
    shared with other methods) raise ``ValueError`` naming them; so do bad values.
    """
    known = set(AGENT_DEFAULTS)
    shared = set((load_preset(preset).get("agent") or {}) if preset else ())
    unknown = sorted(set(agent) - known - shared)
    if unknown:
        raise ValueError(f"agent: unknown hyperparameters {unknown} for CD-HSSRL; known: {sorted(known)}")
    hp = {**AGENT_DEFAULTS, **{k: v for k, v in agent.items() if k in known}}
    for k, v in (ablation or {}).items():
        if k in hp:
            hp[k] = v
    for k in _INT_KEYS:
        v = hp[k]
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (0 if k == "learning_starts" else 1):
            raise ValueError(f"agent.{k}: expected a positive integer, got {v!r}")
    for k in (*_NONNEG_FLOAT, *_POS_FLOAT, "gamma", "hssp_gae_lambda", "collapse_fraction"):
        v = hp[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 \
                or (k in _POS_FLOAT and v == 0):
            raise ValueError(f"agent.{k}: expected a {'positive' if k in _POS_FLOAT else 'non-negative'} number, "
                             f"got {v!r}")
    for k in ("gamma", "hssp_gae_lambda", "collapse_fraction"):
        if not 0.0 <= hp[k] <= 1.0:
            raise ValueError(f"agent.{k}: expected a number in [0, 1], got {hp[k]!r}")
    check_threshold(hp["termination_threshold"])
    v = hp["train_max_steps"]
    if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1):
        raise ValueError(f"agent.train_max_steps: expected null or a positive integer, got {v!r}")
    v = hp["max_option_steps"]
    if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1):
        raise ValueError(f"agent.max_option_steps: expected null or a positive integer, got {v!r}")
    for k in ("hidden_sizes", "hssp_hidden_sizes"):
        v = hp[k]
        if v is None and k == "hssp_hidden_sizes":
            continue
        if not isinstance(v, (list, tuple)) or not v or any(
                isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1 for h in v):
            raise ValueError(f"agent.{k}: expected a non-empty list of positive integers, got {v!r}")
    if hp["hssp_minibatch"] > hp["hssp_batch"]:
        raise ValueError(f"agent.hssp_minibatch: {hp['hssp_minibatch']} exceeds hssp_batch {hp['hssp_batch']}")
    if hp["batch_size"] > hp["buffer_size"]:
        raise ValueError(f"agent.batch_size: {hp['batch_size']} exceeds buffer_size {hp['buffer_size']}")
    return hp


_SAC_KEYS = ("critic_loss", "actor_loss", "alpha", "q", "entropy")
_HSSP_KEYS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction", "extra_loss",
              "explained_variance")


class CDHSSRL(Method):
    """CD-HSSRL and, through :data:`ABLATIONS`, its ablations (see the module docstring)."""

    ablation: ClassVar[str] = "cdhssrl"

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        abl = ABLATIONS[self.ablation]
        self.flags = {k: abl.get(k, v) for k, v in _FLAG_DEFAULTS.items()}
        self.hp = hp = resolve_agent_config(config.agent, config.preset, abl)
        self.hierarchical = bool(self.flags["hierarchical"])
        # The env options this method needs, in config.env (evaluation and checkpoints see them).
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
        torch.set_num_threads(int(hp["torch_threads"]))
        seed = int(config.seed)
        tms = hp["train_max_steps"]
        self.env = env_factory("train") if tms is None else env_factory("train", max_steps=int(tms))
        obs_dim = int(self.env.observation_space.shape[0])
        hidden = tuple(int(h) for h in hp["hidden_sizes"])
        self.gamma = float(hp["gamma"])
        self.sccc = SCCC(obs_dim, conditioned=self.hierarchical, hidden=hidden, lr=hp["lr"], tau=hp["tau"],
                         gamma=self.gamma, init_alpha=hp["init_alpha"], buffer_size=hp["buffer_size"],
                         batch_size=hp["batch_size"], device=device, seed=seed)
        self.safety = SafetyLayer(project=self.flags["projection"], lambda_safe=hp["lambda_safe"],
                                  risk_tau=hp["risk_tau"])
        self.rng = np.random.default_rng([seed, 5])
        self.hssp: HSSP | None = None
        if self.hierarchical:
            hh = tuple(int(h) for h in (hp["hssp_hidden_sizes"] or hidden))
            self.hssp = HSSP(obs_dim, hidden=hh, lr=hp["hssp_lr"], clip=hp["hssp_clip"], epochs=hp["hssp_epochs"],
                             minibatch=hp["hssp_minibatch"], batch=hp["hssp_batch"], gamma=self.gamma,
                             gae_lambda=hp["hssp_gae_lambda"], ent_coef=hp["hssp_ent_coef"],
                             vf_coef=hp["hssp_vf_coef"], max_grad_norm=hp["hssp_max_grad_norm"],
                             lambda_sw=hp["lambda_sw"], collapse_fraction=hp["collapse_fraction"],
                             usage_window=hp["usage_window"], device=device,
                             generator=make_generator(seed + 3), rng=np.random.default_rng([seed, 7]))
        self.tracker = EpisodeTracker()
        self.options = OptionTracker(hp["termination_threshold"], hp["max_option_steps"])
        self.risk_coef = float(hp["risk_coef"])
        self.correction_coef = float(hp["correction_coef"])
        self.learning_starts = int(hp["learning_starts"])
        self.stats_every = int(hp["stats_every"])
        self.train_freq = int(hp["train_freq"])
        self.action_repeat = int(hp["action_repeat"])
        self._steps = 0
        self._episodes_started = 0
        self._obs: np.ndarray | None = None
        self._option = -1
        self._cur: OptionTransition | None = None
        self._sac_stats = {k: math.nan for k in _SAC_KEYS}
        self._hssp_stats = {k: math.nan for k in _HSSP_KEYS}
        w = 1000
        self._switch_w: deque[int] = deque(maxlen=w)
        self._risk_w: deque[float] = deque(maxlen=w)
        self._corr_w: deque[float] = deque(maxlen=w)
        self._proj_w: deque[int] = deque(maxlen=w)
        self._t_mark, self._s_mark, self._sps = time.monotonic(), 0, math.nan
        self._eye32 = np.eye(N_OPTIONS, dtype=np.float32)

    # ------------------------------------------------------------------ episodes
    def _reset_episode(self) -> None:
        seed = int(self.config.seed) if self._episodes_started == 0 else None
        obs, _ = self.env.reset(seed=seed)
        self._episodes_started += 1
        self._obs = obs
        if self.hssp is not None:
            self.options.reset(self.env)
            self._new_option(obs, None, None)

    def _new_option(self, obs: np.ndarray, probs: np.ndarray | None, prev_obs: np.ndarray | None) -> int:
        assert self.hssp is not None
        o, logp = self.hssp.select(obs, probs)
        self._cur = OptionTransition(obs, o, logp, self.hssp.value(obs), prev_obs, self.gamma)
        self._option = o
        return o

    # ------------------------------------------------------------------ training
    def train_step(self) -> dict[str, float]:
        """One low-level decision: ``a_raw`` held for up to ``action_repeat`` env steps (each
        projected on that step's rows), cut short by an option termination or the
        episode's end; one SAC transition with the discounted low-level reward and
        discount ``gamma^k``. SAC updates every ``train_freq`` env steps, PPO whenever
        ``hssp_batch`` option transitions are stored."""
        if self._obs is None:
            self._reset_episode()
        obs = self._obs
        env = self.env
        o = self._option
        if self._steps < self.learning_starts:
            a_raw = self.rng.uniform(-1.0, 1.0, 2)
        else:
            a_raw = self.sccc.act(obs, o if o >= 0 else 0)
        r_sum, disc = 0.0, 1.0
        a_first: np.ndarray | None = None
        next_obs, term, done, next_o = obs, False, False, o
        due = 0
        for _ in range(self.action_repeat):
            a_safe = self.safety.project(env, a_raw)
            if a_first is None:
                a_first = a_safe
            risk = self.safety.risk(env, a_raw) if self.risk_coef > 0 else 0.0
            cmd = a_safe.astype(np.float32)
            next_obs, r, term, trunc, info = env.step({"mode": o, "command": cmd} if self.hierarchical else cmd)
            corr = float(np.sum((a_raw - a_safe) ** 2))
            r_sum += disc * (float(r) - self.risk_coef * risk - self.correction_coef * corr)
            disc *= self.gamma
            self._steps += 1
            done = term or trunc
            ready = False
            ended = False
            if self.hssp is not None:
                assert self._cur is not None
                self._cur.add(r)
                probs = self.hssp.probs(next_obs)
                reason = self.options.step(env, probs, o)
                if done:
                    ready = self.hssp.finish(self._cur, next_obs, term, trunc)
                    if reason is not None:  # the option for the truncated-bootstrap target Q(s', o', .)
                        next_o = int(np.argmax(probs))
                elif reason is not None:
                    ready = self.hssp.finish(self._cur, next_obs, False, False)
                    next_o = self._new_option(next_obs, probs, self._cur.obs)
                    ended = True
                self._switch_w.append(int(next_o != o))
            else:
                self._switch_w.append(int(bool(info["switched"])))
            self._risk_w.append(risk)
            self._corr_w.append(corr)
            self._proj_w.append(int(corr > 1e-12))
            if self._steps >= self.learning_starts and self._steps % self.train_freq == 0:
                due += 1  # SAC updates due this decision, run once its transition is stored
            if ready:
                assert self.hssp is not None
                out = self.hssp.update()
                self._hssp_stats = {k: out.get(f"hssp_{k}", math.nan) for k in _HSSP_KEYS}
                self.hssp.check_collapse(self._steps)
            if done or ended:
                break
        assert a_first is not None
        self.sccc.store(obs, a_first, a_raw, r_sum, next_obs, term, max(o, 0), max(next_o, 0),
                        discount=disc if self.action_repeat > 1 else None)
        for _ in range(due):
            if len(self.sccc.buffer) < self.sccc.batch_size:
                break
            want = (self.sccc.learner.n_updates + 1) % self.stats_every == 0
            s = self.sccc.update(stats=want)
            if want:
                self._sac_stats = {k: float(s[k]) for k in _SAC_KEYS}
        if done:
            self.tracker.add_info(info)
            self._obs = None
        else:
            self._obs = next_obs
        return self._stats()

    def _stats(self) -> dict[str, float]:
        if self._steps - self._s_mark >= 1000:
            now = time.monotonic()
            self._sps = (self._steps - self._s_mark) / max(now - self._t_mark, 1e-9)
            self._t_mark, self._s_mark = now, self._steps
        nan = math.nan
        out: dict[str, float] = {"env_steps": 1, "steps_per_s": self._sps}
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
        out["projected_frac"] = sum(self._proj_w) / len(self._proj_w) if self._proj_w else nan
        return out

    @property
    def env_steps(self) -> int:
        return self._steps

    # ------------------------------------------------------------------ state
    def _generators(self) -> dict[str, np.random.Generator]:
        g = {"method": self.rng, "replay": self.sccc.buffer.rng}
        if self.hssp is not None:
            g["hssp"] = self.hssp.rng
        return g

    def state_dict(self) -> dict[str, Any]:
        return {"ablation": self.ablation, "env_steps": self._steps, "episodes_started": self._episodes_started,
                "sccc": self.sccc.learner.state_dict(),
                "hssp": None if self.hssp is None else self.hssp.state_dict(),
                "tracker": self.tracker.state_dict(), "rng": capture_rng(self._generators())}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if state.get("ablation") != self.ablation:
            raise ValueError(f"checkpoint: holds {state.get('ablation')!r}, this method is {self.ablation!r}")
        dev = self.sccc.learner.device
        self.sccc.learner.load_state_dict(_to_device(state["sccc"], dev))
        if self.hssp is not None:
            self.hssp.load_state_dict(_to_device(state["hssp"], dev))
        self.tracker.load_state_dict(state["tracker"])
        restore_rng(state["rng"], self._generators())
        self._steps = int(state["env_steps"])
        self._episodes_started = int(state["episodes_started"])
        self._obs = None  # the episode in progress restarts from a fresh reset

    def controller(self) -> Controller:
        return CDHSSRLController(self.sccc, self.hssp, projection=self.flags["projection"],
                                 threshold=self.hp["termination_threshold"], lambda_safe=self.hp["lambda_safe"],
                                 max_option_steps=self.hp["max_option_steps"], action_repeat=self.action_repeat)

    def close(self) -> None:
        self.env.close()


def _to_device(state: Any, device: torch.device) -> Any:
    if isinstance(state, torch.Tensor):
        return state if state.device == device or state.dtype == torch.uint8 else state.to(device)
    if isinstance(state, dict):
        return {k: _to_device(v, device) for k, v in state.items()}
    if isinstance(state, list):
        return [_to_device(v, device) for v in state]
    return state


class CDHSSRLController(Controller):
    """Deterministic CD-HSSRL policy: argmax options under the same termination rule, the
    mean action of ``pi_L``, projected through the same safety layer (unless A3)."""

    def __init__(self, sccc: SCCC, hssp: HSSP | None, *, projection: bool = True, threshold: float = 0.5,
                 lambda_safe: float = 1.0, max_option_steps: int | None = None, action_repeat: int = 1) -> None:
        super().__init__()
        self.sccc, self.hssp = sccc, hssp
        self.safety = SafetyLayer(project=projection, lambda_safe=lambda_safe)
        self.options = OptionTracker(threshold, max_option_steps)
        self.option = -1
        self._fresh = True
        self.action_repeat = int(action_repeat)
        self._held: np.ndarray | None = None
        self._left = 0

    def reset(self, env: Any) -> None:
        super().reset(env)
        want = "agent" if self.hssp is not None else "auto"
        if self.mode_control != want:
            raise ValueError(f"env: this policy needs mode_control={want!r}, the env has {self.mode_control!r}")
        if self.hssp is not None:
            self.options.reset(self.env)
        self._fresh = True
        self._held, self._left = None, 0

    def act(self, obs: np.ndarray) -> Any:
        if self.env is None:
            raise RuntimeError("controller: call reset(env) before act(obs)")
        new_option = False
        if self.hssp is not None:
            probs = self.hssp.probs(obs)
            if self._fresh:
                self.option = int(np.argmax(probs))
                new_option = True
            elif self.options.step(self.env, probs, self.option) is not None:
                self.option = int(np.argmax(probs))
                new_option = True
        self._fresh = False
        # the command is held for action_repeat steps (as in training), re-decided at a new option
        if self._held is None or self._left <= 0 or new_option:
            self._held = self.sccc.act(obs, max(self.option, 0), deterministic=True)
            self._left = self.action_repeat
        self._left -= 1
        a = self._held
        cmd = self.safety.project(self.env, a).astype(np.float32)
        return {"mode": self.option, "command": cmd} if self.hssp is not None else cmd


def _make(name: str) -> type[CDHSSRL]:
    if name == "cdhssrl":
        return CDHSSRL
    cls = type(f"CDHSSRL_{name}", (CDHSSRL,), {"ablation": name, "__doc__": f"CD-HSSRL ablation {name}."})
    return cls


METHOD_CLASSES: dict[str, type[CDHSSRL]] = {}
for _name in ABLATIONS:
    METHOD_CLASSES[_name] = register_method(_name, _make(_name), overwrite=True)
