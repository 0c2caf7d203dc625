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

from cdhssrl.controllers import Controller
from cdhssrl.training import EpisodeTracker, Method, capture_rng, register_method, restore_rng


class FakeController(Controller):
    def __init__(self, w: np.ndarray) -> None:
        super().__init__()
        self.w = np.asarray(w, dtype=np.float64)

    def act(self, obs: np.ndarray) -> np.ndarray:
        self._check_bound(obs)
        return np.tanh(self.w).astype(np.float32)


class FakeMethod(Method):
    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        self.sleep = float(config.agent.get("sleep", 0.0))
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

    def controller(self) -> Controller:
        return FakeController(self.w.numpy().copy())

    def close(self) -> None:
        self.env.close()


register_method("fake", FakeMethod, overwrite=True)
