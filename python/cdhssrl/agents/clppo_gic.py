"""CLPPO-GIC: a CNN over the lidar, then an LSTM, then PPO, plus an integral compensator
on the heading and speed errors with anti-windup (``clppo_gic``).

Reading (REFERENCE.md: "CNN, then LSTM, then PPO, plus an integral compensator on
heading and speed error with anti-windup"; the paper was not found, the closest analogue
is PPO-IDC, Nonlinear Dynamics 2025; docs/baselines.md):

- **Network.** ``LidarCNN1d`` (circular 1-D convolutions) over the lidar sectors of the
  observation, the other entries passed through (``SplitEncoder``), then one LSTM shared by
  a Gaussian policy head and a value head (``RecurrentActorCritic``); recurrent PPO on
  chunks of ``seq_len`` steps (``recurrent_ppo_update``, truncated BPTT from the stored
  first state of each chunk).
- **Errors, from the observation only** (``env.unwrapped.obs_layout``):
  heading error ``e_psi = atan2(y_k, x_k) / pi`` in ``[-1, 1]``, the bearing of the plan's
  carrot point ``k`` (``carrot_index``: 0, 1, 2 for 1, 2.5 and 5 m ahead of the robot's
  projection on the plan, body frame; positive = to the left, where a positive omega
  turns), i.e. line-of-sight guidance on the plan; speed error
  ``e_v = clip(a_v, -1, 1) - u``, the speed the policy commands minus the measured surge
  speed ``u`` (``body_velocity[0]``, both in units of ``v_max``), so the policy's ``a_v``
  is a speed set-point that the compensator tracks against drag, current and slope.
- **Compensator** (per member, two channels ``j`` in (v, omega)):
  ``raw_j = a_j + kp_j e_j + z_j``, the executed command ``sat_j = clip(raw_j, -1, 1)``;
  the integral term ``z_j`` (command units, the gain folded in) is zero at an episode's
  first step and then ``z_j <- clip(z_j + dt (ki_j e_j + aw_j), -z_max, z_max)`` after the
  command, with the anti-windup term ``aw_j``:

  - ``conditional`` (clamping): the integration is skipped (``aw_j = -ki_j e_j``) while the
    command is saturated and the error would drive it further into saturation
    (``raw_j > 1`` and ``ki_j e_j > 0``, or ``raw_j < -1`` and ``ki_j e_j < 0``);
  - ``back_calculation`` (Astrom & Hagglund, *Advanced PID Control*, 2006, sec. 3.5):
    ``aw_j = kb (sat_j - raw_j)``, which bleeds the integral off while saturated (on the
    channels with ``ki_j > 0``; a channel without an integrator keeps ``z_j = 0``).

  All gains zero: ``sat = clip(a)``, the plain PPO command.
- **What PPO learns on.** The Gaussian is over the policy's own output ``a``; its input is
  the observation plus the integrator state ``z`` (two values), so the closed loop is a
  function of what the policy sees. For ``|a_v| < 1`` the executed pre-clip command
  ``raw = (a_v + kp_v (a_v - u) + z_v, a_w + kp_w e_psi + z_w)`` is affine in ``a`` (the
  errors' other terms and ``z`` do not depend on it) with the constant Jacobian
  ``diag(1 + kp_v, 1)``: the PPO ratio over ``a`` equals the ratio over the executed
  (pre-clip) command, so PPO learns on the executed action (the clip is the
  environment's, as for any Box PPO).

The policy's ``state`` (``predict``): ``(h, c, z)``, the LSTM state and the integrator;
``None`` at an episode's first step.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch

from ..rl import make_generator
from ..rl.encoders import LidarCNN1d, SplitEncoder
from ..rl.recurrent_ppo import RecurrentActorCritic, RecurrentRolloutBuffer, recurrent_ppo_update
from .base import in_range
from .collection import StepBatch
from .flat import FlatAgent, FlatConfig
from .registry import register_agent

__all__ = ["ANTI_WINDUP", "CLPPOGIC", "CLPPOGICConfig", "IntegralCompensator", "tracking_errors"]

#: The anti-windup schemes of :class:`IntegralCompensator`.
ANTI_WINDUP = ("conditional", "back_calculation")


def tracking_errors(obs: np.ndarray, a: np.ndarray, layout: Mapping[str, slice], carrot_index: int
                    ) -> np.ndarray:
    """``(N, 2)`` errors ``(e_v, e_psi)`` of observations ``(N, O)`` and policy actions
    ``(N, 2)`` (module docstring): ``e_v = clip(a_v, -1, 1) - u``, ``e_psi = atan2(y_k, x_k) / pi``."""
    obs = np.asarray(obs, dtype=np.float64)
    car = obs[:, layout["carrots"]]
    x, y = car[:, 2 * carrot_index], car[:, 2 * carrot_index + 1]
    u = obs[:, layout["body_velocity"].start]
    e_v = np.clip(np.asarray(a, dtype=np.float64)[:, 0], -1.0, 1.0) - u
    e_psi = np.arctan2(y, x) / math.pi  # atan2(0, 0) = 0: no carrot, no error
    return np.stack([e_v, e_psi], 1)


class IntegralCompensator:
    """The PI-like correction with anti-windup of ``n`` members (module docstring).

    Args:
        n: members.
        kp, ki: ``(k_v, k_omega)`` proportional gains and integral gains (per second).
        dt: the control step (s).
        anti_windup: ``conditional`` or ``back_calculation``.
        kb: the back-calculation gain (per second).
        z_max: the bound on the integral terms (command units).

    ``z`` ``(n, 2)`` holds the integral terms (v, omega) in command units.
    """

    def __init__(self, n: int, kp: tuple[float, float], ki: tuple[float, float], dt: float,
                 anti_windup: str = "conditional", kb: float = 1.0, z_max: float = 1.0) -> None:
        if anti_windup not in ANTI_WINDUP:
            raise ValueError(f"anti_windup: expected one of {ANTI_WINDUP}, got {anti_windup!r}")
        self.n = int(n)
        self.kp = np.asarray(kp, dtype=np.float64).reshape(2)
        self.ki = np.asarray(ki, dtype=np.float64).reshape(2)
        self.dt, self.kb, self.z_max = float(dt), float(kb), float(z_max)
        self.anti_windup = anti_windup
        self.z = np.zeros((self.n, 2))
        self.last_saturated = np.zeros((self.n, 2), dtype=bool)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Zeroes the integral terms of the members in ``mask`` (all when None)."""
        if mask is None:
            self.z[:] = 0.0
        else:
            self.z[np.asarray(mask, dtype=bool)] = 0.0

    def command(self, a: np.ndarray, err: np.ndarray) -> np.ndarray:
        """The executed commands ``(n, 2)`` of policy actions ``a (n, 2)`` and errors
        ``err (n, 2)`` (``e_v``, ``e_psi``); then integrates (with anti-windup)."""
        a = np.asarray(a, dtype=np.float64)
        err = np.asarray(err, dtype=np.float64)
        raw = a + self.kp * err + self.z
        sat = np.clip(raw, -1.0, 1.0)
        inc = self.ki * err
        if self.anti_windup == "conditional":
            wind = ((raw > 1.0) & (inc > 0)) | ((raw < -1.0) & (inc < 0))
            inc = np.where(wind, 0.0, inc)
        else:  # only where there is an integrator (ki > 0): no integral term without one
            inc = np.where(self.ki > 0, inc + self.kb * (sat - raw), 0.0)
        self.z = np.clip(self.z + self.dt * inc, -self.z_max, self.z_max)
        self.last_saturated = raw != sat
        return sat.astype(np.float32)


@dataclasses.dataclass
class CLPPOGICConfig(FlatConfig):
    """FlatConfig plus the network, recurrent PPO and compensator settings.

    Network: ``cnn_channels`` (one ``Conv1d`` each, ``cnn_kernel``, ``cnn_stride``,
    circular padding), ``cnn_out`` features, ``lstm_hidden``, ``head_hidden`` (both heads),
    ``log_std_init``. PPO: ``n_steps`` per member and rollout (``seq_len`` divides it),
    ``batch_seqs`` chunks per minibatch, ``n_epochs``, ``lr``, ``clip_range``, ``ent_coef``,
    ``vf_coef``, ``gae_lambda``, ``max_grad_norm``, ``target_kl`` (None: no early stop).
    Compensator: ``kp_speed``, ``ki_speed``, ``kp_heading``, ``ki_heading`` (``ki`` per
    second), ``anti_windup``, ``aw_gain`` (back-calculation, per second), ``z_max``,
    ``carrot_index``, ``control_dt`` (the environment's 20 Hz step).
    """

    cnn_channels: tuple[int, ...] = (8, 16)
    cnn_kernel: int = 5
    cnn_stride: int = 2
    cnn_out: int = 32
    lstm_hidden: int = 64
    head_hidden: tuple[int, ...] = (64,)
    log_std_init: float = -0.5
    n_steps: int = 128
    seq_len: int = 16
    batch_seqs: int = 32
    n_epochs: int = 10
    lr: float = 3e-4
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    gae_lambda: float = 0.95
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    kp_speed: float = 0.5
    ki_speed: float = 0.5
    kp_heading: float = 1.0
    ki_heading: float = 0.1
    anti_windup: str = "conditional"
    aw_gain: float = 2.0
    z_max: float = 1.0
    carrot_index: int = 1
    control_dt: float = 0.05

    def check(self) -> None:
        super().check()
        w = "agent"
        for k in ("cnn_kernel", "cnn_stride", "cnn_out", "lstm_hidden", "n_steps", "seq_len", "batch_seqs",
                  "n_epochs"):
            if getattr(self, k) < 1:
                raise ValueError(f"{w}.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        for k in ("cnn_channels", "head_hidden"):
            v = getattr(self, k)
            if not v or any(h < 1 for h in v):
                raise ValueError(f"{w}.{k}: expected a non-empty list of positive integers, got {v!r}")
        if self.n_steps % self.seq_len:
            raise ValueError(f"{w}.seq_len: {self.seq_len} does not divide n_steps {self.n_steps}")
        chunks = self.num_envs * self.n_steps // self.seq_len
        if self.batch_seqs > chunks:
            raise ValueError(f"{w}.batch_seqs: {self.batch_seqs} exceeds the rollout's {chunks} chunks "
                             f"(num_envs x n_steps / seq_len)")
        for k in ("lr", "clip_range", "max_grad_norm", "control_dt", "z_max"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{w}.{k}: expected a positive value, got {getattr(self, k)!r}")
        for k in ("ent_coef", "vf_coef", "kp_speed", "ki_speed", "kp_heading", "ki_heading", "aw_gain"):
            if getattr(self, k) < 0:
                raise ValueError(f"{w}.{k}: expected a value >= 0, got {getattr(self, k)!r}")
        in_range(w, "gae_lambda", self.gae_lambda, 0.0, 1.0)
        if self.target_kl is not None and not self.target_kl > 0:
            raise ValueError(f"{w}.target_kl: expected null or a positive value, got {self.target_kl!r}")
        if self.anti_windup not in ANTI_WINDUP:
            raise ValueError(f"{w}.anti_windup: expected one of {', '.join(ANTI_WINDUP)}, got {self.anti_windup!r}")
        if self.carrot_index not in (0, 1, 2):
            raise ValueError(f"{w}.carrot_index: expected 0, 1 or 2 (the carrots 1, 2.5, 5 m ahead), "
                             f"got {self.carrot_index!r}")


_STATS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction")


class CLPPOGIC(FlatAgent):
    """CLPPO-GIC on the flat scaffolding (module docstring)."""

    config_cls: ClassVar[type[FlatConfig]] = CLPPOGICConfig
    supported_actions: ClassVar[tuple[str, ...]] = ("box",)

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        hp = self.hp
        for k in ("lidar", "body_velocity", "carrots"):
            if k not in self.obs_layout:
                raise ValueError(f"env: clppo_gic needs the observation's {k!r} entries "
                                 f"(obs_layout has {sorted(self.obs_layout)})")
        lidar = self.obs_layout["lidar"]
        self.in_dim = self.obs_dim + 2  # the observation and the integrator state z
        gen = make_generator(self.seed + 41)
        cnn = LidarCNN1d(lidar.stop - lidar.start, 1, channels=tuple(hp.cnn_channels), kernel_size=hp.cnn_kernel,
                         stride=hp.cnn_stride, out_dim=hp.cnn_out, generator=gen)
        enc = SplitEncoder(self.in_dim, (lidar.start, lidar.stop), cnn)
        self.model = RecurrentActorCritic(self.in_dim, act_dim=2, lstm_hidden=hp.lstm_hidden,
                                          hidden=tuple(hp.head_hidden), encoder=enc,
                                          log_std_init=hp.log_std_init, generator=gen).to(device)
        self.opt = torch.optim.Adam(self.model.parameters(), lr=hp.lr, eps=1e-5)
        self.sample_gen = make_generator(self.seed + 43, device)
        self.buffer = RecurrentRolloutBuffer(hp.n_steps, self.n, self.in_dim, (2,),
                                             state_shape=self.model.state_shape, gamma=hp.gamma,
                                             gae_lambda=hp.gae_lambda, device=device)
        self.comp = self.make_compensator(self.n)
        self.updates = 0
        self._lstm = self.model.initial_state(self.n, device)
        self._starts = np.ones(self.n, np.float32)
        self._pending: tuple[Any, ...] | None = None
        self._ppo_stats = {k: math.nan for k in _STATS}
        self._err_w = np.zeros(2)
        self._sat_w = np.zeros(2)

    # ------------------------------------------------------------------ the compensator
    def make_compensator(self, n: int) -> IntegralCompensator:
        hp = self.hp
        return IntegralCompensator(n, (hp.kp_speed, hp.kp_heading), (hp.ki_speed, hp.ki_heading), hp.control_dt,
                                   hp.anti_windup, hp.aw_gain, hp.z_max)

    def errors(self, obs: np.ndarray, a: np.ndarray) -> np.ndarray:
        return tracking_errors(obs, a, self.obs_layout, int(self.hp.carrot_index))

    def policy_input(self, obs: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The network's input: the observations ``(N, O)`` and the integral terms ``(N, 2)``."""
        return np.concatenate([np.asarray(obs, dtype=np.float32), np.asarray(z, dtype=np.float32)], 1)

    def _t(self, x: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x), dtype=torch.float32, device=self.device)

    # ------------------------------------------------------------------ collection
    def on_reset(self, obs: np.ndarray, infos: Mapping[str, Any]) -> None:
        self.comp.reset()
        self._lstm = self.model.initial_state(self.n, self.device)
        self._starts = np.ones(self.n, np.float32)
        self.buffer.reset()  # a rollout does not span a reset of all members

    @torch.no_grad()
    def act_batch(self, obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        x = self.policy_input(obs, self.comp.z)
        state = self._lstm
        a, logp, v, new_state = self.model.step(self._t(x), state, self._t(self._starts), generator=self.sample_gen)
        a_np = a.cpu().numpy()
        err = self.errors(obs, a_np)
        cmd = self.comp.command(a_np, err)
        self._err_w = 0.99 * self._err_w + 0.01 * np.abs(err).mean(0)
        self._sat_w = 0.99 * self._sat_w + 0.01 * self.comp.last_saturated.mean(0)
        self._pending = (x, a_np, logp.cpu().numpy(), v.cpu().numpy(), state, self._starts, new_state)
        return cmd

    def observe(self, step: StepBatch) -> dict[str, float]:
        assert self._pending is not None
        x, a, logp, v, state, starts, new_state = self._pending
        done = step.done
        trunc = step.truncated & ~step.terminated
        fv = None
        if trunc.any():  # bootstrap the time limit from the true last observation
            idx = np.flatnonzero(trunc)
            last = self.policy_input(step.real_next[idx], self.comp.z[idx])
            sub = (new_state[0][:, idx], new_state[1][:, idx])
            fv = np.zeros(self.n, np.float32)
            with torch.no_grad():
                fv[idx] = self.model.value(self._t(last), sub,
                                           torch.zeros(len(idx), device=self.device)).cpu().numpy()
        self.buffer.add(x, a, step.reward, done.astype(np.float32), v, logp, truncated=trunc, final_values=fv,
                        episode_starts=starts, state=(state[0].cpu().numpy(), state[1].cpu().numpy()))
        self.comp.reset(done)  # a new episode starts with a zero integral
        self._lstm, self._starts = new_state, done.astype(np.float32)
        if self.buffer.full:
            self._update(step.next_obs)
        out = {f"ppo_{k}": v for k, v in self._ppo_stats.items()}
        out.update({"ppo_updates": float(self.updates), "err_speed": float(self._err_w[0]),
                    "err_heading": float(self._err_w[1]), "sat_speed": float(self._sat_w[0]),
                    "sat_heading": float(self._sat_w[1])})
        return out

    def _update(self, next_obs: np.ndarray) -> None:
        hp = self.hp
        with torch.no_grad():
            last_v = self.model.value(self._t(self.policy_input(next_obs, self.comp.z)), self._lstm,
                                      self._t(self._starts)).cpu().numpy()
        self.buffer.compute_returns_and_advantages(last_v)
        out = recurrent_ppo_update(self.model, self.opt, self.buffer, seq_len=hp.seq_len, batch_seqs=hp.batch_seqs,
                                   clip=hp.clip_range, vf_coef=hp.vf_coef, ent_coef=hp.ent_coef,
                                   max_grad_norm=hp.max_grad_norm, epochs=hp.n_epochs, target_kl=hp.target_kl,
                                   generator=self.rng)
        self.buffer.reset()
        self.updates += 1
        self._ppo_stats = {k: float(out.get(k, math.nan)) for k in _STATS}

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        o = self.check_obs(obs)[None]
        H = self.model.state_shape
        if state is None:  # an episode's first step
            h = np.zeros((H[0], 1, H[1]), np.float32)
            c, z, start = h.copy(), np.zeros((1, 2)), 1.0
        else:
            try:
                h, c, z = (np.asarray(s, dtype=np.float64) for s in state)
            except (TypeError, ValueError) as exc:
                raise ValueError("state: expected None or the (h, c, z) returned by predict") from exc
            if h.shape != (H[0], 1, H[1]) or c.shape != h.shape or z.shape != (1, 2):
                raise ValueError(f"state: expected h, c of shape {(H[0], 1, H[1])} and z of shape (1, 2), "
                                 f"got {h.shape}, {c.shape}, {z.shape}")
            start = 0.0
        x = self.policy_input(o, z)
        a, _, _, (h2, c2) = self.model.step(self._t(x), (self._t(h), self._t(c)), self._t([start]),
                                            deterministic=deterministic, generator=self.sample_gen)
        a_np = a.cpu().numpy()
        comp = self.make_compensator(1)
        comp.z[:] = z
        cmd = comp.command(a_np, self.errors(o, a_np))
        return cmd[0], (h2.cpu().numpy(), c2.cpu().numpy(), comp.z.copy())

    # ------------------------------------------------------------------ state
    def method_state(self) -> dict[str, Any]:
        return {"model": self.model.state_dict(), "opt": self.opt.state_dict(), "updates": self.updates,
                "sample": self.sample_gen.get_state()}

    def load_method_state(self, state: Mapping[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        self.opt.load_state_dict(state["opt"])
        self.updates = int(state["updates"])
        self.sample_gen.set_state(state["sample"])
        self.buffer.reset()  # a partial rollout is not kept across a resume


register_agent("clppo_gic", CLPPOGIC, overwrite=True)
