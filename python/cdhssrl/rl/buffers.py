"""Replay buffers: uniform (``ReplayBuffer``) and proportional prioritised (``PrioritizedReplayBuffer``).

Storage is preallocated numpy (a ring of ``capacity`` rows); ``sample`` returns a
``ReplayBatch`` of torch tensors on the buffer's device:

- ``obs (B, *obs_shape)``, ``actions (B, *action_shape)``, ``rewards (B,)``,
  ``next_obs (B, *obs_shape)``, ``terminated (B,)`` float (1.0: no bootstrap);
- ``discounts (B,)``: the factor in front of ``V(next_obs)`` in the target; ``gamma`` for
  one-step transitions, ``gamma**m`` for an ``m``-step return (``n_step > 1``);
- ``extras``: name -> ``(B, *shape)`` float tensors declared with ``extras={name: shape}``
  (e.g. the raw action before a safety projection);
- ``indices (B,)`` int64 rows and ``weights (B,)`` importance weights (ones for uniform).

n-step returns (``n_step > 1``): transitions of ONE stream are folded on insertion into
``(s_t, a_t, sum_{i<m} gamma^i r_{t+i}, s_{t+m}, terminated, gamma^m)`` with ``m = n`` or
fewer at the end of an episode (``terminated`` or ``truncated``); ``add`` with a batch is then
read as consecutive steps of that stream.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from .networks import resolve_device

__all__ = ["ReplayBatch", "ReplayBuffer", "PrioritizedReplayBuffer", "SumTree"]


@dataclass
class ReplayBatch:
    """A sampled minibatch (see the module docstring for the shapes)."""

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    discounts: torch.Tensor
    indices: torch.Tensor
    weights: torch.Tensor
    extras: dict[str, torch.Tensor] = field(default_factory=dict)


def _np_generator(seed: int | np.random.Generator | None) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and (not isinstance(seed, (int, np.integer)) or isinstance(seed, bool)):
        raise ValueError(f"seed: expected an int, a numpy Generator or None, got {seed!r}")
    return np.random.default_rng(seed)


def _shape(name: str, shape: int | Sequence[int]) -> tuple[int, ...]:
    t = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
    if any((not isinstance(s, (int, np.integer))) or s < 1 for s in t):
        raise ValueError(f"{name}: expected a shape of positive ints, got {shape!r}")
    return tuple(int(s) for s in t)


class ReplayBuffer:
    """Uniform replay over a preallocated ring of ``capacity`` transitions.

    Args:
        capacity: rows kept (oldest overwritten).
        obs_shape, action_shape: per-transition shapes (an int or a tuple).
        device: where ``sample`` puts tensors ("cpu", "cuda", "auto").
        seed: int or ``np.random.Generator`` for the sampling indices.
        extras: ``{name: shape}`` of additional float32 fields.
        n_step, gamma: n-step folding (``n_step=1``: plain transitions); ``gamma`` is also
            the ``discounts`` value of one-step transitions.
        obs_dtype: storage dtype of observations (float32 default).
        next_extras: names of ``extras`` that belong to ``next_obs`` rather than ``obs``
            (e.g. ``"next_mask"``, the valid actions in the next state): an n-step row takes
            them from its LAST folded step, as it does ``next_obs``.
    """

    def __init__(self, capacity: int, obs_shape: int | Sequence[int],
                 action_shape: int | Sequence[int], *, device: str | torch.device = "cpu",
                 seed: int | np.random.Generator | None = None,
                 extras: Mapping[str, int | Sequence[int]] | None = None,
                 n_step: int = 1, gamma: float = 0.99,
                 obs_dtype: np.dtype | type = np.float32,
                 next_extras: Sequence[str] = ()) -> None:
        if not isinstance(capacity, (int, np.integer)) or isinstance(capacity, bool) or capacity < 1:
            raise ValueError(f"capacity: expected an int >= 1, got {capacity!r}")
        if not isinstance(n_step, (int, np.integer)) or n_step < 1:
            raise ValueError(f"n_step: expected an int >= 1, got {n_step!r}")
        if not (0.0 <= float(gamma) <= 1.0):
            raise ValueError(f"gamma: expected a value in [0, 1], got {gamma!r}")
        self.capacity = int(capacity)
        self.obs_shape = _shape("obs_shape", obs_shape)
        self.action_shape = _shape("action_shape", action_shape)
        self.device = resolve_device(device)
        self.rng = _np_generator(seed)
        self.n_step = int(n_step)
        self.gamma = float(gamma)
        c = self.capacity
        self.obs = np.zeros((c, *self.obs_shape), dtype=obs_dtype)
        self.next_obs = np.zeros((c, *self.obs_shape), dtype=obs_dtype)
        self.actions = np.zeros((c, *self.action_shape), dtype=np.float32)
        self.rewards = np.zeros(c, dtype=np.float32)
        self.terminated = np.zeros(c, dtype=np.float32)
        self.discounts = np.full(c, self.gamma, dtype=np.float32)
        self.extra_shapes = {k: _shape(f"extras[{k!r}]", v) for k, v in (extras or {}).items()}
        self.extras = {k: np.zeros((c, *s), dtype=np.float32) for k, s in self.extra_shapes.items()}
        self.next_extras = tuple(next_extras)
        unknown = sorted(set(self.next_extras) - set(self.extra_shapes))
        if unknown:
            raise ValueError(f"next_extras: {unknown} are not among extras {sorted(self.extra_shapes)}")
        self.pos = 0
        self.size = 0
        self._pending: deque[tuple] = deque()

    def __len__(self) -> int:
        return self.size

    # ------------------------------------------------------------------ insertion
    def _as_batch(self, name: str, x, shape: tuple[int, ...], single: bool) -> np.ndarray:
        a = np.asarray(x, dtype=np.float32 if name != "obs" else None)
        if single and a.size == int(np.prod(shape)):
            a = a.reshape(1, *shape)
        if a.shape[1:] != shape:
            raise ValueError(f"{name}: expected shape {shape} or (N, {', '.join(map(str, shape))}),"
                             f" got {np.shape(x)}")
        return a

    def add(self, obs, action, reward, next_obs, terminated, *, truncated=None,
            extras: Mapping[str, np.ndarray] | None = None, discount=None) -> None:
        """Adds one transition (``obs (*obs_shape)``, ...) or a batch (``obs (N, *obs_shape)``,
        ``reward (N,)``, ``terminated (N,)``). ``truncated`` (n-step only) ends the folding
        window without terminating. ``discount`` (1-step only): the transition's own
        bootstrap discount instead of ``gamma`` (e.g. ``gamma**k`` for an action held k
        steps). Non-finite rewards raise ``ValueError``."""
        single = np.shape(obs) == self.obs_shape
        o = self._as_batch("obs", obs, self.obs_shape, single)
        no = self._as_batch("next_obs", next_obs, self.obs_shape, single)
        a = self._as_batch("action", action, self.action_shape, single)
        n = o.shape[0]
        r = np.asarray(reward, dtype=np.float32).reshape(-1)
        d = np.asarray(terminated, dtype=np.float32).reshape(-1)
        if no.shape[0] != n or a.shape[0] != n or r.shape[0] != n or d.shape[0] != n:
            raise ValueError(f"reward/terminated/action/next_obs: batch sizes differ from obs ({n})")
        if not np.all(np.isfinite(r)):
            raise ValueError("reward: non-finite value")
        ex = {}
        given = dict(extras or {})
        if set(given) != set(self.extra_shapes):
            raise ValueError(f"extras: expected keys {sorted(self.extra_shapes)}, got {sorted(given)}")
        for k, shp in self.extra_shapes.items():
            ex[k] = self._as_batch(f"extras[{k!r}]", given[k], shp, single)
            if ex[k].shape[0] != n:
                raise ValueError(f"extras[{k!r}]: batch size differs from obs ({n})")
        if discount is not None:
            if self.n_step != 1:
                raise ValueError("discount: only for 1-step buffers (n_step folds its own discounts)")
            disc = np.asarray(discount, dtype=np.float32).reshape(-1)
            if disc.shape[0] != n or not np.all((disc > 0) & (disc <= 1)):
                raise ValueError(f"discount: expected {n} values in (0, 1]")
            self._write(o, a, r, no, d, disc, ex)
            return
        if self.n_step == 1:
            self._write(o, a, r, no, d, np.full(n, self.gamma, np.float32), ex)
            return
        tr = (np.zeros(n, bool) if truncated is None
              else np.asarray(truncated, dtype=bool).reshape(-1))
        if tr.shape[0] != n:
            raise ValueError(f"truncated: expected {n} flags, got {tr.shape[0]}")
        for i in range(n):
            self._pending.append((o[i], a[i], float(r[i]), {k: v[i] for k, v in ex.items()}))
            end = bool(d[i]) or bool(tr[i])
            nex = {k: ex[k][i] for k in self.next_extras}
            if len(self._pending) == self.n_step:
                self._emit_first(no[i], float(d[i]), nex)
            if end:
                while self._pending:
                    self._emit_first(no[i], float(d[i]), nex)

    def _emit_first(self, next_obs: np.ndarray, terminated: float,
                    next_ex: Mapping[str, np.ndarray] | None = None) -> None:
        """Folds the pending window into a transition starting at its first entry."""
        ret, disc = 0.0, 1.0
        for (_, _, r, _) in self._pending:
            ret += disc * r
            disc *= self.gamma
        o0, a0, _, ex0 = self._pending.popleft()
        ex0 = {**ex0, **(next_ex or {})}
        self._write(o0[None], a0[None], np.array([ret], np.float32), next_obs[None],
                    np.array([terminated], np.float32), np.array([disc], np.float32),
                    {k: v[None] for k, v in ex0.items()})

    def _write(self, o, a, r, no, d, disc, ex) -> None:
        n = o.shape[0]
        if n > self.capacity:  # only the last `capacity` rows survive
            o, a, r, no, d, disc = o[-self.capacity:], a[-self.capacity:], r[-self.capacity:], \
                no[-self.capacity:], d[-self.capacity:], disc[-self.capacity:]
            ex = {k: v[-self.capacity:] for k, v in ex.items()}
            n = self.capacity
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx] = o
        self.actions[idx] = a
        self.rewards[idx] = r
        self.next_obs[idx] = no
        self.terminated[idx] = d
        self.discounts[idx] = disc
        for k, v in ex.items():
            self.extras[k][idx] = v
        self._on_write(idx)
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def _on_write(self, idx: np.ndarray) -> None:
        """Hook for subclasses (priorities of new rows)."""

    # ------------------------------------------------------------------ sampling
    def _check_batch(self, batch_size: int) -> None:
        if not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ValueError(f"batch_size: expected an int >= 1, got {batch_size!r}")
        if self.size == 0:
            raise ValueError("batch_size: the buffer is empty")

    def _gather(self, idx: np.ndarray, weights: np.ndarray | None) -> ReplayBatch:
        dev = self.device

        def t(x: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(x).to(dev, non_blocking=True)

        return ReplayBatch(
            obs=t(self.obs[idx]), actions=t(self.actions[idx]), rewards=t(self.rewards[idx]),
            next_obs=t(self.next_obs[idx]), terminated=t(self.terminated[idx]),
            discounts=t(self.discounts[idx]), indices=t(idx.astype(np.int64)),
            weights=(torch.ones(len(idx), device=dev) if weights is None
                     else t(weights.astype(np.float32))),
            extras={k: t(v[idx]) for k, v in self.extras.items()},
        )

    def sample(self, batch_size: int) -> ReplayBatch:
        """``batch_size`` rows drawn uniformly with replacement."""
        self._check_batch(batch_size)
        idx = self.rng.integers(0, self.size, size=int(batch_size))
        return self._gather(idx, None)


class SumTree:
    """A complete binary tree of sums over ``capacity`` non-negative leaves (vectorised).

    ``tree[1]`` is the total; leaf ``i`` is ``tree[size + i]`` with ``size`` the next power
    of two >= capacity. ``update`` writes a batch of leaves and recomputes their ancestors
    level by level (one numpy operation per level); ``find`` descends for a batch of prefix
    masses at once. A min-tree is kept alongside for the smallest positive priority.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity: expected an int >= 1, got {capacity!r}")
        self.capacity = int(capacity)
        size = 1
        while size < capacity:
            size *= 2
        self.size = size
        self.depth = size.bit_length() - 1
        self.tree = np.zeros(2 * size, dtype=np.float64)
        self.min_tree = np.full(2 * size, np.inf, dtype=np.float64)

    @property
    def total(self) -> float:
        return float(self.tree[1])

    @property
    def min(self) -> float:
        return float(self.min_tree[1])

    def leaves(self) -> np.ndarray:
        return self.tree[self.size:self.size + self.capacity]

    def update(self, indices: np.ndarray, values: np.ndarray) -> None:
        """Sets leaves ``indices (M,)`` to ``values (M,)`` (>= 0; the last write wins on
        duplicates) and refreshes the sums and minima on their paths."""
        indices = np.asarray(indices, dtype=np.int64).reshape(-1)
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if indices.shape != values.shape:
            raise ValueError("values: expected one value per index")
        if indices.size == 0:
            return
        if indices.min() < 0 or indices.max() >= self.capacity:
            raise ValueError("indices: out of range")
        if not np.all(np.isfinite(values)) or np.any(values < 0):
            raise ValueError("values: priorities must be finite and >= 0")
        node = indices + self.size
        self.tree[node] = values  # fancy assignment: the last duplicate wins
        self.min_tree[node] = np.where(self.tree[node] > 0, self.tree[node], np.inf)
        node = np.unique(node // 2)
        while node.size and node[0] >= 1:
            self.tree[node] = self.tree[2 * node] + self.tree[2 * node + 1]
            self.min_tree[node] = np.minimum(self.min_tree[2 * node], self.min_tree[2 * node + 1])
            if node[0] == 1:
                break
            node = np.unique(node // 2)

    def find(self, mass: np.ndarray) -> np.ndarray:
        """Leaf index ``(M,)`` for each prefix mass ``(M,)`` in ``[0, total)``: the smallest
        ``i`` with ``sum(leaves[:i+1]) > mass``. One vectorised step per tree level."""
        mass = np.asarray(mass, dtype=np.float64).copy()
        node = np.ones(mass.shape, dtype=np.int64)
        for _ in range(self.depth):
            left = self.tree[2 * node]
            right = mass >= left
            mass -= np.where(right, left, 0.0)
            node = 2 * node + right
        leaf = node - self.size
        # float round-off may land past the last positive leaf: clamp into the filled range
        return np.minimum(leaf, self.capacity - 1)


class PrioritizedReplayBuffer(ReplayBuffer):
    """Proportional prioritised replay (Schaul et al., 2016).

    ``P(i) = p_i^alpha / sum_k p_k^alpha``; new rows get the largest priority seen so far.
    ``sample`` draws stratified (one uniform draw in each of ``B`` equal mass segments) and
    returns importance weights ``w_i = (N P(i))^-beta / max_k (N P(k))^-beta`` (the max is
    over stored rows, from the smallest priority). ``beta`` anneals linearly from ``beta``
    to ``beta_final`` over ``beta_steps`` calls of ``sample``. After a learning step call
    ``update_priorities(batch.indices, td_errors)``; priorities are ``|td| + eps``.
    """

    def __init__(self, capacity: int, obs_shape, action_shape, *, alpha: float = 0.6,
                 beta: float = 0.4, beta_final: float = 1.0, beta_steps: int = 100_000,
                 eps: float = 1e-6, **kwargs) -> None:
        if not (0.0 <= alpha):
            raise ValueError(f"alpha: expected >= 0, got {alpha!r}")
        if not (0.0 <= beta <= 1.0) or not (0.0 <= beta_final <= 1.0):
            raise ValueError(f"beta: expected beta and beta_final in [0, 1], got {beta!r}, "
                             f"{beta_final!r}")
        if beta_steps < 1:
            raise ValueError(f"beta_steps: expected >= 1, got {beta_steps!r}")
        if not eps > 0:
            raise ValueError(f"eps: expected > 0, got {eps!r}")
        self.tree = SumTree(capacity)
        super().__init__(capacity, obs_shape, action_shape, **kwargs)
        self.alpha = float(alpha)
        self.beta0 = float(beta)
        self.beta_final = float(beta_final)
        self.beta_steps = int(beta_steps)
        self.eps = float(eps)
        self.max_priority = 1.0
        self.n_sampled = 0

    @property
    def beta(self) -> float:
        frac = min(1.0, self.n_sampled / self.beta_steps)
        return self.beta0 + frac * (self.beta_final - self.beta0)

    def _on_write(self, idx: np.ndarray) -> None:
        self.tree.update(idx, np.full(idx.shape, self.max_priority ** self.alpha))

    def sample(self, batch_size: int, beta: float | None = None) -> ReplayBatch:
        """``batch_size`` rows with ``P(i)`` proportional to ``p_i^alpha``, with weights."""
        self._check_batch(batch_size)
        b = self.beta if beta is None else float(beta)
        if not 0.0 <= b <= 1.0:
            raise ValueError(f"beta: expected a value in [0, 1], got {beta!r}")
        total = self.tree.total
        seg = total / batch_size
        mass = (np.arange(batch_size) + self.rng.random(batch_size)) * seg
        idx = np.minimum(self.tree.find(np.minimum(mass, np.nextafter(total, 0.0))), self.size - 1)
        p = self.tree.tree[idx + self.tree.size] / total
        n = self.size
        w = (n * p) ** (-b)
        w_max = (n * self.tree.min / total) ** (-b)
        self.n_sampled += 1
        return self._gather(idx, w / w_max)

    def update_priorities(self, indices, td_errors) -> None:
        """``indices (M,)`` from ``batch.indices``; ``td_errors (M,)`` (numpy or tensor)."""
        if isinstance(indices, torch.Tensor):
            indices = indices.detach().cpu().numpy()
        if isinstance(td_errors, torch.Tensor):
            td_errors = td_errors.detach().float().cpu().numpy()
        pr = np.abs(np.asarray(td_errors, dtype=np.float64).reshape(-1)) + self.eps
        if not np.all(np.isfinite(pr)):
            raise ValueError("td_errors: non-finite value")
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if idx.shape != pr.shape:
            raise ValueError("td_errors: expected one value per index")
        if idx.size and (idx.min() < 0 or idx.max() >= self.size):
            raise ValueError("indices: out of the stored range")
        self.tree.update(idx, pr ** self.alpha)
        self.max_priority = max(self.max_priority, float(pr.max(initial=0.0)))
