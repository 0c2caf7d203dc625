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

__all__ = ["CdhssrlError", "__version__"]


def __getattr__(name: str):  # type: ignore[no-untyped-def]
    # The native extension is loaded on first use, so the pure-Python modules
    # (e.g. cdhssrl.safety) import without it (PYTHONPATH=python on a source tree).
    if name in ("__version__", "CdhssrlError"):
        from . import _core

        return _core.__version__ if name == "__version__" else _core.CdhssrlError
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
