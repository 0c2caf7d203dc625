"""IMTCMO: constrained multi-objective evolution of waypoint paths, tracked (``imtcmo``).

Reading (after MTCMO, Qiao et al., IEEE TEVC 27(3); docs/baselines.md): two populations
evolve together on the objectives (length, cost integral, energy) of
:class:`~cdhssrl.agents.paths.PathProblem`:

- the *main* population under the real constraints (constrained domination: feasible
  beats infeasible, smaller violation beats larger);
- the *auxiliary* population under an epsilon relaxation, ``eps_t = eps_0 (1 - t / T)^cp``
  (:func:`relaxation`), shrinking monotonically to 0 at the last generation, so it first
  explores through infeasible regions and then joins the constrained front;
- each generation both populations breed (binary tournament on rank, one-point
  crossover, Gaussian mutation of the interior waypoints) and the offspring of both go
  to the environmental selection (NSGA-II: rank, then crowding) of both (the knowledge
  transfer of the multitasking framework).

The path tracked is the knee point of the main population's first front (the feasible
members, or the least-violating one if none is feasible). Nothing is learned: like the
reference it trains for zero steps and the runner only evaluates it.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from .evolutionary import EvoConfig, EvolutionaryPlanner
from .paths import (PathProblem, apply_operator, initial_population, knee_point, nondominated_ranks,
                    nsga2_select, tournament)
from .registry import register_agent

__all__ = ["IMTCMO", "IMTCMOConfig", "relaxation"]


def relaxation(t: int | np.ndarray, generations: int, eps0: float, cp: float) -> np.ndarray | float:
    """``eps_0 (1 - t / T)^cp`` for generation ``t`` of ``T``: non-increasing, 0 at ``t = T``."""
    frac = np.clip(1.0 - np.asarray(t, dtype=np.float64) / float(generations), 0.0, 1.0)
    out = float(eps0) * frac ** float(cp)
    return float(out) if np.ndim(out) == 0 else out


@dataclasses.dataclass
class IMTCMOConfig(EvoConfig):
    """EvoConfig plus the relaxation: ``eps0_fraction`` x the initial auxiliary
    population's largest violation is ``eps_0``; ``cp`` its exponent."""

    eps0_fraction: float = 1.0
    cp: float = 2.0

    def check(self) -> None:
        super().check()
        if not self.eps0_fraction >= 0:
            raise ValueError(f"agent.eps0_fraction: expected a value >= 0, got {self.eps0_fraction!r}")
        if not self.cp > 0:
            raise ValueError(f"agent.cp: expected a positive value, got {self.cp!r}")


class IMTCMO(EvolutionaryPlanner):
    """The two-population constrained evolution (module docstring)."""

    config_cls: ClassVar[type[EvoConfig]] = IMTCMOConfig
    trainable = False

    def _breed(self, pop: np.ndarray, f: np.ndarray, cv: np.ndarray, eps: float, rng: np.random.Generator,
               problem: PathProblem) -> np.ndarray:
        hp = self.hp
        score = nondominated_ranks(f, problem.total_violation(cv), eps).astype(np.float64)
        a = pop[tournament(score, len(pop), rng)]
        b = pop[tournament(score, len(pop), rng)]
        child = apply_operator("crossover", a, b, rng, hp.mutation_sigma)
        child = apply_operator("gaussian_mutation", child, child, rng, hp.mutation_sigma, hp.mutation_rate)
        return problem.clip(child)

    def plan(self, problem: PathProblem, rng: np.random.Generator, *, learn: bool) -> np.ndarray:
        hp = self.hp
        P, T = int(hp.population), int(hp.generations)
        main = initial_population(problem, P, hp.n_waypoints, hp.init_sigma, rng)
        aux = initial_population(problem, P, hp.n_waypoints, hp.init_sigma, rng)
        fm, cm = problem.evaluate(main)
        fa, ca = problem.evaluate(aux)
        eps0 = hp.eps0_fraction * float(problem.total_violation(ca).max())
        self.eps_history = []
        for t in range(T):
            eps = relaxation(t, T, eps0, hp.cp)
            self.eps_history.append(eps)
            off = np.concatenate([self._breed(main, fm, cm, 0.0, rng, problem),
                                  self._breed(aux, fa, ca, eps, rng, problem)])
            fo, co = problem.evaluate(off)
            pm, fmm, cmm = np.concatenate([main, off]), np.concatenate([fm, fo]), np.concatenate([cm, co])
            keep = nsga2_select(fmm, problem.total_violation(cmm), P, 0.0)
            main, fm, cm = pm[keep], fmm[keep], cmm[keep]
            eps_next = relaxation(t + 1, T, eps0, hp.cp)
            pa, faa, caa = np.concatenate([aux, off]), np.concatenate([fa, fo]), np.concatenate([ca, co])
            keep = nsga2_select(faa, problem.total_violation(caa), P, eps_next)
            aux, fa, ca = pa[keep], faa[keep], caa[keep]
        return self.choose(main, fm, cm, problem)

    def choose(self, pop: np.ndarray, f: np.ndarray, cv: np.ndarray, problem: PathProblem) -> np.ndarray:
        """The knee point of the feasible first front (else the least-violating path)."""
        v = problem.total_violation(cv)
        feas = np.flatnonzero(v <= 0)
        if len(feas) == 0:
            i = int(np.argmin(v))
            self.last_plan = {"plan_feasible": 0.0, "plan_length": float(f[i, 0]), "plan_violation": float(v[i])}
            return pop[i].copy()
        ranks = nondominated_ranks(f[feas])
        front = feas[ranks == 0]
        i = int(front[knee_point(f[front])])
        self.last_plan = {"plan_feasible": 1.0, "plan_length": float(f[i, 0]), "plan_violation": 0.0}
        return pop[i].copy()

    def method_state(self) -> dict[str, Any]:
        return {}


register_agent("imtcmo", IMTCMO, overwrite=True)
