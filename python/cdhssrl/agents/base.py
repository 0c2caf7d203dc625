"""The one agent API every method implements (Stable-Baselines3's shape), and its helpers.

::

    agent = get_agent("cdhssrl")(config, env_factory, device)   # config: a TrainConfig
    agent.learn(100_000, callback=None)        # callback(agent, stats) -> False stops
    action, state = agent.predict(obs, info, state, deterministic=True)
    agent.save("run/agent.pt");  agent = Agent.load("run/agent.pt")

A policy is a function of ``(observation, info)``: whatever it needs (the domain under the
robot, the plan's waypoint index, the option in force) comes through the environment's
observation and ``info`` or the policy's own ``state``, never from private environment
state, so an agent runs under wrappers, :func:`cdhssrl.envs.make_vec` and SB3 VecEnvs.
Wrappers that belong to the method (the safety projection of CD-HSSRL) are applied by
:meth:`Agent.wrap_env`, which training and evaluation both call.

The one exception is the privileged reference controller (:mod:`.reference`), which reads
the plan and the map from the environment: it uses the :meth:`Agent.bind` hook, which the
evaluation calls after every reset and which learned agents leave alone.

Hyperparameters are typed dataclasses (:class:`AgentConfig` subclasses), one per method,
built from the ``agent`` section of a :class:`~cdhssrl.training.TrainConfig` by
:meth:`AgentConfig.from_mapping`: an unknown key or a value of the wrong type raises
``ValueError`` naming it.
"""

from __future__ import annotations

import abc
import dataclasses
import json
import math
import random
import types
import typing
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

__all__ = ["Agent", "AgentConfig", "EnvFactory", "EpisodeTracker", "capture_rng", "restore_rng", "to_device"]

#: ``env_factory(split="train", **kwargs) -> NavigationEnv``: the run's benchmark, task,
#: dynamics and ``config.env`` arguments, with ``kwargs`` on top (e.g. ``episodes=``).
EnvFactory = Callable[..., Any]


# ---------------------------------------------------------------------- typed configs
def _type_ok(value: Any, tp: Any) -> bool:
    origin = typing.get_origin(tp)
    if tp is Any:
        return True
    if origin in (typing.Union, types.UnionType):
        return any(_type_ok(value, a) for a in typing.get_args(tp))
    if tp is type(None):
        return value is None
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if tp is float:
        return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) \
            and math.isfinite(float(value))
    if tp is str:
        return isinstance(value, str)
    if origin in (tuple, list):
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            return False
        inner = args[0] if args else Any
        return all(_type_ok(v, inner) for v in value)
    return isinstance(value, tp)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


@dataclasses.dataclass
class AgentConfig:
    """Base of the typed per-method configurations (fields with defaults only).

    Subclasses may override :meth:`check` for range checks (call ``super().check()``).
    """

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | None, *, where: str = "agent") -> AgentConfig:
        """The configuration from a mapping (the ``agent`` section): defaults for missing keys.

        Raises:
            ValueError: an unknown key (listing the known ones), or a value of the wrong type.
        """
        values = dict(values or {})
        hints = typing.get_type_hints(cls)
        known = cls.field_names()
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {unknown} for {cls.__name__}; known: {', '.join(known)}")
        kw: dict[str, Any] = {}
        for k, v in values.items():
            tp = hints[k]
            if not _type_ok(v, tp):
                raise ValueError(f"{where}.{k}: expected {_type_name(tp)}, got {type(v).__name__} {v!r}")
            if typing.get_origin(tp) in (tuple,) or tp is tuple:
                v = tuple(v)
            kw[k] = float(v) if tp is float else (int(v) if tp is int else v)
        cfg = cls(**kw)
        cfg.check()
        return cfg

    def check(self) -> None:
        """Range checks (subclasses); raise ``ValueError`` naming the field."""

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(dataclasses.asdict(self)))


def positive(where: str, **values: float) -> None:
    """``ValueError`` naming the first value that is not > 0."""
    for k, v in values.items():
        if not v > 0:
            raise ValueError(f"{where}.{k}: expected a positive value, got {v!r}")


def in_range(where: str, name: str, value: float, lo: float, hi: float) -> None:
    if not lo <= value <= hi:
        raise ValueError(f"{where}.{name}: expected a value in [{lo}, {hi}], got {value!r}")


# ---------------------------------------------------------------------- the agent
class Agent(abc.ABC):
    """A method (CD-HSSRL, an ablation, a baseline, the reference), as the runner drives it.

    Subclasses set :attr:`config_cls` and implement the abstract members. ``state_dict``
    must hold only tensors, numbers, strings, None, lists/tuples and dicts of them, so that
    checkpoints load with ``torch.load(weights_only=True)``; it includes the agent's random
    state (:func:`capture_rng`) so a resumed run continues deterministically.

    Class attributes:
        config_cls: the method's typed configuration (an :class:`AgentConfig` dataclass).
        trainable: False for agents without training (the runner only evaluates them).
        name: the registered name (set by :func:`~cdhssrl.agents.register_agent`).
    """

    config_cls: ClassVar[type[AgentConfig]] = AgentConfig
    trainable: ClassVar[bool] = True
    name: ClassVar[str] = ""

    def __init__(self, config: Any, env_factory: EnvFactory, device: torch.device) -> None:
        self.config = config  # the run's TrainConfig
        self.env_factory = env_factory
        self.device = device
        self.hp = self.config_cls.from_mapping(getattr(config, "agent", {}) or {})

    # ------------------------------------------------------------------ training
    @abc.abstractmethod
    def train_step(self) -> dict[str, float]:
        """Advances training by a chunk (e.g. one vector step of all environments).

        Returns scalar statistics (they go to the CSV and TensorBoard logs).
        """

    @property
    @abc.abstractmethod
    def env_steps(self) -> int:
        """Environment steps done since the start of training (restored by load_state_dict)."""

    def learn(self, total_env_steps: int, callback: Callable[[Agent, dict[str, float]], Any] | None = None) -> Agent:
        """Trains until ``env_steps >= total_env_steps``; ``callback(agent, stats)`` after every
        :meth:`train_step` (returning ``False`` stops). Returns ``self``."""
        if isinstance(total_env_steps, bool) or not isinstance(total_env_steps, (int, np.integer)) \
                or total_env_steps < 0:
            raise ValueError(f"total_env_steps: expected a non-negative integer, got {total_env_steps!r}")
        stalled = 0
        while self.trainable and self.env_steps < total_env_steps:
            before = self.env_steps
            stats = self.train_step()
            stalled = stalled + 1 if self.env_steps <= before else 0
            if stalled > 100_000:
                raise RuntimeError(f"{self.name}: train_step made no environment step in 100000 calls")
            if callback is not None and callback(self, stats) is False:
                break
        return self

    # ------------------------------------------------------------------ acting
    def wrap_env(self, env: Any) -> Any:
        """The method's own wrappers around a (single) evaluation environment (default none)."""
        return env

    def bind(self, env: Any) -> None:  # noqa: B027 - optional hook
        """Called by the evaluation after every reset; only the privileged reference uses it."""

    @abc.abstractmethod
    def predict(self, obs: np.ndarray, info: Mapping[str, Any] | None = None, state: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]:
        """``(action, state)`` for one environment; ``state`` is the policy's per-episode
        state (None at an episode's first step), returned for the next call."""

    # ------------------------------------------------------------------ persistence
    @abc.abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume: weights, optimisers, counters, RNG states."""

    @abc.abstractmethod
    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restores :meth:`state_dict` (tensors arrive on the CPU: move them to ``self.device``)."""

    def save(self, path: str | Path) -> Path:
        """Writes a checkpoint that :meth:`load` (or ``cdhssrl eval --checkpoint``) reads:
        method, configuration, observation layout, commit and the state."""
        from ..training.checkpoint import save_agent

        return save_agent(self, path)

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu") -> Agent:
        """The agent of a checkpoint (its method must be ``cls``'s, unless ``cls`` is Agent)."""
        from ..training.checkpoint import load_agent

        agent = load_agent(path, device=device)
        if cls is not Agent and not isinstance(agent, cls):
            raise ValueError(f"{path}: holds a {type(agent).__name__} ({agent.name!r}), not a {cls.__name__}")
        return agent

    def episode_stats(self) -> dict[str, float]:
        """Recent finished training episodes (``return``, ``success``, ``switch_rate``,
        ``episodes``); NaN when none finished. Reads ``self.tracker`` if there is one."""
        tracker = getattr(self, "tracker", None)
        if isinstance(tracker, EpisodeTracker):
            return tracker.stats()
        return EpisodeTracker().stats()

    def close(self) -> None:  # noqa: B027 - optional hook
        """Releases environments and workers (called once, at the end of the run)."""


# ---------------------------------------------------------------------- helpers
class EpisodeTracker:
    """The last ``window`` finished episodes, for :meth:`Agent.episode_stats`."""

    def __init__(self, window: int = 20) -> None:
        self.window = int(window)
        self._recent: deque[tuple[float, float, float]] = deque(maxlen=self.window)
        self.total = 0

    def add(self, ret: float, success: bool, switches: int, steps: int) -> None:
        self._recent.append((float(ret), float(bool(success)), float(switches) / max(int(steps), 1)))
        self.total += 1

    def add_info(self, info: Mapping[str, Any]) -> None:
        """Records the episode of a final-step ``info`` (its ``episode_log``)."""
        log = info.get("episode_log")
        if log is not None:
            self.add(float(log.rewards.sum()), bool(log.success), int(log.n_switches), int(log.steps))

    def stats(self) -> dict[str, float]:
        nan = float("nan")
        if not self._recent:
            return {"return": nan, "success": nan, "switch_rate": nan, "episodes": float(self.total)}
        a = np.asarray(self._recent, dtype=np.float64)
        return {"return": float(a[:, 0].mean()), "success": float(a[:, 1].mean()),
                "switch_rate": float(a[:, 2].mean()), "episodes": float(self.total)}

    def state_dict(self) -> dict[str, Any]:
        return {"window": self.window, "total": self.total, "recent": [list(r) for r in self._recent]}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.window = int(state["window"])
        self._recent = deque((tuple(float(x) for x in r) for r in state["recent"]), maxlen=self.window)
        self.total = int(state["total"])


def capture_rng(generators: Mapping[str, np.random.Generator] | None = None) -> dict[str, Any]:
    """The global torch (and CUDA) and Python ``random`` states, and numpy Generators' states,
    in a form that ``torch.load(weights_only=True)`` reads back (numpy states as JSON text)."""
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "python": json.dumps(random.getstate()),
        "numpy": {k: json.dumps(g.bit_generator.state) for k, g in (generators or {}).items()},
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng(state: Mapping[str, Any], generators: Mapping[str, np.random.Generator] | None = None) -> None:
    """Restores :func:`capture_rng` (into the same-named numpy Generators)."""
    torch.set_rng_state(state["torch"])
    v, internal, gauss = json.loads(state["python"])
    random.setstate((v, tuple(internal), gauss))
    for k, g in (generators or {}).items():
        if k not in state["numpy"]:
            raise ValueError(f"rng state: no numpy generator {k!r} in the checkpoint")
        g.bit_generator.state = json.loads(state["numpy"][k])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def to_device(state: Any, device: torch.device) -> Any:
    """Tensors of a (nested) state moved to ``device`` (uint8 tensors, e.g. generator
    states, stay where they are)."""
    if isinstance(state, torch.Tensor):
        return state if state.device == device or state.dtype == torch.uint8 else state.to(device)
    if isinstance(state, dict):
        return {k: to_device(v, device) for k, v in state.items()}
    if isinstance(state, list):
        return [to_device(v, device) for v in state]
    return state
