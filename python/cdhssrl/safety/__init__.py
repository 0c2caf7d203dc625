"""The safety layer (SCCC's safety half): constraint rows, projection, risk, wrappers.

- :mod:`~cdhssrl.safety.constraints`: rows ``A a <= b`` on the normalised command from
  the state (native builder), each with its kind (:data:`KINDS`).
- :mod:`~cdhssrl.safety.projection`: the paper's Eq. 18 by OSQP, one persistent
  warm-started problem per environment (:class:`SafetyProjector`, :class:`BatchProjector`),
  and an exact differentiable projection for torch (:func:`project_torch`).
- :mod:`~cdhssrl.safety.risk`: P(collision or grounding | s, a) (Eq. 19), analytic,
  calibrated or learned online, and reliability curves.
- :mod:`~cdhssrl.safety.wrappers`: gymnasium wrappers :class:`SafetyProjection` and
  :class:`RiskShaping`.
- :mod:`~cdhssrl.safety.policies`: random and adversarial test policies.
"""

from __future__ import annotations

from .constraints import ConstraintBuilder, Rows, SafetyParams, make_safety_params
from .kinds import KIND_CODES, KINDS
from .policies import AdversarialPolicy, RandomPolicy
from .projection import (
    STATUSES,
    BatchProjector,
    BatchRecord,
    ProjectionRecord,
    SafetyProjector,
    project_torch,
)
from .risk import OnlineRiskClassifier, RiskModel, label_events, reliability
from .wrappers import RiskShaping, SafetyProjection, SafetyProjectionVec

__all__ = [
    "KINDS",
    "KIND_CODES",
    "STATUSES",
    "AdversarialPolicy",
    "BatchProjector",
    "BatchRecord",
    "ConstraintBuilder",
    "OnlineRiskClassifier",
    "ProjectionRecord",
    "RandomPolicy",
    "RiskModel",
    "RiskShaping",
    "Rows",
    "SafetyParams",
    "SafetyProjection",
    "SafetyProjectionVec",
    "SafetyProjector",
    "label_events",
    "make_safety_params",
    "project_torch",
    "reliability",
]
