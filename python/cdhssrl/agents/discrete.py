"""The discrete action adapter for value-based methods, and safety rows at the current state.

- :class:`DiscreteActions`: a fixed set of normalised ``(v, omega)`` pairs (by default
  the grid ``linspace(v_min, v_max, n_v) x linspace(-1, 1, n_omega)``, or explicit pairs),
  ``index -> Box command``, and :meth:`DiscreteActions.masks` of the pairs that the
  safety rows forbid: a pair is forbidden if it violates a row by more than ``tol`` in
  command units, ``(A_i a - b_i) / |A_i| > tol`` (rows are stored with ``|A_i|`` = the
  kind's priority, so ``b_i / |A_i|`` is the command-space distance to the row). Where
  every pair is forbidden (contradictory rows) the pairs of least worst violation stay
  allowed, so a masked argmax always has a choice.
- :class:`RowSource`: the rows ``A a <= b`` of every member's *current* state (what a
  policy choosing the next action must respect; :class:`~cdhssrl.safety.SafetyProjectionVec`
  reports the rows of the state before the step it executed), built by the same
  :class:`~cdhssrl.safety.ConstraintBuilder` the projection uses.
- :class:`ActionMaskInfo`: a wrapper that adds ``info["action_mask"]`` (the pairs' mask at
  the state the info describes) after ``reset`` and ``step`` of a single environment, so
  ``predict(obs, info)`` can mask in evaluation exactly as in training.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["ActionMaskInfo", "DiscreteActions", "RowSource", "RowsInfo", "check_action_kind", "masked_argmax",
           "masked_uniform"]


class DiscreteActions:
    """A fixed set of ``K`` normalised commands ``(v, omega)`` (module docstring).

    Args:
        n_v, n_omega: grid sizes (each >= 1; a size of 1 puts that axis at the midpoint
            of its range).
        v_range, omega_range: the grid's ranges (within [-1, 1]).
        pairs: explicit ``(K, 2)`` pairs instead of the grid.
        tol: the violation tolerance of the mask, in command units.
    """

    def __init__(self, n_v: int = 3, n_omega: int = 5, *, v_range: Sequence[float] = (0.0, 1.0),
                 omega_range: Sequence[float] = (-1.0, 1.0), pairs: Any = None, tol: float = 1e-3) -> None:
        if pairs is not None:
            p = np.asarray(pairs, dtype=np.float64)
            if p.ndim != 2 or p.shape[1] != 2 or len(p) < 1:
                raise ValueError(f"pairs: expected a (K, 2) array of (v, omega), got shape {p.shape}")
        else:
            for name, v in (("n_v", n_v), ("n_omega", n_omega)):
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                    raise ValueError(f"{name}: expected an integer >= 1, got {v!r}")
            for name, r in (("v_range", v_range), ("omega_range", omega_range)):
                if len(r) != 2 or not r[0] <= r[1]:
                    raise ValueError(f"{name}: expected (low, high) with low <= high, got {r!r}")
            vs = np.linspace(v_range[0], v_range[1], n_v) if n_v > 1 else np.array([0.5 * (v_range[0] + v_range[1])])
            ws = (np.linspace(omega_range[0], omega_range[1], n_omega) if n_omega > 1
                  else np.array([0.5 * (omega_range[0] + omega_range[1])]))
            p = np.stack(np.meshgrid(vs, ws, indexing="ij"), -1).reshape(-1, 2)
        if not np.isfinite(p).all() or np.abs(p).max() > 1.0:
            raise ValueError("pairs: every (v, omega) must be finite and within [-1, 1]")
        if not tol >= 0:
            raise ValueError(f"tol: expected a value >= 0, got {tol!r}")
        self.pairs = p.astype(np.float32)
        self.tol = float(tol)

    @property
    def n(self) -> int:
        """The number of pairs ``K``."""
        return int(len(self.pairs))

    def command(self, index: Any) -> np.ndarray:
        """``index`` (an int or ``(N,)`` ints) -> the command(s) ``(2,)`` or ``(N, 2)``."""
        idx = np.asarray(index)
        if not np.issubdtype(idx.dtype, np.integer) or (idx.size and (idx.min() < 0 or idx.max() >= self.n)):
            raise ValueError(f"index: expected integers in [0, {self.n}), got {index!r}")
        return self.pairs[idx].copy()

    def violations(self, A: np.ndarray, b: np.ndarray, count: np.ndarray | None = None) -> np.ndarray:
        """Worst violation of each pair in command units, ``(N, K)`` (``<= 0`` where it meets
        every row). ``A (N, M, 2)``, ``b (N, M)``; ``count (N,)`` rows used (default all)."""
        A = np.asarray(A, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        if A.ndim == 2:
            A, b = A[None], b[None]
        n, m = b.shape
        if A.shape != (n, m, 2):
            raise ValueError(f"A: expected shape ({n}, {m}, 2), got {A.shape}")
        norm = np.maximum(np.linalg.norm(A, axis=2), 1e-12)  # (N, M)
        v = (np.einsum("nmj,kj->nmk", A, self.pairs.astype(np.float64)) - b[:, :, None]) / norm[:, :, None]
        used = np.ones((n, m), dtype=bool) if count is None else np.arange(m)[None, :] < np.asarray(count)[:, None]
        used &= np.isfinite(A).all(axis=2) & np.isfinite(b)
        v = np.where(used[:, :, None], v, -np.inf)
        return v.max(axis=1) if m else np.full((n, self.n), -np.inf)

    def masks(self, A: np.ndarray, b: np.ndarray, count: np.ndarray | None = None) -> np.ndarray:
        """``(N, K)`` bool: True where the pair is allowed (module docstring)."""
        worst = self.violations(A, b, count)
        ok = worst <= self.tol
        none = ~ok.any(axis=1)
        if none.any():  # contradictory rows: keep the least violating pairs
            best = worst[none].min(axis=1, keepdims=True)
            ok[none] = worst[none] <= best + 1e-9
        return ok

    def state_dict(self) -> dict[str, Any]:
        return {"pairs": self.pairs.tolist(), "tol": self.tol}

    @classmethod
    def from_state(cls, state: Any) -> DiscreteActions:
        return cls(pairs=state["pairs"], tol=float(state["tol"]))


class RowSource:
    """Safety rows of the current states of a vector environment's members (or of one env).

    Args:
        builder: a :class:`~cdhssrl.safety.ConstraintBuilder` (default: default parameters).
    """

    def __init__(self, builder: Any = None) -> None:
        from ..safety import ConstraintBuilder

        self.builder = builder if builder is not None else ConstraintBuilder()
        self._builders: list[Any] = []

    @property
    def max_rows(self) -> int:
        return self.builder.max_rows

    def rows(self, envs: Sequence[Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A (N, M, 2), b (N, M), kind (N, M) uint8, count (N,))`` of the members' states
        (``envs``: the :class:`~cdhssrl.envs.NavigationEnv` members, e.g.
        ``venv.unwrapped.envs``). Unused rows are ``(0, 0) a <= 1``."""
        from ..safety import ConstraintBuilder

        from .. import _core

        n, m = len(envs), self.max_rows
        while len(self._builders) < n:
            self._builders.append(ConstraintBuilder(self.builder.params))
        A = np.zeros((n, m, 2))
        b = np.ones((n, m))
        kind = np.zeros((n, m), dtype=np.uint8)
        count = np.zeros(n, dtype=np.int32)
        cores = [getattr(getattr(e, "unwrapped", e), "_core", None) for e in envs]
        if any(c is None for c in cores):
            raise RuntimeError("envs: call reset() before building safety rows")
        natives = [self._builders[i].native(c) for i, c in enumerate(cores)]
        _core.safety.build_many(natives, cores, A, b, kind, count)  # one native call, GIL released
        unused = np.arange(m)[None, :] >= count[:, None]
        A[unused] = 0.0
        b[unused] = 1.0
        return A, b, kind, count.astype(np.int64)

    @staticmethod
    def nearest(A: np.ndarray, b: np.ndarray, kind: np.ndarray, count: np.ndarray, k: int
                ) -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` rows nearest to binding (smallest ``b_i / |A_i|``) of each member:
        ``(N, k, 3)`` float32 ``(A_i0, A_i1, b_i)`` (unused ``(0, 0, 1)``) and their kinds
        ``(N, k)`` (unused: 255)."""
        n, m = b.shape
        rows = np.zeros((n, k, 3), dtype=np.float32)
        rows[:, :, 2] = 1.0
        kinds = np.full((n, k), 255, dtype=np.uint8)
        if k == 0 or m == 0:
            return rows, kinds
        used = np.arange(m)[None, :] < count[:, None]
        margin = np.where(used, b / np.maximum(np.linalg.norm(A, axis=2), 1e-12), np.inf)
        order = np.argsort(margin, axis=1, kind="stable")[:, :k]
        full = np.concatenate([A, b[:, :, None]], axis=2)
        got = np.take_along_axis(full, order[:, :, None], axis=1)
        ok = np.take_along_axis(used, order, axis=1)
        kk = min(k, m)
        rows[:, :kk][ok] = got[ok]
        kinds[:, :kk][ok] = np.take_along_axis(kind, order, axis=1)[ok]
        return rows, kinds


class ActionMaskInfo(gym.Wrapper):
    """Adds ``info["action_mask"]`` ``(K,)`` bool (the pairs allowed at the state the info
    describes) after every ``reset`` and ``step`` (module docstring). ``mask_fn(A, b, kind,
    count) -> (1, K)``: the mask from the rows (default ``actions.masks`` of every row)."""

    def __init__(self, env: gym.Env, actions: DiscreteActions, rows: RowSource | None = None,
                 mask_fn: Any = None) -> None:
        super().__init__(env)
        self.actions = actions
        self.source = rows if rows is not None else RowSource()
        self.mask_fn = mask_fn

    def _mask(self) -> np.ndarray:
        A, b, kind, count = self.source.rows([self.env.unwrapped])
        if self.mask_fn is not None:
            return np.asarray(self.mask_fn(A, b, kind, count), dtype=bool)[0]
        return self.actions.masks(A, b, count)[0]

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        obs, info = self.env.reset(**kwargs)
        info = dict(info)
        info["action_mask"] = self._mask()
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, r, term, trunc, info = self.env.step(action)
        info = dict(info)
        info["action_mask"] = self._mask()
        return obs, r, term, trunc, info


def check_action_kind(method: str, supported: Sequence[str], adapter: str) -> None:
    """``ValueError`` when ``method`` (supporting the action kinds ``supported``: ``"box"``,
    ``"discrete"``) is given ``adapter`` (``"none"``: the environment's Box command;
    ``"discrete"``: :class:`DiscreteActions`)."""
    kind = {"none": "box", "discrete": "discrete"}.get(adapter)
    if kind is None:
        raise ValueError(f"agent.action_adapter: expected 'none' or 'discrete', got {adapter!r}")
    if kind not in supported:
        need = " or ".join(f"'{'none' if s == 'box' else s}'" for s in supported)
        what = {"box": "the continuous (v, omega) command", "discrete": "a discrete action set"}
        raise ValueError(f"{method}: cannot use {what[kind]} (agent.action_adapter: {adapter!r}); "
                         f"it needs {' or '.join(what[s] for s in supported)} (action_adapter {need})")


class RowsInfo(gym.Wrapper):
    """Adds ``info["rows_now"]`` ``(k, 3)`` float32 and ``info["row_kinds_now"]`` ``(k,)``
    (the ``k`` rows nearest to binding of the state the info describes,
    :meth:`RowSource.nearest`) after every ``reset`` and ``step``: what a policy with its
    own QP layer (BarrierNet) needs at the state it acts in."""

    def __init__(self, env: gym.Env, k: int, rows: RowSource | None = None) -> None:
        super().__init__(env)
        self.k = int(k)
        self.source = rows if rows is not None else RowSource()

    def _add(self, info: dict) -> dict:
        info = dict(info)
        rows, kinds = RowSource.nearest(*self.source.rows([self.env.unwrapped]), self.k)
        info["rows_now"], info["row_kinds_now"] = rows[0], kinds[0]
        return info

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        obs, info = self.env.reset(**kwargs)
        return obs, self._add(info)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, r, term, trunc, info = self.env.step(action)
        return obs, r, term, trunc, self._add(info)


def masked_argmax(values: Any, mask: Any) -> np.ndarray:
    """The allowed action of largest value per row: ``values (N, K)`` (numpy or torch),
    ``mask (N, K)`` bool (every row needs an allowed action: :meth:`DiscreteActions.masks`
    guarantees it)."""
    v = values.detach().cpu().numpy() if hasattr(values, "detach") else np.asarray(values)
    m = np.asarray(mask, dtype=bool)
    if v.shape != m.shape:
        raise ValueError(f"mask: expected shape {v.shape}, got {m.shape}")
    if not m.any(axis=1).all():
        raise ValueError("mask: every row needs at least one allowed action")
    return np.where(m, v, -np.inf).argmax(axis=1)


def masked_uniform(mask: Any, rng: np.random.Generator) -> np.ndarray:
    """A uniformly drawn allowed action per row of ``mask (N, K)`` (epsilon-greedy exploration)."""
    m = np.asarray(mask, dtype=bool)
    if not m.any(axis=1).all():
        raise ValueError("mask: every row needs at least one allowed action")
    u = rng.random(m.shape)
    return np.where(m, u, -1.0).argmax(axis=1)
