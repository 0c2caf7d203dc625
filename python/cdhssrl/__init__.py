"""cdhssrl: safe cross-domain navigation for tracked amphibious robots.

The native core (terrain, cost map, planners) lives in the private extension
``cdhssrl._core``; use the public modules ``cdhssrl.world``, ``cdhssrl.costmap``,
``cdhssrl.planning``, ``cdhssrl.datasets`` and ``cdhssrl.scenarios``.
"""

from __future__ import annotations

import os as _os

# Developer hook: CDHSSRL_CORE_DIR names a CMake build folder holding a freshly built
# _core extension, so the sources under python/ can be tested without reinstalling.
_core_dir = _os.environ.get("CDHSSRL_CORE_DIR")
if _core_dir:
    __path__.insert(0, _os.path.abspath(_core_dir))  # type: ignore[name-defined]

__all__ = ["CdhssrlError", "__version__", "register_envs"]

# The gymnasium ids of the four benchmarks (cdhssrl.envs.IDS holds the same mapping;
# a test checks they agree). Registered here, by entry-point string, so `import cdhssrl`
# is enough for gym.make("cdhssrl/...") without loading the native core or the envs.
_GYM_IDS = {
    "cdhssrl/CrossDomain-v0": "crossdomain",
    "cdhssrl/WaterNav-v0": "water",
    "cdhssrl/DynamicWater-v0": "dynamic_water",
    "cdhssrl/LandNav-v0": "land",
}


def register_envs() -> None:
    """Registers the benchmarks' gymnasium ids (idempotent; done on ``import cdhssrl``)."""
    from gymnasium.envs.registration import register, registry

    for env_id, bench in _GYM_IDS.items():
        if env_id not in registry:
            # The time limit is the environment's own max_steps (truncation in the native
            # core), so no TimeLimit wrapper is registered (as in cdhssrl.envs).
            register(id=env_id, entry_point="cdhssrl.envs.navigation:NavigationEnv", kwargs={"benchmark": bench})


register_envs()


def __getattr__(name: str):  # type: ignore[no-untyped-def]
    # The native extension is loaded on first use, so the pure-Python modules
    # (e.g. cdhssrl.safety) import without it (PYTHONPATH=python on a source tree).
    if name in ("__version__", "CdhssrlError"):
        from . import _core

        return _core.__version__ if name == "__version__" else _core.CdhssrlError
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
