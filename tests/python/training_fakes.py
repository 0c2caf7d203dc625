"""A tiny fake learning method for the training-infrastructure tests (not a test module).

``FakeMethod`` drives one environment with a random policy drawn from its numpy
Generator and "learns" a parameter ``w`` by a torch random walk, one environment step per
``train_step``; ``agent.sleep`` (seconds per step) slows it down for the kill test.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from dataclasses import dataclass

from cdhssrl.agents import Agent, AgentConfig, EpisodeTracker, capture_rng, register_agent, restore_rng


@dataclass
class FakeConfig(AgentConfig):
    sleep: float = 0.0


class FakeMethod(Agent):
    config_cls = FakeConfig

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        self.sleep = float(self.hp.sleep)
        self.rng = np.random.default_rng(config.seed)
        self.env = env_factory("train")
        self.w = torch.tensor([0.5, 0.0], dtype=torch.float64)
        self.tracker = EpisodeTracker()
        self._steps = 0
        self._obs = None

    def train_step(self) -> dict[str, float]:
        if self._obs is None:
            self._obs, _ = self.env.reset(seed=int(self.rng.integers(2**31)))
        action = self.rng.uniform(-1, 1, size=2).astype(np.float32)
        self._obs, r, term, trunc, info = self.env.step(action)
        if term or trunc:
            self.tracker.add_info(info)
            self._obs = None
        self.w += 0.01 * torch.randn(2, dtype=torch.float64)
        self._steps += 1
        if self.sleep:
            time.sleep(self.sleep)
        return {"env_steps": 1, "reward": float(r), "w0": float(self.w[0])}

    @property
    def env_steps(self) -> int:
        return self._steps

    def state_dict(self) -> dict[str, Any]:
        return {"w": self.w.clone(), "steps": self._steps, "tracker": self.tracker.state_dict(),
                "rng": capture_rng({"policy": self.rng}), "array": np.arange(3.0)}

    def load_state_dict(self, state: Any) -> None:
        self.w = state["w"].clone().to(torch.float64)
        self._steps = int(state["steps"])
        self.tracker.load_state_dict(state["tracker"])
        restore_rng(state["rng"], {"policy": self.rng})
        self._obs = None  # environments cannot be restored mid-episode

    def predict(self, obs: Any, info: Any = None, state: Any = None, deterministic: bool = True) -> Any:
        assert np.shape(obs) == self.env.observation_space.shape
        return np.tanh(self.w.numpy()).astype(np.float32), None

    def close(self) -> None:
        self.env.close()


register_agent("fake", FakeMethod, overwrite=True)
