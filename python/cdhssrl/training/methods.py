"""The method protocol every learning method implements, and the method registry.

A method owns its environments, networks and optimisers; the runner
(:func:`cdhssrl.training.runner.train`) owns the loop, evaluation, checkpoints and logs::

    method = get_method(config.method)(config, env_factory, device)
    while method.env_steps < config.total_steps:
        stats = method.train_step()          # one env step across its envs, or a chunk
    controller = method.controller()        # deterministic, for cdhssrl.evaluation.evaluate

Registering: ``register_method("ppo", PPOMethod)``. :func:`load_builtin_methods` registers
the built-in ``reference`` method and imports ``cdhssrl.agents`` when that package exists,
so that the agents register themselves (``cdhssrl``, ``a1_no_planner``, ...) on import.
:func:`get_method` and :func:`available_methods` call it, so the registry is filled
lazily, at the first look-up.
"""

from __future__ import annotations

import abc
import importlib
import importlib.util
import json
import random
from collections import deque
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch

from ..controllers import Controller, ReferenceController

if TYPE_CHECKING:
    from .config import TrainConfig

__all__ = [
    "EnvFactory",
    "EpisodeTracker",
    "Method",
    "ReferenceMethod",
    "available_methods",
    "capture_rng",
    "get_method",
    "load_builtin_methods",
    "register_method",
    "restore_rng",
]

#: ``env_factory(split="train", **kwargs) -> NavigationEnv``: the run's benchmark, task,
#: dynamics and ``config.env`` arguments, with ``kwargs`` on top (e.g. ``episodes=``).
EnvFactory = Callable[..., Any]


class Method(abc.ABC):
    """A training method (PPO, SAC, CD-HSSRL, ...), as the runner drives it.

    Subclasses implement the abstract members. ``state_dict`` must hold only tensors,
    numbers, strings, None, lists/tuples and dicts of them (numpy arrays converted to
    tensors), so that checkpoints load with ``torch.load(weights_only=True)``; it must
    include the method's random state (:func:`capture_rng`) so a resumed run continues
    deterministically.

    Class attributes:
        trainable: False for methods without training (the runner then only evaluates).
    """

    trainable: ClassVar[bool] = True

    def __init__(self, config: TrainConfig, env_factory: EnvFactory, device: torch.device) -> None:
        self.config = config
        self.env_factory = env_factory
        self.device = device

    @abc.abstractmethod
    def train_step(self) -> dict[str, float]:
        """Advances training by one environment step across the method's environments (or
        by a chunk of steps, e.g. a PPO rollout and update).

        Returns:
            Scalar statistics (losses, ...); key ``"env_steps"``: environment steps done
            by this call. Numbers only (they go to TensorBoard; the CSV keeps the keys of
            the first call).
        """

    @property
    @abc.abstractmethod
    def env_steps(self) -> int:
        """Environment steps done since the start of training (restored by load_state_dict)."""

    @abc.abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume: weights, optimisers, counters, RNG states."""

    @abc.abstractmethod
    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restores :meth:`state_dict` (tensors arrive on the CPU: move them to ``self.device``)."""

    @abc.abstractmethod
    def controller(self) -> Controller:
        """A deterministic controller of the current policy, for evaluation."""

    def episode_stats(self) -> dict[str, float]:
        """Recent finished training episodes: ``return``, ``success``, ``switch_rate``
        (means) and ``episodes`` (how many finished in total); NaN when none finished.
        The default reads ``self.tracker`` (an :class:`EpisodeTracker`) if the method has one."""
        tracker = getattr(self, "tracker", None)
        if isinstance(tracker, EpisodeTracker):
            return tracker.stats()
        return EpisodeTracker().stats()

    def close(self) -> None:  # noqa: B027 - optional hook
        """Releases environments and workers (called once, at the end of the run)."""


# ---------------------------------------------------------------------- helpers
class EpisodeTracker:
    """The last ``window`` finished episodes, for :meth:`Method.episode_stats`.

    Feed it ``add(return, success, switches, steps)`` when an episode ends, or
    :meth:`add_info` with the ``info`` of the environment's final step.
    """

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


# ---------------------------------------------------------------------- built-in
class ReferenceMethod(Method):
    """The classical reference controller (pure pursuit along the CD-GRP plan) as a method.

    It does not learn: zero training steps; the runner evaluates it and writes a
    checkpoint holding its parameters, so ``cdhssrl train`` / ``eval`` run end to end.
    ``config.agent`` keys that are :class:`~cdhssrl.controllers.ReferenceParams` fields
    override the controller's defaults; other keys (the presets' learning defaults) are
    ignored.
    """

    trainable = False

    def __init__(self, config: TrainConfig, env_factory: EnvFactory, device: torch.device) -> None:
        super().__init__(config, env_factory, device)
        import dataclasses

        from ..controllers import ReferenceParams

        names = {f.name for f in dataclasses.fields(ReferenceParams)}
        self.params = {k: v for k, v in config.agent.items() if k in names}
        ReferenceController(**self.params)  # validates

    def train_step(self) -> dict[str, float]:
        return {"env_steps": 0}

    @property
    def env_steps(self) -> int:
        return 0

    def state_dict(self) -> dict[str, Any]:
        return {"params": dict(self.params)}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.params = dict(state["params"])
        ReferenceController(**self.params)

    def controller(self) -> Controller:
        return ReferenceController(**self.params)


# ---------------------------------------------------------------------- registry
_REGISTRY: dict[str, type[Method]] = {}
_BUILTINS_LOADED = False


def register_method(name: str, cls: type[Method], *, overwrite: bool = False) -> type[Method]:
    """Registers a :class:`Method` subclass under ``name`` (returns ``cls``).

    Raises:
        TypeError: if ``cls`` is not a Method subclass.
        ValueError: a bad name, or a name taken by another class (unless ``overwrite``).
    """
    if not isinstance(name, str) or not name or not name.replace("_", "").replace("-", "").isalnum():
        raise ValueError(f"method name: expected letters, digits, '_' or '-', got {name!r}")
    if not (isinstance(cls, type) and issubclass(cls, Method)):
        raise TypeError(f"register_method({name!r}): expected a Method subclass, got {cls!r}")
    if name in _REGISTRY and _REGISTRY[name] is not cls and not overwrite:
        raise ValueError(f"method {name!r} is already registered ({_REGISTRY[name].__qualname__})")
    _REGISTRY[name] = cls
    return cls


def load_builtin_methods() -> None:
    """Registers ``reference`` and imports ``cdhssrl.agents`` if it exists (idempotent).

    An import error *inside* an existing ``cdhssrl.agents`` propagates (it is a bug to fix,
    not an absent package).
    """
    global _BUILTINS_LOADED
    if _BUILTINS_LOADED:
        return
    _BUILTINS_LOADED = True
    register_method("reference", ReferenceMethod, overwrite=True)
    if importlib.util.find_spec("cdhssrl.agents") is not None:
        try:
            importlib.import_module("cdhssrl.agents")
        except BaseException:
            _BUILTINS_LOADED = False
            raise


def available_methods() -> tuple[str, ...]:
    """The registered method names, sorted."""
    load_builtin_methods()
    return tuple(sorted(_REGISTRY))


def get_method(name: str) -> type[Method]:
    """The Method class registered as ``name``.

    Raises:
        ValueError: an unknown name, listing the known ones.
    """
    load_builtin_methods()
    if not isinstance(name, str) or name not in _REGISTRY:
        raise ValueError(f"method: unknown method {name!r}; known methods: {', '.join(sorted(_REGISTRY))}")
    return _REGISTRY[name]
