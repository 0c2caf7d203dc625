"""Safety constraint rows ``A a <= b`` for a navigation environment's current state.

The rows are built natively (:class:`cdhssrl._core.safety.SafetyConstraints`, see
``cpp/include/cdhssrl/safety.hpp`` and docs/architecture.md "Safety"): barrier rows on
the hull's nearest points to obstacle cells, no-go shore and shallows cells, vessels and
the map edge (one row per bearing sector and kind), speed and turn-rate limits on
slopes and in the transition zone, and the give-way rule in water. Each row carries its
kind (:data:`cdhssrl.safety.kinds.KINDS`).

Example:
    >>> import gymnasium as gym, cdhssrl.envs
    >>> from cdhssrl.safety import ConstraintBuilder
    >>> env = gym.make("cdhssrl/WaterNav-v0", dynamics="planar")
    >>> _ = env.reset(seed=0)
    >>> rows = ConstraintBuilder().rows(env)
    >>> rows.A.shape[1], rows.b.shape == rows.kind.shape
    (2, True)
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from .. import _core

__all__ = ["ConstraintBuilder", "Rows", "SafetyParams", "make_safety_params"]

SafetyParams = _core.safety.SafetyParams

_PARAM_FIELDS = tuple(n for n in dir(SafetyParams()) if not n.startswith("_") and n not in ("validate", "max_rows"))


def make_safety_params(**overrides: Any) -> Any:
    """A validated :class:`SafetyParams` with the given fields changed.

    Raises:
        ValueError: an unknown field (the known ones are listed) or a bad value (named).
    """
    p = SafetyParams()
    for k, v in overrides.items():
        if k not in _PARAM_FIELDS:
            raise ValueError(f"safety params: unknown field {k!r}; known: {', '.join(sorted(_PARAM_FIELDS))}")
        try:
            setattr(p, k, v)
        except TypeError as e:
            raise ValueError(f"safety params: {k}: {e}") from None
    p.validate()
    return p


@dataclasses.dataclass(frozen=True)
class Rows:
    """Constraint rows of one state: ``A`` (m, 2), ``b`` (m,), ``kind`` (m,) uint8 codes,
    ``distance`` (m,) hazard distances (NaN for rows without one), box ``lo``, ``hi``,
    ``soft`` (m,) the soft rows' penalties (0: a hard row; the give-way row by default)."""

    A: np.ndarray
    b: np.ndarray
    kind: np.ndarray
    distance: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    soft: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.b.shape[0])

    def satisfied(self, a: np.ndarray, tol: float = 1e-6) -> bool:
        """Whether the command ``a`` meets every hard row and the box within ``tol`` (soft
        rows only cost; they never forbid a command)."""
        a = np.asarray(a, dtype=np.float64)
        hard = np.ones(len(self.b), dtype=bool) if self.soft is None else ~(self.soft > 0.0)
        return bool(np.all((self.A @ a)[hard] <= self.b[hard] + tol) and np.all(a >= self.lo - tol)
                    and np.all(a <= self.hi + tol))


def _native_core(env: Any) -> Any:
    base = getattr(env, "unwrapped", env)
    core = getattr(base, "_core", None)
    if core is None:
        raise RuntimeError("env: call env.reset() before building safety rows")
    return core


class ConstraintBuilder:
    """Builds the rows for a :class:`~cdhssrl.envs.NavigationEnv` (or its native core).

    The native builder holds per-terrain hazard grids; it is made once per native core
    (a new world gets a new core) and reused across steps and resets on the same world.
    """

    def __init__(self, params: Any = None, **overrides: Any) -> None:
        if params is not None and overrides:
            raise ValueError("params: give a SafetyParams or field overrides, not both")
        if params is None:
            params = make_safety_params(**overrides)
        elif not isinstance(params, SafetyParams):
            raise TypeError(f"params: expected a SafetyParams, got {type(params).__name__}")
        else:
            params.validate()
        self.params = params
        self._core: Any = None
        self._native: Any = None

    @property
    def max_rows(self) -> int:
        """The most rows one state can produce."""
        return int(self.params.max_rows)

    def native(self, env: Any) -> Any:
        """The native builder for the env's current world."""
        core = env if isinstance(env, _core.envs.EnvCore) else _native_core(env)
        if core is not self._core:
            self._native = _core.safety.SafetyConstraints(core, self.params)
            self._core = core
        return self._native

    def rows(self, env: Any) -> Rows:
        """The rows of the env's current state."""
        core = env if isinstance(env, _core.envs.EnvCore) else _native_core(env)
        d = self.native(core).build(core)
        return Rows(d["A"], d["b"], d["kind"], d["distance"], d["lo"], d["hi"], d["soft"])

    def rows_into(self, env: Any, A: np.ndarray, b: np.ndarray, kind: np.ndarray) -> int:
        """Writes the rows into preallocated ``A`` (M, 2), ``b`` (M,), ``kind`` (M,); returns the count."""
        core = env if isinstance(env, _core.envs.EnvCore) else _native_core(env)
        return int(self.native(core).build_into(core, A, b, kind))

    def soft_weights(self, kind: np.ndarray) -> np.ndarray:
        """The soft penalties of rows of the given kind codes (what the native builder puts
        in ``ConstraintSet::soft``): ``give_way_penalty`` for give-way rows when
        ``give_way_soft``, else 0 (hard)."""
        k = np.asarray(kind)
        if not self.params.give_way_soft:
            return np.zeros(k.shape)
        return np.where(k == int(_core.safety.ConstraintKind.give_way), float(self.params.give_way_penalty), 0.0)

    def predict(self, env: Any, actions: np.ndarray) -> np.ndarray:
        """Predicted first contacts of commands held over the horizon: ``(k, 3)`` of
        ``t_collision``, ``t_grounding`` (s, inf if none) and the clearance now (m)."""
        core = env if isinstance(env, _core.envs.EnvCore) else _native_core(env)
        a = np.asarray(actions, dtype=np.float64)
        if a.ndim == 1:
            a = a[None, :]
        return np.asarray(self.native(core).predict_many(core, a))

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """The box limits ``(lo, hi)`` of the normalised command."""
        return np.asarray(self.params.lo, dtype=np.float64), np.asarray(self.params.hi, dtype=np.float64)

    def __repr__(self) -> str:
        p = self.params
        return (f"ConstraintBuilder(gamma={p.gamma}, margin={p.margin}, sense_range={p.sense_range}, "
                f"sectors={p.sectors}, max_rows={self.max_rows})")


def horizon_steps(params: Any, dt: float) -> int:
    """The prediction horizon in control steps of ``dt`` seconds."""
    return int(math.ceil(params.horizon / dt - 1e-9))
