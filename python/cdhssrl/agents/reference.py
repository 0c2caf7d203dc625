"""The classical reference controller as an agent (``reference``).

It does not learn: zero training steps; the runner evaluates it and writes a checkpoint
holding its parameters, so ``cdhssrl train`` / ``eval`` run end to end. Its configuration
is :class:`ReferenceConfig`, the fields of :class:`~cdhssrl.controllers.ReferenceParams`.

It is the one privileged agent: it reads the plan, the map and the true pose from the
environment it is bound to (:meth:`ReferenceAgent.bind`, called by the evaluation after
every reset), as documented in :mod:`cdhssrl.controllers.reference`. It is a baseline
showing that each benchmark is solvable, not a competitor under the same information, and
it is never part of a learned policy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from ..controllers import ReferenceController, ReferenceParams
from .base import Agent, AgentConfig
from .registry import register_agent

__all__ = ["ReferenceAgent", "ReferenceConfig"]

ReferenceConfig = dataclasses.make_dataclass(
    "ReferenceConfig",
    [(f.name, f.type, dataclasses.field(default=f.default)) for f in dataclasses.fields(ReferenceParams)],
    bases=(AgentConfig,),
    namespace={"__doc__": "Typed configuration of the reference agent: the ReferenceParams fields."},
)


class ReferenceAgent(Agent):
    """The reference controller (pure pursuit along the CD-GRP plan) behind the agent API."""

    config_cls = ReferenceConfig
    trainable = False

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        self.params = self.hp.to_dict()
        self._controller = ReferenceController(**self.params)  # validates

    def train_step(self) -> dict[str, float]:
        return {}

    @property
    def env_steps(self) -> int:
        return 0

    def bind(self, env: Any) -> None:
        self._controller.reset(env)

    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        if self._controller.env is None:
            raise RuntimeError("reference: the privileged reference needs bind(env) after each reset "
                               "(cdhssrl.evaluation.evaluate does it)")
        return self._controller.act(obs), None

    def state_dict(self) -> dict[str, Any]:
        return {"params": dict(self.params)}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.params = dict(state["params"])
        self._controller = ReferenceController(**self.params)


register_agent("reference", ReferenceAgent, overwrite=True)
