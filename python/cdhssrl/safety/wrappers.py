"""Gymnasium wrappers: act through the safety projection, shape the reward by risk.

- :class:`SafetyProjection`: every action's command ``(v, omega)`` is projected onto the
  safe set of the current state (rows from :class:`ConstraintBuilder`, projection by
  :class:`SafetyProjector`) before the environment executes it. Works for
  ``mode_control="auto"`` (Box actions) and ``"agent"`` (Dict actions: the command is
  projected, the mode passes through), so any agent, stable-baselines3's included, can
  act through it. ``info["safety"]`` holds the record: raw and safe command, status,
  whether the raw command was already safe, the kinds of the active rows, the slack.
- :class:`RiskShaping`: ``reward - risk_coef * P(collision or grounding | s, a)`` with the
  risk model of :mod:`cdhssrl.safety.risk` (``P`` per step: the 2 s horizon's probability
  spread over its 40 steps, :meth:`RiskModel.step_probability_from`), ``a`` the command
  the agent chose (the raw
  command when SafetyProjection is inside, ``RiskShaping(SafetyProjection(env))``, so an
  agent cannot lean on the projection without paying for it; the executed command when
  it is outside, ``SafetyProjection(RiskShaping(env))``). ``info["risk"]`` and
  ``info["task_reward"]`` are added.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from .. import _core
from .constraints import ConstraintBuilder
from .kinds import KINDS
from .projection import STATUSES, ProjectionRecord, SafetyProjector
from .risk import OnlineRiskClassifier, RiskModel

__all__ = ["RiskShaping", "SafetyProjection", "SafetyProjectionVec"]


def _command_of(action: Any) -> tuple[np.ndarray, Any]:
    if isinstance(action, dict):
        if "command" not in action:
            raise ValueError("action: expected a dict with keys 'mode' and 'command'")
        return np.asarray(action["command"], dtype=np.float64), action.get("mode")
    return np.asarray(action, dtype=np.float64), None


class SafetyProjection(gym.Wrapper):
    """Projects each command onto the safe set before the environment executes it.

    Args:
        env: a cdhssrl navigation environment (or a wrapper of one).
        builder: the constraint builder (default: default :class:`SafetyParams`).
        lambda_safe: the slack penalty of the relaxed projection (the paper's safety
            projection penalty; Table 7 studies 0.1 to 2.0), > 0.
        **projector_kwargs: further :class:`SafetyProjector` arguments.
    """

    def __init__(self, env: gym.Env, builder: ConstraintBuilder | None = None, *, lambda_safe: float = 1.0,
                 **projector_kwargs: Any) -> None:
        super().__init__(env)
        self.builder = builder if builder is not None else ConstraintBuilder()
        lo, hi = self.builder.box()
        self.projector = SafetyProjector(max_rows=self.builder.max_rows, lambda_safe=lambda_safe, lo=lo, hi=hi,
                                         **projector_kwargs)
        m = self.builder.max_rows
        self._A = np.zeros((m, 2))
        self._b = np.zeros(m)
        self._kind = np.zeros(m, dtype=np.uint8)
        self.counts: dict[str, int] = {}
        self._last: Any = None
        self._base = env.unwrapped
        self._core_seen: Any = None
        self._cons: Any = None

    @property
    def last_record(self) -> Any:
        """The :class:`ProjectionRecord` of the last step (built on first access)."""
        if isinstance(self._last, _NativeStep):
            self._last = self._last.record(self.projector)
        return self._last

    @last_record.setter
    def last_record(self, rec: Any) -> None:
        self._last = rec

    def _project_native(self, cmd: np.ndarray) -> tuple[np.ndarray, str, list, float, Any]:
        """Rows and projection in one native call: (a_safe, status, active kinds, max slack,
        step handle); a broken state raises ValueError("state: ...") (the caller falls back)."""
        core = getattr(self._base, "_core", None)
        if core is None:
            raise RuntimeError("env: call env.reset() before building safety rows")
        if core is not self._core_seen:  # a new world gets a new core: a new native builder
            self._cons = self.builder.native(core)
            self._core_seen = core
        s0, s1, st, kinds, max_slack, ep = _core.safety.project_env(
            self._cons, core, self.projector._native, float(cmd[0]), float(cmd[1]))
        name = STATUSES[st]
        self.projector.counters[name] += 1
        return np.array((s0, s1)), name, kinds, max_slack, _NativeStep(ep)

    def project(self, command: np.ndarray) -> tuple[np.ndarray, Any]:
        """The safe command for the current state and its projection record.

        A non-finite robot state (a broken simulation or sensor: the world's fault) gives
        the fallback command with status ``fallback`` and reason ``invalid_state``; a
        non-finite command is the caller's and raises ValueError.
        """
        if self.projector.backend == "native":
            a = np.asarray(command, dtype=np.float64)
            if a.shape != (2,) or not np.isfinite(a).all():
                raise ValueError(f"a_raw: expected a finite (2,) command, got {command!r}")
            try:
                a_safe, _, _, _, step = self._project_native(a)
            except ValueError as e:
                if not str(e).startswith("state:"):
                    raise
                return self._invalid_state(a)
            return a_safe, step.record(self.projector)
        try:
            m = self.builder.rows_into(self.env, self._A, self._b, self._kind)
        except ValueError as e:
            if not str(e).startswith("state:"):
                raise
            a = np.asarray(command, dtype=np.float64)
            if a.shape != (2,) or not np.isfinite(a).all():
                raise ValueError(f"a_raw: expected a finite (2,) command, got {command!r}") from None
            return self._invalid_state(a)
        a_safe, rec = self.projector.project(command, self._A[:m], self._b[:m], kinds=self._kind[:m],
                                             soft=self.builder.soft_weights(self._kind[:m]))
        return a_safe, rec

    def _invalid_state(self, a: np.ndarray) -> tuple[np.ndarray, ProjectionRecord]:
        self.projector.counters["fallback"] += 1
        out = np.clip(self.projector.fallback, self.projector.lo, self.projector.hi)
        return out, ProjectionRecord(status="fallback", was_safe=False, a_raw=a, a_safe=out.copy(),
                                     active=np.zeros(0, dtype=bool), active_kinds=(), slack=np.zeros(0),
                                     max_violation=0.0, box_active=np.zeros(2, dtype=bool),
                                     solve_time_us=0.0, iterations=0, reason="invalid_state")

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        cmd, mode = _command_of(action)
        if cmd.shape != (2,):
            raise ValueError(f"action: expected a (2,) command (v, omega), got shape {cmd.shape}")
        if self.projector.backend == "native":
            if not (math.isfinite(cmd[0]) and math.isfinite(cmd[1])):
                raise ValueError(f"a_raw: expected a finite (2,) command, got {action!r}")
            try:
                a_safe, status, kinds, max_slack, step = self._project_native(cmd)
                self._last = step
            except ValueError as e:
                if not str(e).startswith("state:"):
                    raise
                a_safe, rec = self._invalid_state(cmd)
                self._last = rec
                status, kinds, max_slack = rec.status, [], 0.0
        else:
            a_safe, rec = self.project(cmd)
            self._last = rec
            status, kinds, max_slack = rec.status, list(rec.active_kinds), \
                (float(np.max(rec.slack)) if len(rec.slack) else 0.0)
        self.counts[status] = self.counts.get(status, 0) + 1
        out = a_safe.astype(np.float32)
        act = {"mode": mode, "command": out} if mode is not None else out
        obs, reward, terminated, truncated, info = self.env.step(act)
        c0 = min(max(float(cmd[0]), -1.0), 1.0)
        c1 = min(max(float(cmd[1]), -1.0), 1.0)
        info["safety"] = {
            "a_raw": cmd.copy(), "a_safe": a_safe, "status": status, "was_safe": status == "feasible",
            "active_kinds": kinds, "max_slack": max_slack,
            "correction": math.hypot(float(a_safe[0]) - c0, float(a_safe[1]) - c1),
        }
        return obs, reward, terminated, truncated, info


class _NativeStep:
    """A native projection step's result, turned into a :class:`ProjectionRecord` on demand."""

    __slots__ = ("ep",)

    def __init__(self, ep: Any) -> None:
        self.ep = ep

    def record(self, projector: SafetyProjector) -> ProjectionRecord:
        ep = self.ep
        A, b, kind, soft = ep.A, ep.b, ep.kind, ep.soft
        a, out, st = ep.a_raw, ep.a_safe, int(ep.status)
        if st == 0:
            r = np.where(soft > 0.0, -np.inf, A @ a - b) if len(b) else np.zeros(0)
            return ProjectionRecord(
                status="feasible", was_safe=True, a_raw=a, a_safe=out, active=np.zeros(len(b), dtype=bool),
                active_kinds=(), slack=np.zeros(len(b)), max_violation=max(0.0, float(r.max())) if len(b) else 0.0,
                box_active=np.zeros(2, dtype=bool), solve_time_us=0.0, iterations=0)
        return projector._make_record(st, False, a, out, A, b, None, kind, projector.lo, projector.hi,
                                      float(ep.solve_time_us), int(ep.iterations), ep.reason, soft)


class RiskShaping(gym.Wrapper):
    """``reward - risk_coef * P(collision or grounding | s, a)``.

    Args:
        env: a navigation environment (wrapped or not; may contain :class:`SafetyProjection`).
        risk_coef: the penalty weight (the paper's kappa in Eq. 19, default 1.0), >= 0.
        model: a :class:`RiskModel` (default: the analytic estimate), or an
            :class:`OnlineRiskClassifier`, which is then fed every step's outcome.
    """

    def __init__(self, env: gym.Env, risk_coef: float = 1.0,
                 model: RiskModel | OnlineRiskClassifier | None = None) -> None:
        super().__init__(env)
        if isinstance(risk_coef, bool) or not isinstance(risk_coef, (int, float)) or not math.isfinite(risk_coef) \
                or risk_coef < 0:
            raise ValueError(f"risk_coef: expected a finite number >= 0, got {risk_coef!r}")
        self.risk_coef = float(risk_coef)
        self.model = model if model is not None else RiskModel()

    def _model(self) -> RiskModel:
        return self.model.model if isinstance(self.model, OnlineRiskClassifier) else self.model

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        cmd, _ = _command_of(action)
        if cmd.shape != (2,) or not np.isfinite(cmd).all():
            raise ValueError(f"action: expected a finite (2,) command (v, omega), got {cmd!r}")
        pred = self._model().features(self.env, np.clip(cmd, -1.0, 1.0))
        obs, reward, terminated, truncated, info = self.env.step(action)
        p = float(self._model().step_probability_from(pred)[0])
        if isinstance(self.model, OnlineRiskClassifier):
            self.model.record(pred[0], bool(info.get("collision", False) or info.get("grounding", False)))
            if terminated or truncated:
                self.model.end_episode()
        info["risk"] = p
        info["task_reward"] = float(reward)
        return obs, float(reward) - self.risk_coef * p, terminated, truncated, info


def kind_names(codes: np.ndarray) -> list[str]:
    """Kind names of row codes."""
    return [KINDS[int(c)] for c in np.asarray(codes).reshape(-1)]


class SafetyProjectionVec(gym.vector.VectorWrapper):
    """:class:`SafetyProjection` for :class:`cdhssrl.envs.BatchVecEnv`: the rows of all N
    members are built in one native call (GIL released) and projected by one
    :class:`BatchProjector` (N persistent OSQP problems behind a vectorised feasibility
    check). ``infos["safety_status"]`` holds the status code per member
    (:data:`cdhssrl.safety.STATUSES`) and ``infos["safety_correction"]`` |a_safe - a_raw|,
    ``infos["safety_a_safe"]`` the executed commands ``(N, 2)``.

    Args:
        rows_kept: also report the ``rows_kept`` hard rows nearest to binding (smallest
            ``b_i / |A_i|``) of each member's pre-step state as ``infos["safety_rows"]``
            ``(N, rows_kept, 3)`` float32 ``(A_i0, A_i1, b_i)``, unused rows ``(0, 0, 1)``
            (always satisfied): what an agent needs to differentiate through the
            projection (:func:`cdhssrl.safety.project_torch`). 0 (default): not reported.
        enabled: False passes the raw commands through unprojected (clipped to the box)
            while still reporting rows and risk (ablation A3, no projection).
        risk: a :class:`RiskModel`: also report ``infos["risk"]``, the per-step
            P(collision or grounding | s, a_raw) of each member's raw command
            (:meth:`RiskModel.step_probability_from`) at the pre-step state.
    """

    def __init__(self, env: Any, builder: ConstraintBuilder | None = None, *, lambda_safe: float = 1.0,
                 rows_kept: int = 0, risk: RiskModel | None = None, enabled: bool = True,
                 **projector_kwargs: Any) -> None:
        from ..envs.vector import BatchVecEnv
        from .projection import BatchProjector

        if not isinstance(getattr(env, "unwrapped", env), BatchVecEnv):
            raise TypeError(f"env: expected a cdhssrl BatchVecEnv (make_vec), got {type(env).__name__}")
        super().__init__(env)
        self.builder = builder if builder is not None else ConstraintBuilder()
        lo, hi = self.builder.box()
        n, m = self.num_envs, self.builder.max_rows
        self.projector = BatchProjector(n, max_rows=m, lambda_safe=lambda_safe, lo=lo, hi=hi, **projector_kwargs)
        self._A = np.zeros((n, m, 2))
        self._b = np.zeros((n, m))
        self._kind = np.zeros((n, m), dtype=np.uint8)
        self._count = np.zeros(n, dtype=np.int32)
        self._soft = np.zeros((n, m))
        self._builders = [ConstraintBuilder(self.builder.params) for _ in range(n)]
        if isinstance(rows_kept, bool) or not isinstance(rows_kept, int) or not 0 <= rows_kept <= m:
            raise ValueError(f"rows_kept: expected an integer in [0, {m}], got {rows_kept!r}")
        if risk is not None and not isinstance(risk, RiskModel):
            raise TypeError(f"risk: expected a RiskModel or None, got {type(risk).__name__}")
        self.rows_kept = int(rows_kept)
        self.risk_model = risk
        self.enabled = bool(enabled)
        self._cores: list[Any] = [None] * n
        self._natives: list[Any] = [None] * n

    def _members(self) -> tuple[list[Any], list[Any]]:
        cores = [e._core for e in self.env.unwrapped.envs]
        for i, c in enumerate(cores):  # a new world gets a new core: a new native builder
            if c is not self._cores[i]:
                self._natives[i] = self._builders[i].native(c)
                self._cores[i] = c
        return cores, self._natives

    def _project_native(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list]:
        n = self.num_envs
        if a.shape != (n, 2):
            raise ValueError(f"a_raw: expected shape ({n}, 2), got {a.shape}")
        cores, natives = self._members()
        out, status, iters, times, reasons = self.projector._native.build_and_project(
            natives, cores, a, self._A, self._b, self._kind, self._count, self._soft)
        cnt = np.bincount(status, minlength=4)
        for st in range(4):
            if cnt[st]:
                self.projector.counters[STATUSES[st]] += int(cnt[st])
        return out, status, iters, times, reasons

    def project(self, actions: np.ndarray) -> tuple[np.ndarray, Any]:
        """Safe commands for the members' current states and the batch record.

        Native backend: rows and projections of all members in one call on a thread pool
        (GIL released); a member with a non-finite state gets the fallback command
        (status fallback, reason ``invalid_state``)."""
        if self.projector.backend == "native":
            a = np.asarray(actions, dtype=np.float64)
            out, status, iters, times, reasons = self._project_native(a)
            used = np.arange(self._A.shape[1])[None, :] < self._count[:, None]
            finite = np.isfinite(self._A).all(axis=2) & np.isfinite(self._b)
            lo, hi = self.projector.lo, self.projector.hi
            soft = np.where(used, self._soft, 0.0)
            return self.projector._records(a, self._A, self._b, used, finite, self._kind, lo, hi, out, status,
                                           status == 0, iters, times, reasons, "arrays", soft)
        cores, natives = self._members()
        _core.safety.build_many(natives, cores, self._A, self._b, self._kind, self._count)
        used = np.arange(self._A.shape[1])[None, :] < self._count[:, None]
        soft = np.where(used, self.builder.soft_weights(self._kind), 0.0)
        return self.projector.project(actions, self._A, self._b, counts=self._count, kinds=self._kind,
                                      records="arrays", soft=soft)

    def kept_rows(self) -> np.ndarray:
        """The ``rows_kept`` hard rows nearest to binding of the last :meth:`project` call,
        ``(N, rows_kept, 3)`` float32 (see the class docstring)."""
        n, k = self.num_envs, self.rows_kept
        out = np.zeros((n, k, 3), dtype=np.float32)
        out[:, :, 2] = 1.0
        if k == 0:
            return out
        m = self._A.shape[1]
        # hard rows only: a soft row (the give-way rule) constrains nothing, and the
        # differentiable projection the rows feed (project_torch) takes rows as hard
        used = (np.arange(m)[None, :] < self._count[:, None]) & ~(self.builder.soft_weights(self._kind) > 0.0)
        norm = np.maximum(np.linalg.norm(self._A, axis=2), 1e-12)
        margin = np.where(used, self._b / norm, np.inf)
        order = np.argsort(margin, axis=1, kind="stable")[:, :k]
        rows = np.take_along_axis(np.concatenate([self._A, self._b[:, :, None]], axis=2), order[:, :, None], axis=1)
        ok = np.take_along_axis(used, order, axis=1)
        out[ok] = rows[ok]
        return out

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict]:
        mode = None
        if isinstance(actions, dict):
            if set(actions) != {"mode", "command"}:
                raise ValueError("actions: expected a dict with keys 'mode' and 'command'")
            mode, actions = actions["mode"], actions["command"]
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 2) or not np.isfinite(a).all():
            raise ValueError(f"actions: expected finite commands of shape ({self.num_envs}, 2), got {a.shape}")
        if not self.enabled:
            a_safe, status = np.clip(a, -1.0, 1.0), np.zeros(self.num_envs, dtype=np.int64)
        elif self.projector.backend == "native":
            a_safe, status, _, _, _ = self._project_native(a)
        else:
            a_safe, rec = self.project(a)
            status = np.asarray(rec.status)
        rows = self.kept_rows() if self.rows_kept and self.enabled else None
        risk = None
        if self.risk_model is not None:
            base = self.env.unwrapped
            pred = np.concatenate([b.predict(e, np.clip(a[i], -1.0, 1.0))
                                   for i, (b, e) in enumerate(zip(self._builders, base.envs))])
            risk = self.risk_model.step_probability_from(pred)
        obs, rewards, terminated, truncated, infos = self.env.step(
            a_safe if mode is None else {"mode": mode, "command": a_safe})
        infos["safety_status"] = status
        d = a_safe - np.clip(a, -1.0, 1.0)
        infos["safety_correction"] = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        infos["safety_a_safe"] = a_safe
        if rows is not None:
            infos["safety_rows"] = rows
        if risk is not None:
            infos["risk"] = risk
        return obs, rewards, terminated, truncated, infos
