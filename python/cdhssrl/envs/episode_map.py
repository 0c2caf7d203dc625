"""The map of a logged episode, for figures: its world rebuilt from the episode id."""

from __future__ import annotations

from typing import Any

__all__ = ["episode_map"]


def episode_map(log: Any) -> tuple[Any, Any, Any]:
    """``(domain, extent, obstacles)`` of a logged episode's world, rebuilt from its id and
    the environment settings the evaluation recorded in ``log.extra["env"]``; three Nones
    when they were not recorded (obstacles None when their grid differs from the domain's)."""
    from .navigation import NavigationEnv

    info = log.extra.get("env")
    if not isinstance(info, dict):
        return None, None, None
    env = NavigationEnv(info["benchmark"], task=info.get("task"), dynamics=info.get("dynamics", "ode"),
                        split="test", **dict(info.get("env") or {}))
    try:
        env.reset(options={"episode": int(log.episode)})
        spec = env.spec_
        obstacles = getattr(spec.terrain, "obstacles", None)
        domain = spec.costmap.domain
        if obstacles is not None and getattr(obstacles, "shape", None) != domain.shape:
            obstacles = None
        return domain, spec.terrain.extent, obstacles
    finally:
        env.close()
