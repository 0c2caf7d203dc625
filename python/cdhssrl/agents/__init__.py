"""The agents layer: the one agent API, the method registry and the methods.

- :mod:`.base`: :class:`Agent` (``learn`` / ``predict`` / ``save`` / ``load``, SB3's shape),
  :class:`AgentConfig` (typed per-method configurations), episode tracking, RNG capture.
- :mod:`.registry`: ``register_agent``, ``get_agent``, ``available_agents``.
- :mod:`.reference`: the privileged reference controller as an agent (``reference``).
- :mod:`.options`: the options (physical modes) and their termination rule.
- :mod:`.hssp`: the high-level option policy ``pi_H``, clipped PPO on option transitions.
- :mod:`.cdhssrl_agent`: :class:`CDHSSRL` (Algorithm 1, vectorised) and the ablations,
  registered as ``cdhssrl``, ``a1_no_planner``, ``a2_flat``, ``a3_no_projection``,
  ``a4_no_risk`` and ``a5_no_switch_reg``.

See docs/agents.md.
"""

from __future__ import annotations

from .base import Agent, AgentConfig, EnvFactory, EpisodeTracker, capture_rng, restore_rng
from .registry import available_agents, get_agent, register_agent
from .reference import ReferenceAgent, ReferenceConfig
from .cdhssrl_agent import ABLATIONS, CDHSSRL, METHOD_CLASSES, CDHSSRLConfig  # noqa: E402
from .hssp import HSSP, OptionTransition, smdp_return, switching_loss
from .options import LAND, N_OPTIONS, TRANSITION, WATER, OptionTracker, termination_reason

__all__ = ["ABLATIONS", "Agent", "AgentConfig", "CDHSSRL", "CDHSSRLConfig", "EnvFactory", "EpisodeTracker", "HSSP",
           "LAND", "METHOD_CLASSES", "N_OPTIONS", "OptionTracker", "OptionTransition", "ReferenceAgent",
           "ReferenceConfig", "TRANSITION", "WATER", "available_agents", "capture_rng", "get_agent",
           "register_agent", "restore_rng", "smdp_return", "switching_loss", "termination_reason"]
