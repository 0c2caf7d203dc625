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

try:
    from . import _core  # noqa: E402
except ImportError as _core_import_error:  # pure-Python subpackages (cdhssrl.rl) still import
    _core_missing = _core_import_error

    def __getattr__(name: str):  # type: ignore[no-untyped-def]
        """Raises the extension's ImportError when a native name is used without it."""
        if name in ("__version__", "CdhssrlError"):
            raise ImportError(
                f"cdhssrl.{name} needs the native extension cdhssrl._core, which did not "
                f"import ({_core_missing}); build it or set CDHSSRL_CORE_DIR"
            ) from _core_missing
        raise AttributeError(f"module 'cdhssrl' has no attribute {name!r}")

else:
    __version__ = _core.__version__
    CdhssrlError = _core.CdhssrlError

__all__ = ["CdhssrlError", "__version__"]
