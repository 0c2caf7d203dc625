"""Configuration files shipped with the package (``presets/{smoke,quick,paper}.yaml``).

:func:`load_preset_agent` reads a preset's ``agent`` section (the CD-HSSRL family's
defaults) for code below the training layer (benchmarks, agents); the training layer's
:func:`cdhssrl.training.load_preset` reads and checks whole presets.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

__all__ = ["PRESET_DIR", "load_preset_agent"]

PRESET_DIR = Path(__file__).resolve().parent / "presets"


def load_preset_agent(name: str) -> dict[str, Any]:
    """The ``agent`` section of preset ``name`` (``smoke`` | ``quick`` | ``paper``)."""
    path = PRESET_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ValueError(f"preset: unknown preset {name!r}; expected one of smoke, quick, paper")
    with open(path, encoding="utf-8") as fh:
        data = yaml.safe_load(fh) or {}
    return dict(data.get("agent") or {})
