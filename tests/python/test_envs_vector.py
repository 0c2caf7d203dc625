"""Tests for the batch vector environment (cdhssrl.envs.vector).

The reference is gymnasium's own :class:`~gymnasium.vector.SyncVectorEnv` over N single
:class:`NavigationEnv` in ``SAME_STEP`` autoreset mode: with the same seeds and actions the
native batch (N members in one call, GIL released) must return bitwise the same
observations, rewards, flags and infos (``final_obs`` / ``final_info`` included).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from cdhssrl.envs import BatchVecEnv, NavigationEnv, make_vec
from cdhssrl.episodes import EpisodeLog

from test_envs import BACKENDS, GOAL_EPISODE, bits_equal

N = 3


def _actions(seed: int, n: int, m: int = N) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = np.stack([rng.uniform(-0.3, 1.2, (n, m)), rng.uniform(-1.2, 1.2, (n, m))], axis=-1)
    return a.astype(np.float32)


def _sync(dynamics: str, **kwargs: Any) -> SyncVectorEnv:
    return SyncVectorEnv([lambda: NavigationEnv("crossdomain", dynamics=dynamics, **kwargs) for _ in range(N)],
                         autoreset_mode=AutoresetMode.SAME_STEP)


def _run(venv: gym.vector.VectorEnv, seed: int, n: int, options: dict | None = None) -> list[tuple]:
    out: list[tuple] = [venv.reset(seed=seed, options=options)]
    for a in _actions(seed, n, venv.num_envs):
        out.append(venv.step(a))
    return out


@pytest.mark.parametrize("dynamics", BACKENDS)
def test_batch_equals_single_envs(dynamics: str) -> None:
    """Bitwise equal to N single environments, across autoresets (short time limit)."""
    steps = 70 if dynamics == "ode" else 110
    kw = {"max_steps": 25 if dynamics == "ode" else 40}
    venv = make_vec("cdhssrl/CrossDomain-v0", N, dynamics=dynamics, **kw)
    assert isinstance(venv, BatchVecEnv) and venv.num_envs == N
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    got = _run(venv, 7, steps)
    ref = _run(_sync(dynamics, **kw), 7, steps)
    n_done = 0
    for k, (g, r) in enumerate(zip(got, ref)):
        assert bits_equal(g, r), f"entry {k} differs"
        if k and (g[2] | g[3]).any():
            n_done += int((g[2] | g[3]).sum())
    assert n_done >= N  # every member went through at least one autoreset
    assert len(venv.finished_episodes) == n_done
    for log in venv.finished_episodes:
        assert isinstance(log, EpisodeLog)
        log.validate()


def test_autoreset_same_step_layout() -> None:
    venv = make_vec("crossdomain", N, dynamics="planar", max_steps=5)
    obs0, info0 = venv.reset(seed=0, options={"episode": GOAL_EPISODE})
    assert obs0.shape == (N, venv.single_observation_space.shape[0]) and obs0.dtype == np.float32
    assert np.array_equal(info0["episode"], [GOAL_EPISODE] * N) and info0["_episode"].all()
    a = np.zeros((N, 2), np.float32)
    for k in range(4):
        obs, rew, term, trunc, info = venv.step(a)
        assert not (term | trunc).any() and "final_obs" not in info
        assert set(info) >= {"cost", "collision", "grounding", "rollover", "violation", "domain", "mode",
                             "switched", "transition", "energy", "distance", "_cost"}
    obs, rew, term, trunc, info = venv.step(a)
    assert trunc.all() and not term.any()
    assert info["_final_obs"].all() and info["_final_info"].all()
    for i in range(N):
        assert info["final_obs"][i].shape == obs[i].shape and info["final_obs"][i].dtype == np.float32
    fi = info["final_info"]
    assert np.array_equal(fi["termination"], ["time_limit"] * N) and fi["_episode_log"].all()
    assert all(isinstance(x, EpisodeLog) and x.steps == 5 for x in fi["episode_log"])
    # The main infos of a reset member are its reset info (new episode drawn).
    assert info["_episode"].all() and "cost" not in info  # every member reset: no step info left
    assert np.array_equal(fi["cost"], [0.0] * N) and fi["_cost"].all()
    assert np.array_equal(obs[0], venv.envs[0]._obs)


def test_threads_do_not_change_results() -> None:
    a = _run(make_vec("crossdomain", 4, dynamics="ode", threads=1, max_steps=30), 3, 45)
    b = _run(make_vec("crossdomain", 4, dynamics="ode", threads=2, max_steps=30), 3, 45)
    assert bits_equal(a, b)


def test_out_of_range_actions_clipped_like_single() -> None:
    venv_a = make_vec("crossdomain", 2, dynamics="planar")
    venv_b = make_vec("crossdomain", 2, dynamics="planar")
    for v in (venv_a, venv_b):
        v.reset(seed=1, options={"episode": GOAL_EPISODE})
    for _ in range(10):
        ra = venv_a.step(np.full((2, 2), 5.0))
        rb = venv_b.step(np.ones((2, 2)))
        assert bits_equal(ra, rb)
    assert np.array_equal(ra[4]["energy"], [2.0, 2.0])


@pytest.mark.parametrize("bad", [np.zeros((N, 3)), np.zeros((N + 1, 2)), np.zeros(2), np.zeros((N, 2, 1)),
                                 np.full((N, 2), np.nan), np.array([[0.0, 0.0]] * (N - 1) + [[np.inf, 0.0]])])
def test_bad_actions_rejected(bad: np.ndarray) -> None:
    venv = make_vec("crossdomain", N, dynamics="planar")
    with pytest.raises(RuntimeError, match="before reset"):
        venv.step(np.zeros((N, 2)))
    venv.reset(seed=0, options={"episode": GOAL_EPISODE})
    with pytest.raises(ValueError, match="actions"):
        venv.step(bad)
    venv.step(np.zeros((N, 2)))  # still usable


def test_agent_mode_control_equals_single_envs() -> None:
    """mode_control="agent": Dict actions (modes (n,), commands (n, 2)), bitwise equal to
    gymnasium's SyncVectorEnv over single environments, mode switches included."""
    kw = {"max_steps": 40, "mode_control": "agent"}
    rng = np.random.default_rng(3)
    acts = [{"mode": rng.integers(0, 3, N), "command": rng.uniform(-1, 1, (N, 2)).astype(np.float32)}
            for _ in range(90)]
    got_env = make_vec("crossdomain", N, dynamics="planar", **kw)
    ref_env = _sync("planar", **kw)
    got = [got_env.reset(seed=5)] + [got_env.step(a) for a in acts]
    ref = [ref_env.reset(seed=5)] + [ref_env.step(a) for a in acts]
    for k, (g, r) in enumerate(zip(got, ref)):
        assert bits_equal(g, r), f"entry {k} differs"
    assert sum(int(g[4].get("switched", np.zeros(N)).sum()) for g in got[1:]) > 0  # the modes were used
    with pytest.raises(ValueError, match="mode"):
        got_env.step({"mode": np.full(N, 3), "command": np.zeros((N, 2))})
    with pytest.raises(ValueError, match="dict"):
        got_env.step(np.zeros((N, 2)))


def test_bad_construction() -> None:
    with pytest.raises(ValueError, match="num_envs"):
        make_vec("crossdomain", 0)
    with pytest.raises(ValueError, match="benchmark"):
        make_vec("cdhssrl/Nowhere-v0", 2)


def test_cross_tracks_are_the_members_cross_tracks() -> None:
    from cdhssrl.envs import make_vec

    kw = {"dynamics": "planar", "episodes": [0, 1, 2, 3, 4, 5], "max_steps": 150, "replan_distance": 0.3}
    venv = make_vec("cdhssrl/CrossDomain-v0", 4, **kw)
    venv.reset(seed=0)
    for _ in range(30):
        venv.step(np.tile([[0.8, 0.6]], (4, 1)))
    batch = venv._batch
    expected = [batch.env(i).cross_track for i in range(len(batch))]
    np.testing.assert_array_equal(batch.cross_tracks(), expected)
    assert batch.cross_tracks().shape == (4,)
