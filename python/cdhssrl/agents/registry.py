"""The method registry: name -> :class:`~cdhssrl.agents.base.Agent` subclass.

``register_agent("cdhssrl", CDHSSRL)``; :func:`get_agent` and :func:`available_agents`
import the built-in agents (:mod:`cdhssrl.agents`) on first use, so the registry is filled
lazily. The training layer imports this module; agents never import training.
"""

from __future__ import annotations

import importlib

from .base import Agent

__all__ = ["available_agents", "get_agent", "register_agent"]

_REGISTRY: dict[str, type[Agent]] = {}
_LOADED = False


def register_agent(name: str, cls: type[Agent], *, overwrite: bool = False) -> type[Agent]:
    """Registers an :class:`Agent` subclass under ``name`` (sets ``cls.name``; returns ``cls``).

    Raises:
        TypeError: if ``cls`` is not an Agent subclass.
        ValueError: a bad name, or a name taken by another class (unless ``overwrite``).
    """
    if not isinstance(name, str) or not name or not name.replace("_", "").replace("-", "").isalnum():
        raise ValueError(f"method name: expected letters, digits, '_' or '-', got {name!r}")
    if not (isinstance(cls, type) and issubclass(cls, Agent)):
        raise TypeError(f"register_agent({name!r}): expected an Agent subclass, got {cls!r}")
    if name in _REGISTRY and _REGISTRY[name] is not cls and not overwrite:
        raise ValueError(f"method {name!r} is already registered ({_REGISTRY[name].__qualname__})")
    cls.name = name
    _REGISTRY[name] = cls
    return cls


def _load_builtins() -> None:
    global _LOADED
    if not _LOADED:
        _LOADED = True
        try:
            importlib.import_module("cdhssrl.agents")
        except BaseException:
            _LOADED = False
            raise


def available_agents() -> tuple[str, ...]:
    """The registered method names, sorted."""
    _load_builtins()
    return tuple(sorted(_REGISTRY))


def get_agent(name: str) -> type[Agent]:
    """The Agent class registered as ``name``.

    Raises:
        ValueError: an unknown name, listing the known ones.
    """
    _load_builtins()
    if not isinstance(name, str) or name not in _REGISTRY:
        raise ValueError(f"method: unknown method {name!r}; known methods: {', '.join(sorted(_REGISTRY))}")
    return _REGISTRY[name]
