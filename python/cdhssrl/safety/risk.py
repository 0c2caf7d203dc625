"""The risk model: P(collision or grounding | s, a), the paper's Eq. 19 risk term.

Features (native, :meth:`ConstraintBuilder.predict`): the command ``a`` is held for the
prediction horizon (2 s by default) from the current state, the velocity moving towards
it at the robot's rate limits, and the first hull contact with an obstacle, a vessel or
the map edge (``t_c``) and the first no-go shore or shallows cell under the hull
(``t_g``) are found; with the clearance ``c`` now (hull to the nearest obstacle cell).

- **Analytic estimate** (no fitted parameter): ``P = max(exp(-t_c / tau), exp(-t_g / tau))``
  with ``tau`` = 0.5 s, a reaction time scale: contact now is certain, contact at the end
  of the horizon (2 s) is 1.8 %, no predicted contact is 0.
- **Calibrated model**: logistic regression ``P = sigmoid(w . phi + w0)`` on
  ``phi = (exp(-t_c / tau), exp(-t_g / tau), exp(-c / 0.5 m))``, fitted by
  :meth:`RiskModel.fit` (Newton's method, L2 penalty) on rollouts labelled with whether a
  collision or grounding followed within ``label_window`` steps. Fitted coefficients
  are saved as JSON with the command and data that produced them (``to_json``).
- **Online classifier** (:class:`OnlineRiskClassifier`): the same logistic model refitted
  every ``refit_every`` labelled samples from a ring buffer of the events an environment
  reports during training; labels become known ``label_window`` steps later or at the
  episode's end.

:func:`reliability` measures calibration: binned mean predicted probability against the
observed event frequency, and the expected calibration error (ECE).
"""

from __future__ import annotations

import json
import math
import os
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write_json
from .constraints import ConstraintBuilder

__all__ = ["OnlineRiskClassifier", "RiskModel", "label_events", "reliability"]

_CLEARANCE_SCALE = 0.5  # m


def _phi(pred: np.ndarray, tau: float) -> np.ndarray:
    pred = np.asarray(pred, dtype=np.float64).reshape(-1, 3)
    with np.errstate(over="ignore"):
        fc = np.exp(-pred[:, 0] / tau)
        fg = np.exp(-pred[:, 1] / tau)
    fcl = np.exp(-np.clip(pred[:, 2], 0.0, None) / _CLEARANCE_SCALE)
    return np.column_stack([fc, fg, fcl])


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))


class RiskModel:
    """P(collision or grounding within the label window | s, a).

    Args:
        builder: the :class:`ConstraintBuilder` whose native predictor gives the features
            (default: a new one with default parameters).
        tau: the analytic estimate's time scale (s), > 0.
        coef: ``None`` for the analytic estimate, or 4 logistic coefficients
            ``(w_collision, w_grounding, w_clearance, bias)`` from :meth:`fit`.
        steps_per_horizon: control steps in the prediction horizon (2 s at 20 Hz: 40),
            for the per-step probability of the shaped reward.
    """

    def __init__(self, builder: ConstraintBuilder | None = None, *, tau: float = 0.5,
                 coef: Any = None, steps_per_horizon: int = 40) -> None:
        if not (isinstance(tau, (int, float)) and math.isfinite(tau) and tau > 0):
            raise ValueError(f"tau: expected a finite number > 0, got {tau!r}")
        if isinstance(steps_per_horizon, bool) or not isinstance(steps_per_horizon, int) or steps_per_horizon < 1:
            raise ValueError(f"steps_per_horizon: expected a positive integer, got {steps_per_horizon!r}")
        self.steps_per_horizon = steps_per_horizon
        self.builder = builder if builder is not None else ConstraintBuilder()
        self.tau = float(tau)
        self.coef: np.ndarray | None = None
        self.meta: dict[str, Any] = {}
        if coef is not None:
            c = np.asarray(coef, dtype=np.float64)
            if c.shape != (4,) or not np.isfinite(c).all():
                raise ValueError(f"coef: expected 4 finite coefficients, got {coef!r}")
            self.coef = c

    @property
    def calibrated(self) -> bool:
        """Whether fitted coefficients are in use."""
        return self.coef is not None

    def features(self, env: Any, actions: np.ndarray) -> np.ndarray:
        """Raw predictions ``(k, 3)``: t_collision, t_grounding (s, inf if none), clearance (m)."""
        return self.builder.predict(env, actions)

    def probability_from(self, pred: np.ndarray) -> np.ndarray:
        """P for precomputed raw predictions (k, 3)."""
        phi = _phi(pred, self.tau)
        if self.coef is None:
            return np.maximum(phi[:, 0], phi[:, 1])
        return _sigmoid(phi @ self.coef[:3] + self.coef[3])

    def probability(self, env: Any, actions: np.ndarray) -> np.ndarray:
        """P for commands ``(k, 2)`` (or one ``(2,)``) at the env's current state."""
        return self.probability_from(self.features(env, actions))

    def step_probability_from(self, pred: np.ndarray) -> np.ndarray:
        """The per-step probability: the horizon's ``P`` spread evenly over its
        ``steps_per_horizon`` control steps, ``1 - (1 - P)^(1 / K)``. This is the ``P`` of
        the risk-shaped reward (Eq. 19): a transition is charged for the chance that it
        ends in a collision or grounding, not for the whole horizon's chance again at each
        of the horizon's steps (which would charge one predicted contact K times)."""
        p = np.clip(self.probability_from(pred), 0.0, 1.0)
        return 1.0 - np.power(1.0 - p, 1.0 / self.steps_per_horizon)

    def step_probability(self, env: Any, actions: np.ndarray) -> np.ndarray:
        """:meth:`step_probability_from` for commands at the env's current state."""
        return self.step_probability_from(self.features(env, actions))

    def fit(self, pred: np.ndarray, labels: np.ndarray, *, l2: float = 1e-3, iterations: int = 50) -> RiskModel:
        """Fits the logistic coefficients to raw predictions and 0/1 labels (Newton's method).

        Raises:
            ValueError: mismatched shapes, non-binary labels, fewer than 10 samples, or a
                single class (a model of constant risk cannot be calibrated from it).
        """
        X = _phi(pred, self.tau)
        y = np.asarray(labels, dtype=np.float64).reshape(-1)
        if X.shape[0] != y.shape[0]:
            raise ValueError(f"labels: expected {X.shape[0]} labels, got {y.shape[0]}")
        if y.shape[0] < 10:
            raise ValueError(f"labels: need at least 10 samples to fit, got {y.shape[0]}")
        if not np.isin(y, (0.0, 1.0)).all():
            raise ValueError("labels: expected 0/1 values")
        if y.min() == y.max():
            raise ValueError("labels: all samples are of one class; cannot fit a calibrated model")
        Xb = np.column_stack([X, np.ones(len(y))])
        w = np.zeros(4)
        w[3] = math.log(y.mean() / (1.0 - y.mean()))
        reg = np.full(4, float(l2))
        reg[3] = 0.0

        def loss(w_: np.ndarray) -> float:
            z = Xb @ w_
            # -log-likelihood of the logistic model, computed stably, plus the ridge
            return float(np.sum(np.logaddexp(0.0, z) - y * z) + 0.5 * np.sum(reg * w_ * w_))

        f = loss(w)
        for _ in range(iterations):
            p = _sigmoid(Xb @ w)
            g = Xb.T @ (p - y) + reg * w
            H = (Xb * (p * (1.0 - p))[:, None]).T @ Xb + np.diag(reg) + 1e-8 * len(y) * np.eye(4)
            step = np.linalg.solve(H, g)
            t = 1.0  # backtracking: Newton steps overshoot where classes nearly separate
            while t > 1e-6:
                w_new = w - t * step
                f_new = loss(w_new)
                if f_new <= f - 1e-4 * t * float(g @ step):
                    break
                t *= 0.5
            else:
                break
            converged = abs(f - f_new) < 1e-10 * max(1.0, abs(f))
            w, f = w_new, f_new
            if converged:
                break
        self.coef = w
        return self

    def to_json(self, path: str | os.PathLike[str], **meta: Any) -> Path:
        """Saves ``tau`` and the coefficients with provenance ``meta`` (command, data...)."""
        obj = {"tau": self.tau, "coef": None if self.coef is None else self.coef.tolist(), "meta": {**self.meta, **meta}}
        return atomic_write_json(path, obj)

    @classmethod
    def from_json(cls, path: str | os.PathLike[str], builder: ConstraintBuilder | None = None) -> RiskModel:
        """Loads a model saved by :meth:`to_json`.

        Raises:
            ValueError: naming the file, if it is not a saved risk model.
        """
        try:
            obj = json.loads(Path(path).read_text())
            m = cls(builder, tau=obj["tau"], coef=obj["coef"])
        except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{path}: not a saved risk model ({e})") from None
        m.meta = dict(obj.get("meta") or {})
        return m


def label_events(events: np.ndarray, window: int) -> np.ndarray:
    """Labels for one episode: 1 where a collision or grounding occurs at this step or
    within the next ``window - 1`` steps (``events``: per-step 0/1, the step's outcome)."""
    e = np.asarray(events, dtype=bool).reshape(-1)
    if window < 1:
        raise ValueError(f"window: expected >= 1, got {window}")
    idx = np.flatnonzero(e)
    out = np.zeros(e.shape[0], dtype=bool)
    for k in idx:  # events are few: one slice per event
        out[max(0, k - window + 1): k + 1] = True
    return out


def reliability(p: np.ndarray, y: np.ndarray, bins: int = 10) -> dict[str, Any]:
    """Reliability curve of predicted probabilities ``p`` against 0/1 outcomes ``y``.

    Returns bin edges, per-bin mean prediction, observed frequency and count (empty bins
    NaN / 0), the expected calibration error ECE = sum_b (n_b / n) |freq_b - mean_b|,
    and the Brier score.
    """
    p = np.asarray(p, dtype=np.float64).reshape(-1)
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    if p.shape != y.shape or p.size == 0:
        raise ValueError(f"p, y: expected equal non-empty shapes, got {p.shape} and {y.shape}")
    if not np.all((p >= 0) & (p <= 1)):
        raise ValueError("p: probabilities must lie in [0, 1]")
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip(np.digitize(p, edges[1:-1]), 0, bins - 1)
    count = np.bincount(which, minlength=bins)
    sum_p = np.bincount(which, weights=p, minlength=bins)
    sum_y = np.bincount(which, weights=y, minlength=bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.where(count > 0, sum_p / np.maximum(count, 1), np.nan)
        freq = np.where(count > 0, sum_y / np.maximum(count, 1), np.nan)
    ok = count > 0
    ece = float(np.sum(count[ok] / p.size * np.abs(freq[ok] - mean_p[ok])))
    return {"edges": edges.tolist(), "mean_predicted": mean_p.tolist(), "observed": freq.tolist(),
            "count": count.tolist(), "ece": ece, "brier": float(np.mean((p - y) ** 2)), "n": int(p.size),
            "base_rate": float(y.mean())}


class OnlineRiskClassifier:
    """A :class:`RiskModel` refitted online from the events an environment reports.

    Call :meth:`record` with each step's raw prediction (for the executed command) and
    whether the step ended in a collision or grounding, and :meth:`end_episode` at the
    end of each episode; labels are assigned once ``label_window`` later steps (or the
    episode's end) are known, into a ring buffer of ``capacity`` samples, and the model
    is refitted every ``refit_every`` new labels once both classes are present. Until
    then it answers with the analytic estimate.
    """

    def __init__(self, model: RiskModel | None = None, *, label_window: int = 60, capacity: int = 50_000,
                 refit_every: int = 5_000) -> None:
        for name, v in (("label_window", label_window), ("capacity", capacity), ("refit_every", refit_every)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: expected a positive integer, got {v!r}")
        self.model = model if model is not None else RiskModel()
        self.label_window = label_window
        self._X = np.zeros((capacity, 3))
        self._y = np.zeros(capacity)
        self._n = 0
        self._head = 0
        self._since_fit = 0
        self._pending: deque[np.ndarray] = deque()
        self._pending_events: deque[bool] = deque()
        self.refit_every = refit_every
        self.fits = 0

    def probability_from(self, pred: np.ndarray) -> np.ndarray:
        return self.model.probability_from(pred)

    def _push(self, x: np.ndarray, y: float) -> None:
        cap = self._X.shape[0]
        self._X[self._head] = x
        self._y[self._head] = y
        self._head = (self._head + 1) % cap
        self._n = min(self._n + 1, cap)
        self._since_fit += 1

    def record(self, pred: np.ndarray, event: bool) -> None:
        """One step: the raw prediction (3,) of the executed command and its outcome."""
        self._pending.append(np.asarray(pred, dtype=np.float64).reshape(3))
        self._pending_events.append(bool(event))
        if event:  # every pending step lies within the window of this event
            while self._pending:
                self._push(self._pending.popleft(), 1.0)
                self._pending_events.popleft()
        while len(self._pending) >= self.label_window:
            # the oldest pending step saw no event in its whole window
            self._push(self._pending.popleft(), 0.0)
            self._pending_events.popleft()
        self._maybe_refit()

    def end_episode(self) -> None:
        """The episode ended: pending steps saw no event within the rest of it."""
        while self._pending:
            self._push(self._pending.popleft(), 0.0)
            self._pending_events.popleft()
        self._maybe_refit()

    def _maybe_refit(self) -> None:
        if self._since_fit < self.refit_every or self._n < 10:
            return
        y = self._y[: self._n]
        if y.min() == y.max():
            return
        self.model.fit(self._X[: self._n], y)
        self._since_fit = 0
        self.fits += 1

    @property
    def samples(self) -> int:
        """Labelled samples held."""
        return self._n
