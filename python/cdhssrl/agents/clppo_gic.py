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
from ..rl.recurrent_ppo import RecurrentActorCritic
from .flat import FlatConfig
from .recurrent_flat import RecurrentPPOAgent, RecurrentPPOConfig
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
class CLPPOGICConfig(RecurrentPPOConfig):
    """RecurrentPPOConfig (PPO, LSTM and heads) plus the lidar CNN and the compensator.

    Network: ``cnn_channels`` (one ``Conv1d`` each, ``cnn_kernel``, ``cnn_stride``,
    circular padding), ``cnn_out`` features. Compensator: ``kp_speed``, ``ki_speed``,
    ``kp_heading``, ``ki_heading`` (``ki`` per second), ``anti_windup``, ``aw_gain``
    (back-calculation, per second), ``z_max``, ``carrot_index``, ``control_dt`` (the
    environment's 20 Hz step).
    """

    cnn_channels: tuple[int, ...] = (8, 16)
    cnn_kernel: int = 5
    cnn_stride: int = 2
    cnn_out: int = 32
    lstm_hidden: int = 64
    batch_seqs: int = 32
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
        for k in ("cnn_kernel", "cnn_stride", "cnn_out"):
            if getattr(self, k) < 1:
                raise ValueError(f"{w}.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        if not self.cnn_channels or any(h < 1 for h in self.cnn_channels):
            raise ValueError(f"{w}.cnn_channels: expected a non-empty list of positive integers, "
                             f"got {self.cnn_channels!r}")
        for k in ("control_dt", "z_max"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{w}.{k}: expected a positive value, got {getattr(self, k)!r}")
        for k in ("kp_speed", "ki_speed", "kp_heading", "ki_heading", "aw_gain"):
            if getattr(self, k) < 0:
                raise ValueError(f"{w}.{k}: expected a value >= 0, got {getattr(self, k)!r}")
        if self.anti_windup not in ANTI_WINDUP:
            raise ValueError(f"{w}.anti_windup: expected one of {', '.join(ANTI_WINDUP)}, got {self.anti_windup!r}")
        if self.carrot_index not in (0, 1, 2):
            raise ValueError(f"{w}.carrot_index: expected 0, 1 or 2 (the carrots 1, 2.5, 5 m ahead), "
                             f"got {self.carrot_index!r}")


class CLPPOGIC(RecurrentPPOAgent):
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
        model = RecurrentActorCritic(self.in_dim, act_dim=2, lstm_hidden=hp.lstm_hidden,
                                     hidden=tuple(hp.head_hidden), encoder=enc,
                                     log_std_init=hp.log_std_init, generator=gen)
        self.setup_ppo(model, self.in_dim, self.rng)
        self.comp = self.make_compensator(self.n)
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

    # ------------------------------------------------------------------ collection hooks
    def net_input(self, obs: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        return self.policy_input(obs, self.comp.z if idx is None else self.comp.z[idx])

    def executed(self, obs: np.ndarray, a: np.ndarray) -> np.ndarray:
        err = self.errors(obs, a)
        cmd = self.comp.command(a, err)
        self._err_w = 0.99 * self._err_w + 0.01 * np.abs(err).mean(0)
        self._sat_w = 0.99 * self._sat_w + 0.01 * self.comp.last_saturated.mean(0)
        return cmd

    def on_reset(self, obs: np.ndarray, infos: Mapping[str, Any]) -> None:
        self.comp.reset()
        super().on_reset(obs, infos)

    def on_episode_ends(self, done: np.ndarray) -> None:
        self.comp.reset(done)  # a new episode starts with a zero integral

    def extra_stats(self) -> dict[str, float]:
        return {"err_speed": float(self._err_w[0]), "err_heading": float(self._err_w[1]),
                "sat_speed": float(self._sat_w[0]), "sat_heading": float(self._sat_w[1])}

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        o = self.check_obs(obs)[None]
        H = self.model.state_shape
        if state is None:  # an episode's first step
            h = c = torch.zeros(H[0], 1, H[1], device=self.device)
            z, start = np.zeros((1, 2)), 1.0
        else:
            try:
                h, c, z = state
                z = np.asarray(z, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError("state: expected None or the (h, c, z) returned by predict") from exc
            if z.shape != (1, 2):
                raise ValueError(f"state: expected z of shape (1, 2), got {z.shape}")
            h, c = self.check_lstm_state(h, c)
            start = 0.0
        x = self.policy_input(o, z)
        a, _, _, (h2, c2) = self.model.step(self._t(x), (h, c), self._t([start]),
                                            deterministic=deterministic, generator=self.sample_gen)
        a_np = a.cpu().numpy()
        comp = self.make_compensator(1)
        comp.z[:] = z
        cmd = comp.command(a_np, self.errors(o, a_np))
        return cmd[0], (h2.cpu().numpy(), c2.cpu().numpy(), comp.z.copy())


register_agent("clppo_gic", CLPPOGIC, overwrite=True)
