"""Training configuration: :class:`TrainConfig`, presets and :func:`load_config`.

A configuration is merged from three layers, later ones winning::

    preset (python/cdhssrl/configs/presets/<preset>.yaml)  <-  config file  <-  overrides (CLI)

The ``agent`` and ``env`` sections are merged key by key (a file's ``agent: {lr: 1e-3}``
keeps the preset's other agent keys); every other key is replaced. Every key and type is
checked before anything is built or trained: an unknown key, a value of the wrong type or
an unknown benchmark / task / method / preset / device / dynamics raises ``ValueError``
naming it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "DEVICES",
    "DYNAMICS",
    "PRESETS",
    "TrainConfig",
    "load_config",
    "load_preset",
    "preset_path",
    "resolve_device",
]

PRESETS = ("smoke", "quick", "paper")
DEVICES = ("cpu", "cuda", "auto")
DYNAMICS = ("ode", "planar")
#: Keys a preset may set (``agent`` and ``env`` are sections).
PRESET_KEYS = ("total_steps", "eval_every", "eval_episodes", "checkpoint_every", "log_every", "agent", "env")
#: Environment arguments the run itself sets (or that make no sense in training).
_RESERVED_ENV_KEYS = ("benchmark", "task", "dynamics", "split", "render_mode", "self")
#: The fields that define an experiment: a checkpoint resumes only into a run with the
#: same values (the others, e.g. total_steps or out_dir, may change between attempts).
HASHED_FIELDS = ("benchmark", "task", "method", "seed", "dynamics", "env", "agent")


def preset_path(name: str) -> Path:
    """The YAML file of a preset (shipped inside the package)."""
    if name not in PRESETS:
        raise ValueError(f"preset: unknown preset {name!r}; expected one of {', '.join(PRESETS)}")
    return Path(__file__).resolve().parent.parent / "configs" / "presets" / f"{name}.yaml"


def load_preset(name: str) -> dict[str, Any]:
    """A preset's values (``total_steps``, ``eval_every``, ..., ``agent``)."""
    path = preset_path(name)
    with open(path, encoding="utf-8") as fh:
        data = yaml.safe_load(fh) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a preset must be a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - set(PRESET_KEYS))
    if unknown:
        raise ValueError(f"{path}: unknown preset keys {unknown}; known: {list(PRESET_KEYS)}")
    return data


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


@dataclass
class TrainConfig:
    """Everything a training run needs. Build it with :func:`load_config` (which applies the
    preset and validates); a direct construction is validated by :meth:`validate`.

    Attributes:
        benchmark: ``crossdomain`` | ``water`` | ``dynamic_water`` | ``land``.
        task: crossdomain only: None (all three tasks in turn), a task name or ``mixed``.
        method: a registered method (:func:`cdhssrl.agents.available_agents`).
        preset: ``smoke`` | ``quick`` | ``paper``: where the defaults below come from.
        seed: the run's seed (torch, numpy, evaluation).
        total_steps: environment steps to train for (None: the preset's).
        device: ``cpu`` | ``cuda`` | ``auto`` (cuda when available).
        dynamics: ``ode`` | ``planar``.
        eval_every: environment steps between validation evaluations.
        eval_episodes: validation episodes per evaluation (the first ones of the val split).
        checkpoint_every: environment steps between checkpoints (``last.pt``).
        log_every: environment steps between rows of ``progress.csv``.
        out_dir: the run folder (None: ``runs/<benchmark>[-<task>]/<method>/seed<seed>``).
        env: extra :class:`cdhssrl.envs.NavigationEnv` arguments (``noise_std``, ``max_steps``, ...).
        agent: the method's hyperparameters: the fields of its typed configuration
            (``get_agent(method).config_cls``); an unknown key is an error. A preset's
            ``agent`` section gives defaults to the methods whose configuration has those
            keys (the CD-HSSRL family); other methods take only the keys given by the user.
    """

    benchmark: str = "crossdomain"
    task: str | None = None
    method: str | None = None
    preset: str = "quick"
    seed: int = 0
    total_steps: int | None = None
    device: str = "auto"
    dynamics: str = "ode"
    eval_every: int | None = None
    eval_episodes: int | None = None
    checkpoint_every: int | None = None
    log_every: int | None = None
    out_dir: str | None = None
    env: dict[str, Any] = field(default_factory=dict)
    agent: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ checks
    def validate(self) -> TrainConfig:
        """Checks every field (types first, then names and ranges); returns ``self``.

        Raises:
            ValueError: naming the field, what was expected and what was given.
        """
        from ..envs.episodes import BENCHMARKS, CROSSDOMAIN_TASKS, split_ids
        from ..agents import available_agents, get_agent

        _check_type("benchmark", self.benchmark, str)
        _check_type("task", self.task, str, optional=True)
        _check_type("method", self.method, str, optional=True)
        _check_type("preset", self.preset, str)
        _check_type("device", self.device, str)
        _check_type("dynamics", self.dynamics, str)
        _check_type("out_dir", self.out_dir, str, optional=True)
        _check_type("env", self.env, dict)
        _check_type("agent", self.agent, dict)
        for name in ("seed", "total_steps", "eval_every", "eval_episodes", "checkpoint_every", "log_every"):
            _check_type(name, getattr(self, name), int, optional=name != "seed")
        if self.benchmark not in BENCHMARKS:
            raise ValueError(f"benchmark: unknown benchmark {self.benchmark!r}; expected one of {', '.join(BENCHMARKS)}")
        if self.task is not None:
            if self.benchmark != "crossdomain":
                raise ValueError(f"task: the {self.benchmark} benchmark takes no task (got {self.task!r}); "
                                 "tasks belong to crossdomain")
            if self.task not in (*CROSSDOMAIN_TASKS, "mixed"):
                raise ValueError(f"task: unknown task {self.task!r}; expected one of "
                                 f"{', '.join((*CROSSDOMAIN_TASKS, 'mixed'))}")
        if self.method is None:
            raise ValueError(f"method: required; known methods: {', '.join(available_agents())}")
        # ValueError listing the known names; then the typed configuration (unknown keys, types)
        get_agent(self.method).config_cls.from_mapping(self.agent)
        if self.preset not in PRESETS:
            raise ValueError(f"preset: unknown preset {self.preset!r}; expected one of {', '.join(PRESETS)}")
        if self.device not in DEVICES:
            raise ValueError(f"device: unknown device {self.device!r}; expected one of {', '.join(DEVICES)}")
        if self.dynamics not in DYNAMICS:
            raise ValueError(f"dynamics: unknown dynamics {self.dynamics!r}; expected one of {', '.join(DYNAMICS)}")
        if self.seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {self.seed}")
        for name in ("total_steps", "eval_every", "eval_episodes", "checkpoint_every", "log_every"):
            v = getattr(self, name)
            if v is None:
                raise ValueError(f"{name}: not set (load the configuration with load_config to apply the preset)")
            if v < (0 if name == "total_steps" else 1):
                raise ValueError(f"{name}: expected an integer >= {0 if name == 'total_steps' else 1}, got {v}")
        n_val = len(split_ids(self.benchmark, "val"))
        if self.eval_episodes > n_val:
            raise ValueError(f"eval_episodes: the {self.benchmark} val split has {n_val} episodes, "
                             f"asked for {self.eval_episodes}")
        _check_env_keys(self.env)
        for section in ("env", "agent"):
            for k in getattr(self, section):
                if not isinstance(k, str):
                    raise ValueError(f"{section}: keys must be strings, got {k!r}")
        try:
            json.dumps({"env": self.env, "agent": self.agent}, allow_nan=True)
        except TypeError as exc:
            raise ValueError(f"env/agent: values must be plain numbers, strings, lists and dicts ({exc})") from exc
        return self

    # ------------------------------------------------------------------ views
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready copy (for manifests and checkpoints)."""
        return json.loads(json.dumps(dataclasses.asdict(self)))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TrainConfig:
        """The inverse of :meth:`to_dict` (validated)."""
        return load_config(dict(d))

    def config_hash(self) -> str:
        """SHA-256 (16 hex digits) over the fields that define the experiment
        (:data:`HASHED_FIELDS`): a checkpoint resumes only into a run with the same hash."""
        d = self.to_dict()
        blob = json.dumps({k: d[k] for k in HASHED_FIELDS}, sort_keys=True, allow_nan=True)
        return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:16]

    def run_dir(self) -> Path:
        """The run folder: ``out_dir``, or ``runs/<benchmark>[-<task>]/<method>/seed<seed>``."""
        if self.out_dir is not None:
            return Path(self.out_dir)
        bench = self.benchmark + (f"-{self.task}" if self.task else "")
        return Path("runs") / bench / str(self.method) / f"seed{self.seed}"


_FIELDS = {f.name: f for f in dataclasses.fields(TrainConfig)}
_TYPE_NAMES = {str: "a string", int: "an integer", dict: "a mapping", float: "a number"}


def _check_type(name: str, value: Any, typ: type, optional: bool = False) -> None:
    if value is None and optional:
        return
    ok = _is_int(value) if typ is int else isinstance(value, typ)
    if not ok:
        expected = _TYPE_NAMES[typ] + (" or null" if optional else "")
        raise ValueError(f"{name}: expected {expected}, got {type(value).__name__} {value!r}")


def _env_arg_names() -> set[str]:
    from ..envs.navigation import EnvParams, NavigationEnv

    names = {p for p in inspect.signature(NavigationEnv.__init__).parameters if p not in ("self", "params")}
    names |= {k for k in dir(EnvParams()) if not k.startswith("_") and k not in ("validate", "obs_size", "auto_mode")}
    return names


def _check_env_keys(env: Mapping[str, Any]) -> None:
    known = _env_arg_names() - set(_RESERVED_ENV_KEYS)
    for k in env:
        if k in _RESERVED_ENV_KEYS:
            raise ValueError(f"env.{k}: set by the run itself (use the top-level key or leave it out)")
        if k not in known:
            raise ValueError(f"env.{k}: unknown NavigationEnv argument; known: {', '.join(sorted(known))}")


def _read_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"config: {p} is not a file")
    try:
        with open(p, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) if p.suffix.lower() != ".json" else json.load(fh)
    except (yaml.YAMLError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"config: {p} is not valid YAML/JSON ({exc})") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f"config: {p} must hold a mapping, got {type(data).__name__}")
    return data


def _check_keys(where: str, d: Mapping[str, Any]) -> None:
    unknown = [k for k in d if k not in _FIELDS]
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r}; known keys: {', '.join(_FIELDS)}")


def _normalise_numbers(d: dict[str, Any]) -> None:
    # YAML reads 1e5 as a string and 100000.0 as a float: accept integral floats for step counts.
    for k in ("total_steps", "eval_every", "eval_episodes", "checkpoint_every", "log_every", "seed"):
        v = d.get(k)
        if isinstance(v, float) and math.isfinite(v) and v.is_integer():
            d[k] = int(v)


def load_config(source: str | os.PathLike[str] | Mapping[str, Any] | TrainConfig | None = None,
                **overrides: Any) -> TrainConfig:
    """Builds and validates a :class:`TrainConfig`: preset <- ``source`` <- ``overrides``.

    Args:
        source: a YAML/JSON file, a mapping of :class:`TrainConfig` keys, a TrainConfig,
            or None.
        **overrides: TrainConfig keys (e.g. from the command line); None values are ignored,
            ``agent`` and ``env`` dicts are merged into the file's.

    Raises:
        ValueError: an unknown key (listing the known ones), a wrong type (naming the key,
            the expected and the given type), an unknown benchmark, task, method, preset,
            device or dynamics, or a bad range.
    """
    if source is None:
        file_d: dict[str, Any] = {}
    elif isinstance(source, TrainConfig):
        file_d = source.to_dict()
    elif isinstance(source, Mapping):
        file_d = dict(source)
    elif isinstance(source, (str, os.PathLike)):
        file_d = _read_file(source)
    else:
        raise ValueError(f"config: expected a file path, a mapping or a TrainConfig, got {type(source).__name__}")
    over = {k: v for k, v in overrides.items() if v is not None}
    _check_keys("config", file_d)
    _check_keys("override", over)
    for d in (file_d, over):
        for section in ("agent", "env"):
            if section in d and d[section] is not None and not isinstance(d[section], Mapping):
                raise ValueError(f"{section}: expected a mapping, got {type(d[section]).__name__} {d[section]!r}")
    preset_name = over.get("preset", file_d.get("preset", TrainConfig.preset))
    _check_type("preset", preset_name, str)
    preset = load_preset(preset_name)
    merged: dict[str, Any] = {k: v for k, v in preset.items() if k not in ("agent", "env")}
    merged["preset"] = preset_name
    agent = dict(preset.get("agent") or {})
    env = dict(preset.get("env") or {})
    user_keys: set[str] = set()
    for d in (file_d, over):
        for k, v in d.items():
            if k == "agent":
                agent.update(v or {})
            elif k == "env":
                env.update(v or {})
            else:
                merged[k] = v
                user_keys.add(k)
    method = merged.get("method")
    if isinstance(method, str):
        from ..agents import available_agents, get_agent

        if method in available_agents():
            fields = set(get_agent(method).config_cls.field_names())
            user_agent = {k for d in (file_d, over) for k in (d.get("agent") or {})}
            agent = {k: v for k, v in agent.items() if k in fields or k in user_agent}
    merged["agent"], merged["env"] = agent, env
    _normalise_numbers(merged)
    cfg = TrainConfig(**merged)
    # A preset's evaluation size is a default: fit it to small val splits (BARN has 5).
    if "eval_episodes" not in user_keys and _is_int(cfg.eval_episodes) and isinstance(cfg.benchmark, str):
        from ..envs.episodes import BENCHMARKS, split_ids

        if cfg.benchmark in BENCHMARKS:
            cfg.eval_episodes = min(cfg.eval_episodes, len(split_ids(cfg.benchmark, "val")))
    return cfg.validate()


def resolve_device(name: str) -> Any:
    """The torch device for ``cpu`` | ``cuda`` | ``auto`` (ValueError if cuda is missing)."""
    import torch

    if name not in DEVICES:
        raise ValueError(f"device: unknown device {name!r}; expected one of {', '.join(DEVICES)}")
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device: 'cuda' requested but torch.cuda.is_available() is False")
    return torch.device(name)
