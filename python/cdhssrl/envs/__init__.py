"""Gymnasium environments for the four benchmarks, registered on import.

===============================  ==========================================================
id                               benchmark
===============================  ==========================================================
``cdhssrl/CrossDomain-v0``       water_to_land, land_to_water, multi_transition (procedural
                                 coastal worlds or ``world="sandisland"``)
``cdhssrl/WaterNav-v0``          water surface with rocks, buoys and piers
``cdhssrl/DynamicWater-v0``      the same with moving vessels crossing the plan
``cdhssrl/LandNav-v0``           the real BARN worlds, the challenge's start and goal
===============================  ==========================================================

Every id also takes a world of the user's (``world=``: a PNG heightmap as
:class:`~cdhssrl.envs.worlds.Heightmap` or a dict, a :class:`~cdhssrl.world.Terrain`, a
BARN ``.npz`` or ``.world`` path) and a time limit derived from each episode's plan
(``time_limit="plan"``, the default on real maps); see :mod:`cdhssrl.envs.worlds`.

Example:
    >>> import gymnasium as gym
    >>> import cdhssrl.envs
    >>> env = gym.make("cdhssrl/CrossDomain-v0", dynamics="planar", task="water_to_land")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape == env.observation_space.shape
    True
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from .episodes import BENCHMARKS, SPLITS, split_ids, split_of
from .navigation import EnvParams, NavigationEnv
from .vector import BatchVecEnv, make_vec
from .worlds import Heightmap, PlanTimeLimit

IDS = {
    "cdhssrl/CrossDomain-v0": "crossdomain",
    "cdhssrl/WaterNav-v0": "water",
    "cdhssrl/DynamicWater-v0": "dynamic_water",
    "cdhssrl/LandNav-v0": "land",
}

for _id, _bench in IDS.items():
    if _id not in registry:
        # The time limit is the environment's own ``max_steps`` option (truncation in
        # the native core), so no TimeLimit wrapper is registered.
        register(id=_id, entry_point="cdhssrl.envs.navigation:NavigationEnv", kwargs={"benchmark": _bench})

__all__ = ["BENCHMARKS", "BatchVecEnv", "EnvParams", "Heightmap", "IDS", "NavigationEnv", "PlanTimeLimit", "SPLITS",
           "make_vec", "split_ids", "split_of"]
