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
- :mod:`.collection`: the training vector environment (``make_train_vec``) and n-step
  storage (``NStepWriter``) shared by CD-HSSRL and the baselines.
- :mod:`.flat`: :class:`FlatAgent`, the base of the flat baselines (vectorised collection,
  rule-based mode switch, optional projection, the discrete adapter), and its configs.
- :mod:`.discrete`: the discrete action adapter (``DiscreteActions``, masks from the
  safety rows), rows of the current state (``RowSource``) and their info wrappers.
- :mod:`.paths`, :mod:`.evolutionary`: waypoint paths on the cost map, operators,
  NSGA-II selection, the path tracker; the plan-then-track base.
- Baselines (docs/baselines.md): :mod:`.hea_ppo` (``hea_ppo``), :mod:`.imtcmo`
  (``imtcmo``), :mod:`.barriernet` (``barriernet``), :mod:`.ph_drl` (``ph_drl``),
  :mod:`.value_based` (``ddqn``, ``rlca``, ``apf_d3qnper``, ``apf_dqn``, ``mp_dql``),
  :mod:`.morl` (``morl``), :mod:`.i_ddpg` (``i_ddpg``), :mod:`.ippo` (``ippo``), :mod:`.clppo_gic` (``clppo_gic``).

See docs/agents.md.
"""

from __future__ import annotations

from .base import Agent, AgentConfig, EnvFactory, EpisodeTracker, capture_rng, restore_rng
from .registry import available_agents, get_agent, register_agent
from .reference import ReferenceAgent, ReferenceConfig
from .cdhssrl_agent import ABLATIONS, CDHSSRL, METHOD_CLASSES, CDHSSRLConfig  # noqa: E402
from .hssp import HSSP, OptionTransition, smdp_return, switching_loss
from .options import LAND, N_OPTIONS, TRANSITION, WATER, OptionTracker, termination_reason
from .collection import NStepWriter, StepBatch, make_train_vec
from .discrete import ActionMaskInfo, DiscreteActions, RowSource, RowsInfo
from .flat import FlatAgent, FlatConfig, OffPolicyConfig
from .hea_ppo import HEAPPO, HEAPPOConfig
from .imtcmo import IMTCMO, IMTCMOConfig
from .barriernet import BarrierNet, BarrierNetConfig
from .ph_drl import PHDRL, PHDRLConfig
from .value_based import (APFD3QNPER, APFDQN, DDQN, MPDQL, RLCA, APFD3QNPERConfig, APFDQNConfig, DDQNConfig,
                          MPDQLConfig, RLCAConfig)
from .morl import MORL, MORLConfig
from .i_ddpg import IDDPG, IDDPGConfig
from .clppo_gic import CLPPOGIC, CLPPOGICConfig, IntegralCompensator
from .ippo import IPPO, IPPOConfig

#: The baselines of issue #11 registered so far (docs/baselines.md).
BASELINES = ("hea_ppo", "imtcmo", "barriernet", "ph_drl", "ddqn", "rlca", "apf_d3qnper", "apf_dqn", "mp_dql", "morl",
             "i_ddpg", "ippo", "clppo_gic")

__all__ = ["ABLATIONS", "ActionMaskInfo", "Agent", "APFD3QNPER", "APFD3QNPERConfig", "APFDQN", "APFDQNConfig",
           "CLPPOGIC", "CLPPOGICConfig", "DDQN", "DDQNConfig", "IDDPG", "IDDPGConfig", "IPPO", "IPPOConfig", "MORL", "MORLConfig", "MPDQL", "MPDQLConfig", "RLCA", "RLCAConfig", "AgentConfig", "available_agents", "BarrierNet",
           "BarrierNetConfig", "BASELINES", "capture_rng", "CDHSSRL", "CDHSSRLConfig", "DiscreteActions",
           "EnvFactory", "EpisodeTracker", "FlatAgent", "FlatConfig", "get_agent", "HEAPPO", "HEAPPOConfig",
           "HSSP", "IMTCMO", "IntegralCompensator", "IMTCMOConfig", "LAND", "make_train_vec", "METHOD_CLASSES", "N_OPTIONS",
           "NStepWriter", "OffPolicyConfig", "OptionTracker", "OptionTransition", "PHDRL", "PHDRLConfig",
           "ReferenceAgent", "ReferenceConfig", "register_agent", "restore_rng", "RowsInfo", "RowSource",
           "smdp_return", "StepBatch", "switching_loss", "termination_reason", "TRANSITION", "WATER"]
