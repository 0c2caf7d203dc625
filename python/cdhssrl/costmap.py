"""The cross-domain cost map: layers D, S, F, O, the lethal mask and the fusion G.

``G = alpha D + beta S + delta F + eta O`` with every layer in [0, 1]; the layer laws and
default weights are documented on :class:`CostMapParams` and in docs/architecture.md.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ._core import costmap as _c
from ._io import atomic_write_bytes
from .world import Terrain

CostMap = _c.CostMap
CostMapParams = _c.CostMapParams

_PARAM_NAMES = tuple(n for n in dir(CostMapParams()) if not n.startswith("_") and n != "validate")


def make_params(**overrides: Any) -> CostMapParams:
    """Cost-map parameters with the given fields overridden.

    Raises:
        TypeError: an unknown field name.
        ValueError: a field out of its valid range (named in the message).
    """
    params = CostMapParams()
    for key, value in overrides.items():
        if key not in _PARAM_NAMES:
            raise TypeError(f"unknown cost-map parameter {key!r}; known: {', '.join(_PARAM_NAMES)}")
        try:
            # modes: the robot's three ModeConfig (kept as given); every other field a number
            setattr(params, key, list(value) if key == "modes" else float(value))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{key}: expected {'three ModeConfig' if key == 'modes' else 'a number'}, "
                             f"got {value!r}") from exc
    params.validate()
    return params


def build_cost_map(terrain: Terrain, params: CostMapParams | None = None, **overrides: Any) -> CostMap:
    """Builds the fused cost map over a terrain.

    Args:
        terrain: the world.
        params: parameters (default: documented defaults), further overridden by keywords.
        **overrides: any :class:`CostMapParams` field, e.g. ``alpha=0.5``.

    Example:
        >>> import numpy as np
        >>> from cdhssrl.world import Terrain
        >>> cm = build_cost_map(Terrain(np.zeros((8, 8)) + 1.0, 0.5))
        >>> bool(cm.lethal.any())
        False
    """
    if not isinstance(terrain, _w_terrain_type()):
        raise TypeError(f"terrain: expected a cdhssrl.world.Terrain, got {type(terrain).__name__}")
    if params is None:
        params = make_params(**overrides)
    elif overrides:
        merged = {n: getattr(params, n) for n in _PARAM_NAMES}
        merged.update(overrides)
        params = make_params(**merged)
    else:
        params.validate()
    return CostMap(terrain, params)


def _w_terrain_type() -> type:
    from ._core import world

    return world.Terrain



def export_nav2(costmap: CostMap, stem: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Writes the cost map in the ROS map_server format: ``stem.pgm`` and ``stem.yaml``.

    The PGM holds Nav2 cost values (0 free .. 252, 253 inscribed or lethal slope,
    254 obstacle; 255 "unknown" is never written since every cell is known) and the
    YAML uses ``mode: raw`` so that map_server passes the values through unchanged.
    Image row 0 is the north (max y) edge, as map_server expects.

    Returns:
        The paths of the PGM and the YAML file.
    """
    stem = Path(stem)
    costs = np.ascontiguousarray(costmap.nav2_costs()[::-1], dtype=np.uint8)
    ny, nx = costs.shape
    geom = costmap.geometry
    pgm = stem.with_suffix(".pgm")
    yml = stem.with_suffix(".yaml")
    header = f"P5\n# cdhssrl cost map (Nav2 cost values)\n{nx} {ny}\n255\n".encode("ascii")
    atomic_write_bytes(pgm, header + costs.tobytes())
    meta = {
        "image": pgm.name,
        "mode": "raw",
        "resolution": float(geom.resolution),
        "origin": [float(geom.x0), float(geom.y0), 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.25,
    }
    atomic_write_bytes(yml, yaml.safe_dump(meta, sort_keys=False).encode("utf-8"))
    return pgm, yml


__all__ = ["CostMap", "CostMapParams", "build_cost_map", "export_nav2", "make_params"]
