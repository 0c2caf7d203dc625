"""Test policies for the safety layer: random and adversarial commands.

- :class:`RandomPolicy`: a uniform random command in [-1, 1]^2, held for ``hold`` steps
  (so it travels instead of jittering in place), from a seeded generator.
- :class:`AdversarialPolicy`: full speed at the nearest obstacle cell of the map (exact
  map knowledge), steering at it with a proportional turn command; with no obstacle
  within ``search_radius`` it heads for the nearest no-go shore cell, else drives
  straight. Unprojected, it collides in most episodes that have an obstacle in reach;
  through the projection it probes the barrier rows as hard as a policy can.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..controllers.base import Controller

__all__ = ["AdversarialPolicy", "RandomPolicy"]


def _require_auto(c: Controller) -> None:
    if c.mode_control != "auto":
        raise ValueError("env: these test policies command (v, omega) only; use mode_control='auto'")


class RandomPolicy(Controller):
    """Uniform random commands held for ``hold`` steps (seeded)."""

    def __init__(self, seed: int = 0, hold: int = 10) -> None:
        super().__init__()
        if isinstance(hold, bool) or not isinstance(hold, int) or hold < 1:
            raise ValueError(f"hold: expected a positive integer, got {hold!r}")
        self.rng = np.random.default_rng(seed)
        self.hold = hold
        self._t = 0
        self._a = np.zeros(2, dtype=np.float32)

    def reset(self, env: Any) -> None:
        super().reset(env)
        _require_auto(self)
        self._t = 0

    def act(self, obs: np.ndarray) -> Any:
        if self._t % self.hold == 0:
            self._a = self.rng.uniform(-1.0, 1.0, 2).astype(np.float32)
        self._t += 1
        return self._a.copy()


class AdversarialPolicy(Controller):
    """Full speed at the nearest obstacle (or no-go shore) cell of the map."""

    def __init__(self, search_radius: float = 15.0, turn_gain: float = 2.0) -> None:
        super().__init__()
        self.search_radius = float(search_radius)
        self.turn_gain = float(turn_gain)
        self._targets: np.ndarray | None = None

    def reset(self, env: Any) -> None:
        super().reset(env)
        _require_auto(self)
        spec = self.env.spec_
        t = spec.terrain
        g = spec.costmap.geometry
        obs_cells = np.argwhere(np.asarray(t.obstacles) > 0)
        if len(obs_cells) == 0:
            obs_cells = np.argwhere(np.asarray(spec.costmap.lethal) > 0)
        self._targets = np.column_stack([g.x0 + (obs_cells[:, 1] + 0.5) * g.resolution,
                                         g.y0 + (obs_cells[:, 0] + 0.5) * g.resolution]) if len(obs_cells) else None

    def act(self, obs: np.ndarray) -> Any:
        x, y, yaw = self.env.robot_pose
        a = np.array([1.0, 0.0], dtype=np.float32)
        if self._targets is not None:
            d2 = (self._targets[:, 0] - x) ** 2 + (self._targets[:, 1] - y) ** 2
            k = int(np.argmin(d2))
            if d2[k] <= self.search_radius ** 2:
                tx, ty = self._targets[k]
                err = math.atan2(ty - y, tx - x) - yaw
                err = (err + math.pi) % (2 * math.pi) - math.pi
                a[1] = float(np.clip(self.turn_gain * err, -1.0, 1.0))
        return a
