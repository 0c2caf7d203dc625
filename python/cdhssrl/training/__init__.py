"""Training infrastructure shared by every learning method (see docs/training.md).

- :mod:`.methods`: the :class:`Method` protocol and the registry (``register_method``,
  ``get_method``); the built-in ``reference`` method.
- :mod:`.config`: :class:`TrainConfig`, the ``smoke | quick | paper`` presets, :func:`load_config`.
- :mod:`.checkpoint`: :class:`CheckpointManager` (``last.pt``, ``best.pt``, ``manifest.json``).
- :mod:`.logging`: :class:`CsvLogger` and a dependency-free :class:`TensorBoardWriter`.
- :mod:`.progress`: the progress bar.
- :mod:`.runner`: :func:`train`.
"""

from __future__ import annotations

from .checkpoint import CheckpointManager, load_checkpoint
from .config import PRESETS, TrainConfig, load_config, load_preset, resolve_device
from .logging import CsvLogger, TensorBoardWriter
from .methods import (
    EpisodeTracker,
    Method,
    ReferenceMethod,
    available_methods,
    capture_rng,
    get_method,
    load_builtin_methods,
    register_method,
    restore_rng,
)
from .progress import ProgressBar
from .runner import RunResult, evaluate_method, make_env_factory, train

__all__ = [
    "PRESETS",
    "CheckpointManager",
    "CsvLogger",
    "EpisodeTracker",
    "Method",
    "ProgressBar",
    "ReferenceMethod",
    "RunResult",
    "TensorBoardWriter",
    "TrainConfig",
    "available_methods",
    "capture_rng",
    "evaluate_method",
    "get_method",
    "load_builtin_methods",
    "load_checkpoint",
    "load_config",
    "load_preset",
    "make_env_factory",
    "register_method",
    "resolve_device",
    "restore_rng",
    "train",
]
