"""The amphibious world: terrain grids, materials and domains.

A :class:`Terrain` holds an elevation grid (m) on square cells, a water surface, a
material id per cell (see :func:`material_table`) and a static obstacle mask. Grids are
numpy arrays shaped ``(ny, nx)`` indexed ``[iy, ix]``; the centre of cell ``(iy, ix)``
is ``(x0 + (ix + 0.5) res, y0 + (iy + 0.5) res)``.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from ._core import world as _w

if TYPE_CHECKING:
    import numpy as np

Domain = _w.Domain
Material = _w.Material
GridGeometry = _w.GridGeometry
material_table = _w.material_table
#: Steepest slope (rad) the best mode climbs on a material at a water depth (the cost
#: map's lethal-slope rule): ``climbable_slope(material, depth, RobotParams().modes)``.
climbable_slope = _w.climbable_slope

#: Domain codes used in every domain grid.
WATER, TRANSITION, LAND = 0, 1, 2
DOMAIN_NAMES = ("water", "transition", "land")


class Terrain(_w.Terrain):
    """Elevation grid with water surface, materials and obstacles.

    Args:
        elevation: ``(ny, nx)`` float array of elevations in metres, finite.
        resolution: cell edge in metres, > 0.
        origin: ``(x0, y0)`` of the grid's lower-left corner in metres.
        water_level: initial (uniform) water surface in metres.
        materials: ``(ny, nx)`` material ids (default: all grass).
        obstacles: ``(ny, nx)`` 0/1 static obstacle mask (default: none).

    Change logs:
        - 0.1.0: ``from_heightmap`` (PNG heightmaps).

    Example:
        >>> import numpy as np
        >>> t = Terrain(np.zeros((4, 5)) - 1.0, resolution=0.5)
        >>> t.shape, float(t.depth[0, 0])
        ((4, 5), 1.0)
    """

    def __repr__(self) -> str:
        ny, nx = self.shape
        return (
            f"Terrain(shape=({ny}, {nx}), resolution={self.resolution}, origin={self.origin}, "
            f"water_level={self.water_level})"
        )

    @classmethod
    def from_heightmap(
        cls,
        path: str | os.PathLike[str],
        *,
        resolution: float,
        z_min: float | None = None,
        z_max: float | None = None,
        vertical_scale: float | None = None,
        z_offset: float | None = None,
        water_level: float = 0.0,
        origin: tuple[float, float] | None = None,
        materials: str | np.ndarray | None = "auto",
        obstacles: np.ndarray | None = None,
    ) -> Terrain:
        """Builds a terrain from an 8- or 16-bit greyscale PNG heightmap.

        Elevation is ``z_min + (z_max - z_min) * v / vmax`` (vmax 255 or 65535), or with
        ``vertical_scale`` and ``z_offset``: ``z_offset + vertical_scale * v / vmax``.
        Image row 0 is the north edge; grid row 0 is the south edge, so rows are flipped
        (see :mod:`cdhssrl.datasets.heightmap`).

        Args:
            path: the PNG file.
            resolution: metres per pixel, > 0.
            z_min, z_max: elevation (m) of pixel value 0 and of vmax.
            vertical_scale, z_offset: the alternative pair (give one pair).
            water_level: water surface (m).
            origin: lower-left corner (m); None centres the map on (0, 0) like Gazebo.
            materials: ``"auto"`` (by elevation, wetness and slope), an id array in grid
                order, or None (all grass).
            obstacles: 0/1 mask in grid order, or None.

        Raises:
            FileNotFoundError: no such file.
            ValueError: a bad argument, or a corrupt or non-greyscale PNG (file named).

        Example:
            >>> from cdhssrl.datasets import data_path
            >>> t = Terrain.from_heightmap(data_path("sandisland", "heightmap.png"),
            ...                            resolution=0.916, z_min=-9.0, z_max=1.0)
            >>> t.shape
            (513, 513)
        """
        from .datasets.heightmap import load_heightmap

        return load_heightmap(
            path, resolution=resolution, z_min=z_min, z_max=z_max, vertical_scale=vertical_scale,
            z_offset=z_offset, water_level=water_level, origin=origin, materials=materials,
            obstacles=obstacles, terrain_cls=cls,
        )

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of the grid in metres."""
        ny, nx = self.shape
        x0, y0 = self.origin
        r = self.resolution
        return (x0, x0 + nx * r, y0, y0 + ny * r)


__all__ = [
    "DOMAIN_NAMES",
    "Domain",
    "GridGeometry",
    "LAND",
    "Material",
    "TRANSITION",
    "Terrain",
    "WATER",
    "climbable_slope",
    "material_table",
]
