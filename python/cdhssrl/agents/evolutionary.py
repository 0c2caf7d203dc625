"""The evolutionary planning baselines' shared part: plan a waypoint path per episode on
the cost map, then track it with the shared tracking controller.

:class:`EvolutionaryPlanner` (a :class:`~cdhssrl.agents.flat.FlatAgent`) plans for every
training member at the start of each of its episodes (``plan``: the method's evolution on
a :class:`~cdhssrl.agents.paths.PathProblem`) and drives it with its
:class:`~cdhssrl.agents.paths.PathTracker`. In evaluation :meth:`bind` (called after every
reset) plans for the episode; ``predict`` tracks. Like the reference controller these
planners read the map, the robot's pose and the vessels from the environment: planning
on a known chart is what the original methods do (docs/baselines.md).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch

from .collection import StepBatch
from .flat import FlatAgent, FlatConfig
from .paths import PathProblem, PathTracker

__all__ = ["EvoConfig", "EvolutionaryPlanner"]


@dataclasses.dataclass
class EvoConfig(FlatConfig):
    """Population, path and constraint settings shared by HEA-PPO and IMTCMO."""

    population: int = 24
    generations: int = 40
    n_waypoints: int = 10
    init_sigma: float = 3.0
    mutation_sigma: float = 1.0
    mutation_rate: float = 0.3
    energy_budget: float = 1.5
    cost_weight: float = 1.0
    penalty: float = 10.0

    def check(self) -> None:
        super().check()
        w = "agent"
        if self.population < 2:
            raise ValueError(f"{w}.population: expected an integer >= 2, got {self.population!r}")
        if self.generations < 1:
            raise ValueError(f"{w}.generations: expected an integer >= 1, got {self.generations!r}")
        if self.n_waypoints < 2:
            raise ValueError(f"{w}.n_waypoints: expected an integer >= 2, got {self.n_waypoints!r}")
        for k in ("init_sigma", "mutation_sigma", "energy_budget"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{w}.{k}: expected a positive value, got {getattr(self, k)!r}")
        for k in ("cost_weight", "penalty"):
            if getattr(self, k) < 0:
                raise ValueError(f"{w}.{k}: expected a value >= 0, got {getattr(self, k)!r}")
        if not 0 <= self.mutation_rate <= 1:
            raise ValueError(f"{w}.mutation_rate: expected a value in [0, 1], got {self.mutation_rate!r}")


class EvolutionaryPlanner(FlatAgent):
    """Plan per episode, then track (module docstring). Subclasses implement :meth:`plan`."""

    config_cls: ClassVar[type[FlatConfig]] = EvoConfig
    supported_actions: ClassVar[tuple[str, ...]] = ("box",)

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        self.plan_rng = np.random.default_rng([self.seed, 17])
        self._trackers: list[PathTracker] = []
        self._eval_tracker: PathTracker | None = None
        self.last_plan: dict[str, Any] = {}

    # ------------------------------------------------------------------ planning
    def problem(self, env: Any) -> PathProblem:
        return PathProblem.from_env(env, energy_budget=self.hp.energy_budget)

    def scalar_fitness(self, problem: PathProblem, f: np.ndarray, cv: np.ndarray) -> np.ndarray:
        """``length + cost_weight * cost + penalty * violation`` (smaller is better)."""
        return f[:, 0] + self.hp.cost_weight * f[:, 1] + self.hp.penalty * problem.total_violation(cv)

    def plan(self, problem: PathProblem, rng: np.random.Generator, *, learn: bool) -> np.ndarray:
        """The path ``(K, 2)`` for a problem (``learn``: during training)."""
        raise NotImplementedError

    def _plan_member(self, i: int) -> None:
        env = self.members[i]
        path = self.plan(self.problem(env), self.plan_rng, learn=True)
        while len(self._trackers) <= i:
            self._trackers.append(PathTracker())
        self._trackers[i].reset(env)
        self._trackers[i].set_path(path)

    # ------------------------------------------------------------------ training
    def on_reset(self, obs: np.ndarray, infos: Mapping[str, Any]) -> None:
        for i in range(self.n):
            self._plan_member(i)

    def act_batch(self, obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        return np.stack([self._trackers[i].act(obs[i]) for i in range(self.n)]).astype(np.float32)

    def observe(self, step: StepBatch) -> dict[str, float]:
        for i in np.flatnonzero(step.done):  # the member already runs its next episode
            self._plan_member(int(i))
        return {k: float(v) for k, v in self.last_plan.items()}

    # ------------------------------------------------------------------ acting
    def bind(self, env: Any) -> None:
        """Plans for the episode ``env`` was just reset to (seeded by the episode id)."""
        base = env.unwrapped
        rng = np.random.default_rng([self.seed, 23, int(base.spec_.episode)])
        path = self.plan(self.problem(base), rng, learn=False)
        self._eval_tracker = PathTracker()
        self._eval_tracker.reset(env)
        self._eval_tracker.set_path(path)

    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        if self._eval_tracker is None:
            raise RuntimeError(f"{self.name}: plans on the episode's map; call bind(env) after each reset "
                               "(cdhssrl.evaluation.evaluate does it)")
        return self._eval_tracker.act(self.check_obs(obs)), None

    def generators(self) -> dict[str, np.random.Generator]:
        return {"plan": self.plan_rng}
