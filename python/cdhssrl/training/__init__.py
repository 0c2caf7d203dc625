"""Training infrastructure shared by every learning method (see docs/training.md).

The agent API and the method registry live in the agents layer
(:mod:`cdhssrl.agents`: ``Agent``, ``get_agent``, ``register_agent``); training imports
them, never the other way round.

- :mod:`.config`: :class:`TrainConfig`, the ``smoke | quick | paper`` presets, :func:`load_config`.
- :mod:`.checkpoint`: :class:`CheckpointManager` (``last.pt``, ``best.pt``, ``manifest.json``).
- :mod:`.logging`: :class:`CsvLogger` and a dependency-free :class:`TensorBoardWriter`.
- :mod:`.progress`: the progress bar.
- :mod:`.runner`: :func:`train`.
"""

from __future__ import annotations

from .checkpoint import CheckpointManager, load_agent, load_checkpoint, save_agent
from .config import PRESETS, TrainConfig, load_config, load_preset, resolve_device
from .logging import CsvLogger, TensorBoardWriter
from .progress import ProgressBar
from .runner import RunResult, evaluate_method, make_env_factory, train

__all__ = [
    "PRESETS",
    "CheckpointManager",
    "CsvLogger",
    "ProgressBar",
    "RunResult",
    "TensorBoardWriter",
    "TrainConfig",
    "evaluate_method",
    "load_agent",
    "load_checkpoint",
    "load_config",
    "load_preset",
    "make_env_factory",
    "resolve_device",
    "save_agent",
    "train",
]
