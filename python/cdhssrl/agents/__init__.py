"""CD-HSSRL agents (paper Sections 3.4-3.7), registered as training methods.

- :mod:`.options`: the options (physical modes) and their termination rule.
- :mod:`.hssp`: the high-level option policy ``pi_H``, clipped PPO on option transitions.
- :mod:`.sccc`: the low-level option-conditioned SAC policy ``pi_L`` and the safety layer.
- :mod:`.cdhssrl_method`: :class:`CDHSSRL` (Algorithm 1) and the ablations, registered as
  ``cdhssrl``, ``a1_no_planner``, ``a2_flat``, ``a3_no_projection``, ``a4_no_risk`` and
  ``a5_no_switch_reg``.

See docs/agents.md.
"""

from __future__ import annotations

from .cdhssrl_method import ABLATIONS, AGENT_DEFAULTS, CDHSSRL, METHOD_CLASSES, CDHSSRLController
from .hssp import HSSP, OptionTransition, smdp_return, switching_loss
from .options import LAND, N_OPTIONS, TRANSITION, WATER, OptionTracker, termination_reason
from .sccc import SCCC, SafetyLayer

__all__ = ["ABLATIONS", "AGENT_DEFAULTS", "CDHSSRL", "HSSP", "LAND", "METHOD_CLASSES", "N_OPTIONS", "SCCC",
           "TRANSITION", "WATER", "CDHSSRLController", "OptionTracker", "OptionTransition", "SafetyLayer",
           "smdp_return", "switching_loss", "termination_reason"]
