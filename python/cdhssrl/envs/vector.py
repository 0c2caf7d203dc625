"""A vector environment over the native batch core: N environments, one native step call.

Physics, sensing and rewards of all N environments run in one call of
:class:`cdhssrl._core.envs.BatchEnvCore` with the GIL released, on a small thread pool
(both cores by default); Python only does the per-episode bookkeeping (resets, replans,
infos), with the members' own code, so every member behaves exactly (bitwise) like a
single :class:`NavigationEnv`. Autoreset follows gymnasium's ``SAME_STEP`` mode and its
info layout (as :class:`gymnasium.vector.SyncVectorEnv` builds it): every info key is an
array over the members with a ``"_key"`` mask; when an episode ends, the returned
observation is the next episode's first, the last one is in ``infos["final_obs"][i]``,
the last step's info in ``infos["final_info"]`` (a dict of arrays with masks, holding
the ``episode_log``), and the member's main infos are its reset info.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import _core
from .episodes import EpisodeSpec
from .navigation import NavigationEnv

#: Columns of the native batch result (``BatchEnvCore.step``), the EnvStep fields of the same names.
_FIELDS = tuple(_core.envs.BATCH_FIELDS)
_INT_FIELDS = ("termination", "mode", "domain", "rule_mode")
_BOOL_FIELDS = ("terminated", "truncated", "violation", "collision", "grounding", "rollover", "switched",
                "forbidden")


class _Result:
    """A row of the batch result array, read like a native EnvStep."""

    __slots__ = _FIELDS

    def __init__(self, row: np.ndarray) -> None:
        for name, v in zip(_FIELDS, row.tolist()):
            setattr(self, name, int(v) if name in _INT_FIELDS else (v > 0.5 if name in _BOOL_FIELDS else v))


def _batch_infos(members: list[dict[str, Any] | None], n: int) -> dict[str, Any]:
    """Batches per-member info dicts exactly as gymnasium's ``VectorEnv._add_info`` does
    member by member (arrays typed by the first value, ``"_key"`` masks, dicts recursively,
    ``final_obs`` as an object array), in one pass per key."""
    keys: dict[str, None] = {}
    for inf in members:
        if inf:
            keys.update(dict.fromkeys(inf))
    out: dict[str, Any] = {}
    for key in keys:
        have = [inf is not None and key in inf for inf in members]
        first = members[have.index(True)][key]  # type: ignore[index]
        if key != "final_obs" and isinstance(first, dict):
            sub = [inf[key] if h else None for inf, h in zip(members, have)]  # type: ignore[index]
            arr: Any = _batch_infos(sub, n)
        else:
            t = type(first)
            if key == "final_obs":
                arr = np.full(n, None, dtype=object)
            elif t in (int, float, bool) or issubclass(t, np.number):
                arr = np.zeros(n, dtype=t)
            elif isinstance(first, np.ndarray):
                arr = np.zeros((n, *first.shape), dtype=first.dtype)
            else:
                arr = np.full(n, None, dtype=object)
            for i, h in enumerate(have):
                if h:
                    arr[i] = members[i][key]  # type: ignore[index]
        out[key] = arr
        out[f"_{key}"] = np.array(have, dtype=np.bool_)
    return out


class BatchVecEnv(VectorEnv):
    """N :class:`NavigationEnv` members stepped together by the native batch core.

    Args:
        benchmark: as :class:`NavigationEnv`.
        num_envs: number of environments.
        threads: native worker threads (default 2, the machine's cores).
        **kwargs: every other :class:`NavigationEnv` argument (the same for all members).

    Attributes:
        finished_episodes: the :class:`~cdhssrl.episodes.EpisodeLog` of every finished
            episode, in order. It grows until the caller clears it (about 55 MiB per
            million steps, benchmarks/soak_envs.py ``--keep-logs``): clear it after
            reading, or read the logs from ``infos["final_info"]`` instead.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, benchmark: str = "crossdomain", num_envs: int = 4, *, threads: int = 2, **kwargs: Any):
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs: expected a positive integer, got {num_envs!r}")
        self.num_envs = num_envs
        self._batch = _core.envs.BatchEnvCore(threads)
        self.envs = [NavigationEnv(benchmark, **kwargs) for _ in range(num_envs)]
        for i, env in enumerate(self.envs):
            env._new_core = self._core_factory(i)  # type: ignore[method-assign]
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.obs_layout = self.envs[0].obs_layout
        n = self.single_observation_space.shape[0]
        self._obs = np.zeros((num_envs, n), dtype=np.float32)
        self._out = np.zeros((num_envs, len(_FIELDS)), dtype=np.float64)
        self.finished_episodes: list[Any] = []
        self._started = False

    def _core_factory(self, i: int) -> Any:
        def make(spec: EpisodeSpec) -> Any:
            env = self.envs[i]
            args = (spec.terrain, spec.costmap.domain, spec.costmap.lethal, env._robot, env._sim_cfg, env._params)
            if i < len(self._batch):
                self._batch.replace(i, *args)
            else:
                while len(self._batch) < i:  # members reset out of order: placeholders are replaced later
                    self._batch.append(*args)
                self._batch.append(*args)
            return self._batch.env(i)

        return make

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        seeds = seed if isinstance(seed, list) else [None if seed is None else seed + i for i in range(self.num_envs)]
        infos: dict[str, Any] = {}
        for i, env in enumerate(self.envs):
            obs, info = env.reset(seed=seeds[i], options=options)
            self._obs[i] = obs
            infos = self._add_info(infos, info, i)
        self._started = True
        return self._obs.copy(), infos

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("step() called before reset()")
        modes = None
        if self.envs[0].mode_control == "agent":
            if not isinstance(actions, dict) or set(actions) != {"mode", "command"}:
                raise ValueError("actions: expected a dict with keys 'mode' (n,) and 'command' (n, 2)")
            modes = np.asarray(actions["mode"])
            if modes.shape != (self.num_envs,) or not np.issubdtype(modes.dtype, np.integer) \
                    or modes.min() < 0 or modes.max() > 2:
                raise ValueError(f"actions['mode']: expected ({self.num_envs},) integers in 0..2, got {modes!r}")
            modes = modes.astype(np.int32)
            actions = actions["command"]
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions: expected shape ({self.num_envs}, 2), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("actions: contain NaN or infinite values")
        self._batch.step(a, modes, self._obs, self._out)
        out = self._out
        rewards = out[:, 0].copy()
        terminated = out[:, 1] > 0.5
        truncated = out[:, 2] > 0.5
        obs = self._obs.copy()
        members: list[dict[str, Any] | None] = []
        finals: list[dict[str, Any] | None] = []
        for i, env in enumerate(self.envs):
            # The member's own bookkeeping (replans, transition events, distance, episode
            # log), exactly as its step() would do it; then gymnasium's SAME_STEP layout.
            env._obs[:] = obs[i]
            o, _, done_t, done_tr, info = env._after_step(_Result(out[i]))
            if done_t or done_tr:
                self.finished_episodes.append(info["episode_log"])
                finals.append({"final_obs": o, "final_info": info})
                o, info = env.reset()
                obs[i] = o
                self._obs[i] = o
            else:
                finals.append(None)
            members.append(info)
        infos = _batch_infos(members, self.num_envs)
        if any(f is not None for f in finals):
            infos.update(_batch_infos(finals, self.num_envs))
        return obs, rewards, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()


def make_vec(env_id_or_benchmark: str = "crossdomain", num_envs: int = 4, **kwargs: Any) -> BatchVecEnv:
    """A vector environment over the native batch simulator.

    Args:
        env_id_or_benchmark: a registered id (``"cdhssrl/CrossDomain-v0"``) or a benchmark name.
        num_envs: number of environments.
        **kwargs: :class:`BatchVecEnv` / :class:`NavigationEnv` arguments.

    Example:
        >>> venv = make_vec("cdhssrl/CrossDomain-v0", 2, dynamics="planar")
        >>> obs, _ = venv.reset(seed=0)
        >>> obs.shape[0]
        2
    """
    from . import IDS

    bench = IDS.get(env_id_or_benchmark, env_id_or_benchmark)
    return BatchVecEnv(bench, num_envs, **kwargs)


__all__ = ["BatchVecEnv", "make_vec"]
_ = gym  # gymnasium is the vector API's home; imported for type users
