"""HEA-PPO: PPO as a hyper-heuristic choosing evolutionary operators (``hea_ppo``).

Reading (DESIGN.md; the paper was not found, REFERENCE.md names NSGA-II-DQN as the
closest analogue; docs/baselines.md): a population of waypoint paths evolves on the
episode's cost map (:class:`~cdhssrl.agents.paths.PathProblem`) under an energy budget;
at every generation a PPO policy (the hyper-heuristic) picks one low-level operator of
:data:`~cdhssrl.agents.paths.OPERATORS` from features of the search state; the operator
makes ``population`` offspring from binary-tournament parents, and the best
``population`` of parents and offspring survive (elitist). Fitness (smaller is better):
``length + cost_weight * cost + penalty * violation`` (lethal metres and the energy over
the budget). The hyper-heuristic's reward is the relative improvement of the best
fitness in the generation, ``(F_best_before - F_best_after) / F_best_initial``; an
episode of the hyper-heuristic is one planning run of ``generations`` steps. The best path
is tracked by the shared tracking controller.

Search-state features (:data:`FEATURES`): generation progress, best / mean / spread of
the fitness relative to the initial best, the feasible fraction, the best path's energy
over the budget and lethal metres over the straight-line length, the generations since
the last improvement (over ``generations``), and the last operator one-hot.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np
import torch

from ..rl import CategoricalActor, RolloutBuffer, ValueCritic, make_generator, ppo_update
from .evolutionary import EvoConfig, EvolutionaryPlanner
from .paths import OPERATORS, PathProblem, apply_operator, initial_population, tournament
from .registry import register_agent

__all__ = ["FEATURES", "HEAPPO", "HEAPPOConfig", "search_features"]

FEATURES = ("progress", "best", "mean", "spread", "feasible", "energy_ratio", "lethal_ratio", "stagnation",
            *(f"last_{o}" for o in OPERATORS))


def search_features(gen: int, generations: int, F: np.ndarray, F0: float, feasible: np.ndarray,
                    energy_ratio: float, lethal_ratio: float, stagnation: int, last_op: int | None) -> np.ndarray:
    """The hyper-heuristic's observation (:data:`FEATURES`), float32."""
    s = max(abs(F0), 1e-9)
    onehot = np.zeros(len(OPERATORS), dtype=np.float32)
    if last_op is not None:
        onehot[last_op] = 1.0
    head = [gen / generations, F.min() / s, F.mean() / s, F.std() / s, float(np.mean(feasible)),
            min(energy_ratio, 10.0), min(lethal_ratio, 10.0), stagnation / generations]
    return np.concatenate([np.asarray(head, dtype=np.float32), onehot])


@dataclasses.dataclass
class HEAPPOConfig(EvoConfig):
    """EvoConfig plus the hyper-heuristic's PPO (``hh_*``): runs per update, epochs,
    minibatch, learning rate, clip, entropy, GAE and discount, network sizes."""

    hh_runs_per_update: int = 4
    hh_epochs: int = 4
    hh_minibatch: int = 32
    hh_lr: float = 3e-4
    hh_clip: float = 0.2
    hh_ent_coef: float = 0.01
    hh_vf_coef: float = 0.5
    hh_gamma: float = 0.99
    hh_gae_lambda: float = 0.95
    hh_hidden_sizes: tuple[int, ...] = (64, 64)

    def check(self) -> None:
        super().check()
        w = "agent"
        for k in ("hh_runs_per_update", "hh_epochs", "hh_minibatch"):
            if getattr(self, k) < 1:
                raise ValueError(f"{w}.{k}: expected an integer >= 1, got {getattr(self, k)!r}")
        if self.hh_minibatch > self.hh_runs_per_update * self.generations:
            raise ValueError(f"{w}.hh_minibatch: {self.hh_minibatch} exceeds the rollout "
                             f"hh_runs_per_update x generations = {self.hh_runs_per_update * self.generations}")
        for k in ("hh_lr", "hh_clip"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{w}.{k}: expected a positive value, got {getattr(self, k)!r}")
        for k in ("hh_gamma", "hh_gae_lambda"):
            if not 0 <= getattr(self, k) <= 1:
                raise ValueError(f"{w}.{k}: expected a value in [0, 1], got {getattr(self, k)!r}")
        if not self.hh_hidden_sizes or any(h < 1 for h in self.hh_hidden_sizes):
            raise ValueError(f"{w}.hh_hidden_sizes: expected a non-empty list of positive integers, "
                             f"got {self.hh_hidden_sizes!r}")


class HEAPPO(EvolutionaryPlanner):
    """The PPO hyper-heuristic over the operator library (module docstring)."""

    config_cls: ClassVar[type[EvoConfig]] = HEAPPOConfig

    def __init__(self, config: Any, env_factory: Any, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        hp = self.hp
        gen = make_generator(self.seed + 31)
        nf = len(FEATURES)
        hidden = tuple(hp.hh_hidden_sizes)
        self.hh_actor = CategoricalActor(nf, len(OPERATORS), hidden, generator=gen).to(device)
        self.hh_critic = ValueCritic(nf, hidden, generator=gen).to(device)
        self.hh_opt = torch.optim.Adam(list(self.hh_actor.parameters()) + list(self.hh_critic.parameters()),
                                       lr=hp.hh_lr, eps=1e-5)
        self.hh_sample = make_generator(self.seed + 37)
        T = int(hp.hh_runs_per_update * hp.generations)
        self.rollout = RolloutBuffer(T, 1, nf, (), gamma=hp.hh_gamma, gae_lambda=hp.hh_gae_lambda,
                                     action_dtype=np.int64)
        self.hh_updates = 0
        self.op_counts = np.zeros(len(OPERATORS), dtype=np.int64)
        self._hh_stats: dict[str, float] = {}

    # ------------------------------------------------------------------ the hyper-heuristic
    @torch.no_grad()
    def choose_operator(self, feat: np.ndarray, deterministic: bool) -> tuple[int, float, float]:
        x = torch.as_tensor(feat[None], dtype=torch.float32, device=self.device)
        a, logp = self.hh_actor.sample(x, deterministic=deterministic, generator=self.hh_sample)
        return int(a[0]), float(logp[0]), float(self.hh_critic(x)[0])

    def plan(self, problem: PathProblem, rng: np.random.Generator, *, learn: bool) -> np.ndarray:
        hp = self.hp
        P, T = int(hp.population), int(hp.generations)
        pop = initial_population(problem, P, hp.n_waypoints, hp.init_sigma, rng)
        f, cv = problem.evaluate(pop)
        F = self.scalar_fitness(problem, f, cv)
        F0 = float(F.min())
        last_op: int | None = None
        stagnation = 0
        straight = max(float(np.hypot(*(problem.goal - problem.start))), 1e-9)
        total_r = 0.0
        for g in range(T):
            b = int(np.argmin(F))
            feat = search_features(g, T, F, F0, problem.total_violation(cv) <= 0, f[b, 2] / problem.budget,
                                   cv[b, 0] / straight, stagnation, last_op)
            op, logp, value = self.choose_operator(feat, deterministic=not learn)
            parents = pop[tournament(F, P, rng)]
            mates = pop[tournament(F, P, rng)]
            child = problem.clip(apply_operator(op, parents, mates, rng, hp.mutation_sigma, hp.mutation_rate))
            fc, cc = problem.evaluate(child)
            Fc = self.scalar_fitness(problem, fc, cc)
            allp, allf, allc, allF = (np.concatenate([pop, child]), np.concatenate([f, fc]),
                                      np.concatenate([cv, cc]), np.concatenate([F, Fc]))
            keep = np.argsort(allF, kind="stable")[:P]
            before = float(F.min())
            pop, f, cv, F = allp[keep], allf[keep], allc[keep], allF[keep]
            r = (before - float(F.min())) / max(abs(F0), 1e-9)
            stagnation = 0 if r > 0 else stagnation + 1
            total_r += r
            last_op = op
            if learn:
                self.op_counts[op] += 1
                self.rollout.add(feat[None], np.array([op]), np.array([r]), np.array([float(g == T - 1)]),
                                 np.array([value]), np.array([logp]))
                if self.rollout.full:
                    self._update()
        b = int(np.argmin(F))
        v = problem.total_violation(cv)
        self.last_plan = {"plan_feasible": float(v[b] <= 0), "plan_length": float(f[b, 0]),
                          "plan_improvement": total_r}
        return pop[b].copy()

    def _update(self) -> None:
        hp = self.hp
        self.rollout.compute_returns_and_advantages(np.zeros(1), np.ones(1))  # runs end with the rollout
        out = ppo_update(self.hh_actor, self.hh_critic, self.hh_opt, self.rollout, clip=hp.hh_clip,
                         vf_coef=hp.hh_vf_coef, ent_coef=hp.hh_ent_coef, epochs=hp.hh_epochs,
                         minibatch=hp.hh_minibatch, generator=self.rng)
        self.rollout.reset()
        self.hh_updates += 1
        self._hh_stats = {f"hh_{k}": float(out[k]) for k in ("policy_loss", "value_loss", "entropy", "approx_kl")}

    def observe(self, step: Any) -> dict[str, float]:
        out = super().observe(step)
        u = self.op_counts / max(int(self.op_counts.sum()), 1)
        return {**out, **self._hh_stats, "hh_updates": float(self.hh_updates),
                **{f"op_{name}": float(u[i]) for i, name in enumerate(OPERATORS)}}

    # ------------------------------------------------------------------ state
    def method_state(self) -> dict[str, Any]:
        return {"actor": self.hh_actor.state_dict(), "critic": self.hh_critic.state_dict(),
                "opt": self.hh_opt.state_dict(), "updates": self.hh_updates,
                "op_counts": self.op_counts.tolist(), "sample": self.hh_sample.get_state()}

    def load_method_state(self, state: Any) -> None:
        self.hh_actor.load_state_dict(state["actor"])
        self.hh_critic.load_state_dict(state["critic"])
        self.hh_opt.load_state_dict(state["opt"])
        self.hh_updates = int(state["updates"])
        self.op_counts = np.asarray(state["op_counts"], dtype=np.int64)
        self.hh_sample.set_state(state["sample"])
        self.rollout.reset()  # a partial rollout is not kept across a resume


register_agent("hea_ppo", HEAPPO, overwrite=True)
