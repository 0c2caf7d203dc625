"""Safety layer: constraint kinds and the safety projection of actions (paper Eq. 18)."""

from __future__ import annotations

from .kinds import KIND_CODES, KINDS
from .projection import (
    STATUSES,
    BatchProjector,
    BatchRecord,
    ProjectionRecord,
    SafetyProjector,
    project_torch,
)

__all__ = [
    "KINDS",
    "KIND_CODES",
    "STATUSES",
    "BatchProjector",
    "BatchRecord",
    "ProjectionRecord",
    "SafetyProjector",
    "project_torch",
]
