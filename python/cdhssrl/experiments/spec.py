"""Experiment specs: one YAML file per table or figure of the paper, and their expansion into runs.

A spec (``python/cdhssrl/configs/experiments/<name>.yaml``, or any file) names what to
train and how to evaluate it::

    name: table4                # = the file's stem
    kind: table                 # table | figure
    title: "Table 4: robustness to water currents"
    caption: "Trained once at nominal conditions, evaluated under each current speed."
    methods: [cdhssrl, a2_flat, reference]
    pending: []                 # methods of `methods` not registered yet (missing cells, not errors)
    benchmarks: [crossdomain]
    tasks: [mixed]              # crossdomain training tasks (default [mixed]); other benchmarks take none
    seeds: [0, 1, 2, 3, 4]
    preset: quick               # smoke | quick | paper (``--preset`` overrides)
    test_episodes: 100          # per run and condition, at most the test split's size
    dynamics: ode
    device: cpu
    metrics: [SR, CR, SVR]
    benchmark_metrics: {crossdomain: [SSI, CTS]}   # extra columns for some benchmarks
    conditions:                 # optional; axes varied one at a time
      - {name: current_speed, kind: env, values: [0.0, 0.5, 1.0, 1.5]}
    train: {}                   # further TrainConfig keys (total_steps, env, agent, ...)
    presets:                    # per-preset overrides of seeds, test_episodes, dynamics, device, train,
      smoke: {seeds: [0], test_episodes: 2, dynamics: planar,      # and condition_values (a subset
              condition_values: {current_speed: [0.0, 1.5]}}       # of each named axis's values)

A figure can take its runs from a table: ``from: table1`` (then only ``name``, ``kind``,
``title``, ``caption``, ``metrics`` and ``figure`` may be given).

Condition kinds: ``env`` (a :class:`~cdhssrl.envs.NavigationEnv` argument applied at
evaluation time; training at nominal conditions, shared by every value), ``task`` (the
crossdomain task evaluated, training on the spec's task) and ``agent`` (a hyperparameter
of the method's configuration: one training per value).

:func:`expand` turns a spec into :class:`RunPlan` objects (one training, or one untrained
agent, with the evaluations it needs) and the table's cells. Every unknown key, method,
benchmark, task, metric or condition raises ``ValueError`` naming it and the file.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

__all__ = ["CONDITION_KINDS", "FIGURE_TYPES", "METRICS", "Cell", "Condition", "EvalPlan", "ExperimentSpec",
           "RunPlan", "expand", "list_specs", "load_spec", "spec_dir", "stable_hash"]

KINDS = ("table", "figure")
CONDITION_KINDS = ("env", "agent", "task")
FIGURE_TYPES = ("bars", "ablation", "lines", "trajectories", "modes")
#: Metrics a spec may list (keys of :func:`cdhssrl.metrics.compute_metrics`).
METRICS = ("SR", "CR", "SVR", "SVR_step", "APL", "ANT", "EC", "SSI", "CTS", "CTS_strict", "BARN",
           "rollover_rate", "mean_return", "mean_cost")
#: Keys that define runs (given in a spec without ``from``).
RUN_KEYS = ("methods", "pending", "benchmarks", "tasks", "seeds", "preset", "test_episodes", "dynamics", "device",
            "conditions", "train", "presets")
TOP_KEYS = ("name", "kind", "title", "caption", "from", "metrics", "benchmark_metrics", "figure", *RUN_KEYS)
PRESET_OVERRIDE_KEYS = ("seeds", "test_episodes", "dynamics", "device", "train", "condition_values")
CONDITION_KEYS = ("name", "kind", "values", "label")
FIGURE_KEYS = ("type", "metrics", "baseline", "title", "condition", "episode")
#: TrainConfig keys a spec's ``train`` section may not set (the spec's own keys do).
_TRAIN_RESERVED = ("method", "benchmark", "task", "seed", "preset", "dynamics", "device", "out_dir")


def spec_dir() -> Path:
    """The folder of the shipped specs."""
    return Path(__file__).resolve().parent.parent / "configs" / "experiments"


def list_specs() -> tuple[str, ...]:
    """The names of the shipped specs, sorted."""
    return tuple(sorted(p.stem for p in spec_dir().glob("*.yaml")))


def stable_hash(obj: Any, n: int = 16) -> str:
    """SHA-256 (``n`` hex digits) of ``obj`` as canonical JSON (sorted keys)."""
    blob = json.dumps(obj, sort_keys=True, allow_nan=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:n]


# ---------------------------------------------------------------------- the spec
@dataclasses.dataclass(frozen=True)
class Condition:
    """One axis of a spec's ``conditions``."""

    name: str
    kind: str
    values: tuple[Any, ...]
    label: str

    def cell_label(self, value: Any) -> str:
        return f"{self.name}={value}"


@dataclasses.dataclass
class ExperimentSpec:
    """A validated spec (:func:`load_spec`). ``source`` is the file it came from."""

    name: str
    kind: str
    title: str
    caption: str
    source: Path
    methods: tuple[str, ...]
    pending: tuple[str, ...]
    benchmarks: tuple[str, ...]
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    preset: str
    test_episodes: int
    dynamics: str
    device: str
    metrics: tuple[str, ...]
    benchmark_metrics: dict[str, tuple[str, ...]]
    conditions: tuple[Condition, ...]
    train: dict[str, Any]
    presets: dict[str, dict[str, Any]]
    figure: dict[str, Any] | None
    from_spec: str | None = None

    @property
    def registered_methods(self) -> tuple[str, ...]:
        """``methods`` without the pending names that are still unregistered."""
        from ..agents import available_agents

        known = set(available_agents())
        return tuple(m for m in self.methods if m in known)

    @property
    def missing_methods(self) -> tuple[str, ...]:
        """Pending names not registered yet (their cells are reported as missing)."""
        return tuple(m for m in self.methods if m not in self.registered_methods)

    def resolved(self, preset: str | None = None) -> ExperimentSpec:
        """A copy with ``preset`` (default: the spec's) and its ``presets`` overrides applied."""
        from ..training.config import PRESETS

        p = self.preset if preset is None else preset
        if p not in PRESETS:
            raise ValueError(f"preset: unknown preset {p!r}; expected one of {', '.join(PRESETS)}")
        out = copy.deepcopy(self)
        out.preset = p
        over = self.presets.get(p, {})
        if "seeds" in over:
            out.seeds = tuple(over["seeds"])
        if "test_episodes" in over:
            out.test_episodes = over["test_episodes"]
        if "dynamics" in over:
            out.dynamics = over["dynamics"]
        if "device" in over:
            out.device = over["device"]
        if "train" in over:
            out.train = _merge_train(out.train, over["train"])
        if "condition_values" in over:
            sub = over["condition_values"]
            out.conditions = tuple(dataclasses.replace(c, values=tuple(sub[c.name])) if c.name in sub else c
                                   for c in out.conditions)
        out.presets = {}
        return out


def _merge_train(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        if k in ("env", "agent") and isinstance(v, Mapping):
            out[k] = {**dict(out.get(k) or {}), **dict(v)}
        else:
            out[k] = copy.deepcopy(v)
    return out


def _err(where: str, msg: str) -> ValueError:
    return ValueError(f"{where}: {msg}")


def _check_unknown(where: str, d: Mapping[str, Any], known: Sequence[str]) -> None:
    for k in d:
        if k not in known:
            raise _err(where, f"unknown key {k!r}; known keys: {', '.join(known)}")


def _str_list(where: str, v: Any, *, allow_empty: bool = False) -> tuple[str, ...]:
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise _err(where, f"expected a list of strings, got {v!r}")
    if not v and not allow_empty:
        raise _err(where, "expected at least one entry")
    if len(set(v)) != len(v):
        dup = next(x for x in v if v.count(x) > 1)
        raise _err(where, f"{dup!r} is listed twice")
    return tuple(v)


def _seeds(where: str, v: Any) -> tuple[int, ...]:
    if not isinstance(v, list) or not v or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                                                   for s in v):
        raise _err(where, f"expected a non-empty list of non-negative integers, got {v!r}")
    if len(set(v)) != len(v):
        raise _err(where, f"a seed is listed twice in {v!r}")
    return tuple(v)


def _pos_int(where: str, v: Any) -> int:
    if isinstance(v, float) and math.isfinite(v) and v.is_integer():
        v = int(v)
    if not isinstance(v, int) or isinstance(v, bool) or v < 1:
        raise _err(where, f"expected a positive integer, got {v!r}")
    return v


def _read_yaml(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ValueError(f"spec: {path} is not a file")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ValueError(f"spec: {path} is not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"spec: {path} must hold a mapping, got {type(data).__name__}")
    return data


def resolve_spec_path(spec: str | os.PathLike[str]) -> Path:
    """A spec file from a path or the name of a shipped spec (``table1``)."""
    p = Path(spec)
    if p.suffix.lower() in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise ValueError(f"spec: {p} is not a file")
        return p
    shipped = spec_dir() / f"{spec}.yaml"
    if shipped.is_file():
        return shipped
    raise ValueError(f"spec: {spec!r} is neither a file nor a shipped spec; shipped: {', '.join(list_specs())}")


def load_spec(spec: str | os.PathLike[str], *, _seen: tuple[str, ...] = ()) -> ExperimentSpec:
    """Reads and validates a spec (a path, or a shipped spec's name).

    Raises:
        ValueError: naming the file and the key, method, benchmark, task, metric or
            condition at fault.
    """
    path = resolve_spec_path(spec)
    d = _read_yaml(path)
    where = str(path)
    _check_unknown(where, d, TOP_KEYS)
    name = d.get("name")
    if not isinstance(name, str) or not name:
        raise _err(f"{where}: name", f"required, a string (the file's stem {path.stem!r}), got {name!r}")
    if name != path.stem:
        raise _err(f"{where}: name", f"{name!r} differs from the file's stem {path.stem!r}")
    kind = d.get("kind", "table")
    if kind not in KINDS:
        raise _err(f"{where}: kind", f"unknown kind {kind!r}; expected one of {', '.join(KINDS)}")
    title = d.get("title", name)
    caption = d.get("caption", "")
    for k, v in (("title", title), ("caption", caption)):
        if not isinstance(v, str):
            raise _err(f"{where}: {k}", f"expected a string, got {v!r}")
    figure = _figure(where, d.get("figure"), kind)

    if "from" in d:
        src = d["from"]
        if not isinstance(src, str):
            raise _err(f"{where}: from", f"expected a spec name, got {src!r}")
        given = [k for k in RUN_KEYS if k in d]
        if given:
            raise _err(f"{where}: {given[0]}", f"a spec with from: takes its runs from {src!r}; remove {given[0]!r}")
        if src in _seen or src == name:
            raise _err(f"{where}: from", f"circular reference through {src!r}")
        sibling = path.parent / f"{src}.yaml"
        base = load_spec(sibling if sibling.is_file() else src, _seen=(*_seen, name))
        spec = copy.deepcopy(base)
        spec.name, spec.kind, spec.title, spec.caption, spec.source = name, kind, title, caption or base.caption, path
        spec.figure, spec.from_spec = figure, base.name
        if "metrics" in d:
            spec.metrics = _metrics(f"{where}: metrics", d["metrics"])
        if "benchmark_metrics" in d:
            spec.benchmark_metrics = _bench_metrics(where, d["benchmark_metrics"], spec.benchmarks)
        _check_figure_fits(where, spec)
        return spec

    from ..agents import available_agents
    from ..envs.episodes import BENCHMARKS, CROSSDOMAIN_TASKS
    from ..training.config import DEVICES, DYNAMICS, PRESETS

    for req in ("methods", "benchmarks", "seeds", "metrics"):
        if req not in d:
            raise _err(f"{where}: {req}", "required")
    methods = _str_list(f"{where}: methods", d["methods"])
    pending = _str_list(f"{where}: pending", d.get("pending", []), allow_empty=True)
    known = set(available_agents())
    for m in pending:
        if m not in methods:
            raise _err(f"{where}: pending", f"{m!r} is not in methods (list it there too)")
    for m in methods:
        if m not in known and m not in pending:
            raise _err(f"{where}: methods", f"unknown method {m!r}; registered: {', '.join(sorted(known))} "
                                            "(a method not built yet goes under pending:)")
    benchmarks = _str_list(f"{where}: benchmarks", d["benchmarks"])
    for b in benchmarks:
        if b not in BENCHMARKS:
            raise _err(f"{where}: benchmarks", f"unknown benchmark {b!r}; expected one of {', '.join(BENCHMARKS)}")
    tasks = _str_list(f"{where}: tasks", d.get("tasks", ["mixed"]))
    for t in tasks:
        if t not in (*CROSSDOMAIN_TASKS, "mixed"):
            raise _err(f"{where}: tasks", f"unknown task {t!r}; expected one of {', '.join((*CROSSDOMAIN_TASKS, 'mixed'))}")
    if "tasks" in d and "crossdomain" not in benchmarks:
        raise _err(f"{where}: tasks", "tasks belong to the crossdomain benchmark, which this spec does not list")
    seeds = _seeds(f"{where}: seeds", d["seeds"])
    preset = d.get("preset", "quick")
    if preset not in PRESETS:
        raise _err(f"{where}: preset", f"unknown preset {preset!r}; expected one of {', '.join(PRESETS)}")
    test_episodes = _pos_int(f"{where}: test_episodes", d.get("test_episodes", 100))
    dynamics = d.get("dynamics", "ode")
    if dynamics not in DYNAMICS:
        raise _err(f"{where}: dynamics", f"unknown dynamics {dynamics!r}; expected one of {', '.join(DYNAMICS)}")
    device = d.get("device", "cpu")
    if device not in DEVICES:
        raise _err(f"{where}: device", f"unknown device {device!r}; expected one of {', '.join(DEVICES)}")
    metrics = _metrics(f"{where}: metrics", d["metrics"])
    bench_metrics = _bench_metrics(where, d.get("benchmark_metrics", {}), benchmarks)
    train = _train_section(f"{where}: train", d.get("train", {}))
    presets_d = d.get("presets", {})
    if not isinstance(presets_d, dict):
        raise _err(f"{where}: presets", f"expected a mapping preset -> overrides, got {presets_d!r}")
    presets: dict[str, dict[str, Any]] = {}
    for p, over in presets_d.items():
        w = f"{where}: presets.{p}"
        if p not in PRESETS:
            raise _err(w, f"unknown preset {p!r}; expected one of {', '.join(PRESETS)}")
        if not isinstance(over, dict):
            raise _err(w, f"expected a mapping, got {over!r}")
        _check_unknown(w, over, PRESET_OVERRIDE_KEYS)
        o: dict[str, Any] = {}
        if "seeds" in over:
            o["seeds"] = list(_seeds(f"{w}.seeds", over["seeds"]))
        if "test_episodes" in over:
            o["test_episodes"] = _pos_int(f"{w}.test_episodes", over["test_episodes"])
        if "dynamics" in over:
            if over["dynamics"] not in DYNAMICS:
                raise _err(f"{w}.dynamics", f"unknown dynamics {over['dynamics']!r}; expected one of {', '.join(DYNAMICS)}")
            o["dynamics"] = over["dynamics"]
        if "device" in over:
            if over["device"] not in DEVICES:
                raise _err(f"{w}.device", f"unknown device {over['device']!r}; expected one of {', '.join(DEVICES)}")
            o["device"] = over["device"]
        if "train" in over:
            o["train"] = _train_section(f"{w}.train", over["train"])
        presets[p] = o
    reg_methods = tuple(m for m in methods if m in known)
    conditions = _conditions(where, d.get("conditions", []), reg_methods, benchmarks)
    for p, over in presets_d.items():
        if "condition_values" in over:
            presets[p]["condition_values"] = _condition_values(f"{where}: presets.{p}.condition_values",
                                                               over["condition_values"], conditions)
    spec = ExperimentSpec(name=name, kind=kind, title=title, caption=caption, source=path, methods=methods,
                          pending=pending, benchmarks=benchmarks, tasks=tasks, seeds=seeds, preset=preset,
                          test_episodes=test_episodes, dynamics=dynamics, device=device, metrics=metrics,
                          benchmark_metrics=bench_metrics, conditions=conditions, train=train, presets=presets,
                          figure=figure)
    _check_figure_fits(where, spec)
    # every run's TrainConfig must validate now (unknown train keys, agent keys, env keys)
    for p in (preset, *presets):
        for plan in expand(spec, preset=p, code_version="check"):
            del plan
    return spec


def _metrics(where: str, v: Any) -> tuple[str, ...]:
    ms = _str_list(where, v)
    for m in ms:
        if m not in METRICS:
            raise _err(where, f"unknown metric {m!r}; expected one of {', '.join(METRICS)}")
    return ms


def _bench_metrics(where: str, v: Any, benchmarks: Sequence[str]) -> dict[str, tuple[str, ...]]:
    if not isinstance(v, dict):
        raise _err(f"{where}: benchmark_metrics", f"expected a mapping benchmark -> metrics, got {v!r}")
    out = {}
    for b, ms in v.items():
        if b not in benchmarks:
            raise _err(f"{where}: benchmark_metrics", f"benchmark {b!r} is not in benchmarks ({', '.join(benchmarks)})")
        out[b] = _metrics(f"{where}: benchmark_metrics.{b}", ms)
    return out


def _train_section(where: str, v: Any) -> dict[str, Any]:
    from ..training.config import TrainConfig

    if not isinstance(v, dict):
        raise _err(where, f"expected a mapping of TrainConfig keys, got {v!r}")
    known = [f.name for f in dataclasses.fields(TrainConfig) if f.name not in _TRAIN_RESERVED]
    for k in v:
        if k in _TRAIN_RESERVED:
            raise _err(where, f"key {k!r} is set by the spec itself (use its top-level key)")
    _check_unknown(where, v, known)
    return copy.deepcopy(v)


def _condition_values(where: str, v: Any, conditions: Sequence[Condition]) -> dict[str, list[Any]]:
    """A preset's subset of condition values (``{name: [values]}``, each a value of the spec's axis)."""
    if not isinstance(v, dict):
        raise _err(where, f"expected a mapping condition -> values, got {v!r}")
    by_name = {c.name: c for c in conditions}
    out: dict[str, list[Any]] = {}
    for name, vals in v.items():
        if name not in by_name:
            raise _err(where, f"unknown condition {name!r}; the spec's: {', '.join(by_name) or 'none'}")
        if not isinstance(vals, list) or not vals:
            raise _err(f"{where}.{name}", f"expected a non-empty list of the condition's values, got {vals!r}")
        known = [json.dumps(x) for x in by_name[name].values]
        for x in vals:
            if json.dumps(x) not in known:
                raise _err(f"{where}.{name}", f"{x!r} is not one of the condition's values "
                                              f"{list(by_name[name].values)!r}")
        out[name] = list(vals)
    return out


def _conditions(where: str, v: Any, methods: Sequence[str], benchmarks: Sequence[str]) -> tuple[Condition, ...]:
    from ..agents import get_agent
    from ..envs.episodes import CROSSDOMAIN_TASKS
    from ..training.config import _RESERVED_ENV_KEYS, _env_arg_names

    if not isinstance(v, list):
        raise _err(f"{where}: conditions", f"expected a list of {{name, kind, values}}, got {v!r}")
    env_names = _env_arg_names() - set(_RESERVED_ENV_KEYS)
    out: list[Condition] = []
    seen: set[str] = set()
    for i, c in enumerate(v):
        w = f"{where}: conditions[{i}]"
        if not isinstance(c, dict):
            raise _err(w, f"expected a mapping, got {c!r}")
        _check_unknown(w, c, CONDITION_KEYS)
        name, kind, values = c.get("name"), c.get("kind", "env"), c.get("values")
        if not isinstance(name, str):
            raise _err(f"{w}.name", f"required, a string, got {name!r}")
        if name in seen:
            raise _err(f"{w}.name", f"condition {name!r} is listed twice")
        seen.add(name)
        if kind not in CONDITION_KINDS:
            raise _err(f"{w}.kind", f"unknown condition kind {kind!r}; expected one of {', '.join(CONDITION_KINDS)}")
        if not isinstance(values, list) or not values:
            raise _err(f"{w}.values", f"expected a non-empty list, got {values!r}")
        if len({json.dumps(x) for x in values}) != len(values):
            raise _err(f"{w}.values", f"a value is listed twice in {values!r}")
        if kind == "env":
            if name not in env_names:
                raise _err(f"{w}.name", f"unknown condition {name!r}: not a NavigationEnv argument; "
                                        f"known: {', '.join(sorted(env_names))}")
        elif kind == "task":
            if name != "task":
                raise _err(f"{w}.name", f"a task condition is named 'task', got {name!r}")
            if list(benchmarks) != ["crossdomain"]:
                raise _err(w, "a task condition needs benchmarks: [crossdomain]")
            for t in values:
                if t not in CROSSDOMAIN_TASKS:
                    raise _err(f"{w}.values", f"unknown task {t!r}; expected one of {', '.join(CROSSDOMAIN_TASKS)}")
        else:
            for m in methods:
                fields = get_agent(m).config_cls.field_names()
                if name not in fields:
                    raise _err(f"{w}.name", f"unknown condition {name!r}: not a hyperparameter of method {m!r} "
                                            f"(its keys: {', '.join(fields) or 'none'})")
        label = c.get("label", name)
        if not isinstance(label, str):
            raise _err(f"{w}.label", f"expected a string, got {label!r}")
        out.append(Condition(name=name, kind=kind, values=tuple(values), label=label))
    return tuple(out)


def _figure(where: str, v: Any, kind: str) -> dict[str, Any] | None:
    if v is None:
        if kind == "figure":
            raise _err(f"{where}: figure", f"required for kind: figure ({{type: {'|'.join(FIGURE_TYPES)}}})")
        return None
    if not isinstance(v, dict):
        raise _err(f"{where}: figure", f"expected a mapping, got {v!r}")
    _check_unknown(f"{where}: figure", v, FIGURE_KEYS)
    t = v.get("type")
    if t not in FIGURE_TYPES:
        raise _err(f"{where}: figure.type", f"unknown figure type {t!r}; expected one of {', '.join(FIGURE_TYPES)}")
    out = dict(v)
    if "condition" in v and not isinstance(v["condition"], str):
        raise _err(f"{where}: figure.condition", f"expected a cell label such as 'task=multi_transition', got {v['condition']!r}")
    if "episode" in v and (not isinstance(v["episode"], int) or isinstance(v["episode"], bool) or v["episode"] < 0):
        raise _err(f"{where}: figure.episode", f"expected a non-negative integer, got {v['episode']!r}")
    if "metrics" in v:
        out["metrics"] = list(_metrics(f"{where}: figure.metrics", v["metrics"]))
    return out


def _check_figure_fits(where: str, spec: ExperimentSpec) -> None:
    f = spec.figure
    if f is None:
        return
    if f["type"] == "ablation":
        base = f.get("baseline")
        if base not in spec.methods:
            raise _err(f"{where}: figure.baseline", f"the ablation figure needs baseline: one of the methods "
                                                    f"({', '.join(spec.methods)}), got {base!r}")
    if f["type"] in ("trajectories", "modes") and "condition" in f:
        labels = {"nominal"} if not spec.conditions else {c.cell_label(v) for c in spec.conditions for v in c.values}
        if f["condition"] not in labels:
            raise _err(f"{where}: figure.condition", f"unknown condition {f['condition']!r}; the spec's: "
                                                     f"{', '.join(sorted(labels))}")
    if f["type"] == "lines" and not spec.conditions:
        raise _err(f"{where}: figure.type", "a lines figure plots metrics over conditions; the spec has none")


# ---------------------------------------------------------------------- expansion
@dataclasses.dataclass(frozen=True)
class EvalPlan:
    """One evaluation of a run: ``episodes`` test episodes under ``env`` (and ``task``)."""

    eval_id: str
    split: str
    episodes: int
    seed: int
    task: str | None
    env: dict[str, Any]
    label: str

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class RunPlan:
    """One run: a training (or an untrained agent) and its evaluations.

    ``key`` hashes the resolved training configuration alone (the same experiment under
    any code version); ``run_id`` hashes it with the code version and names the folder.
    """

    run_id: str
    key: str
    code_version: str
    config: dict[str, Any]
    evals: list[EvalPlan]
    specs: list[str]

    @property
    def method(self) -> str:
        return self.config["method"]

    @property
    def seed(self) -> int:
        return int(self.config["seed"])

    def dirname(self) -> str:
        c = self.config
        bench = c["benchmark"] + (f"-{c['task']}" if c.get("task") else "")
        return f"{c['method']}-{bench}-seed{c['seed']}-{self.run_id}"

    def to_dict(self) -> dict[str, Any]:
        return {"run_id": self.run_id, "key": self.key, "code_version": self.code_version, "config": self.config,
                "evals": [e.to_dict() for e in self.evals], "specs": list(self.specs)}


@dataclasses.dataclass(frozen=True)
class Cell:
    """One cell group of a table: a (benchmark, task, condition, method) row over seeds.

    ``entries`` lists ``(seed, run key, eval_id)``; empty for a pending method.
    """

    benchmark: str
    task: str | None
    condition: str
    axis: str | None
    value: Any
    method: str
    pending: bool
    entries: tuple[tuple[int, str, str], ...]
    episodes: int


#: Resolved run configurations by their inputs (a spec is expanded once per preset to
#: validate it and again per use; each resolution reads a preset file and builds typed
#: configurations, which dominates the expansion of all shipped specs otherwise).
_RUN_CONFIG_CACHE: dict[str, dict[str, Any]] = {}


def _run_config(spec: ExperimentSpec, method: str, benchmark: str, task: str | None, seed: int,
                agent_over: Mapping[str, Any]) -> dict[str, Any]:
    from ..training.config import preset_path

    try:
        pre = preset_path(spec.preset)
        stamp = [str(pre), pre.stat().st_mtime_ns]
    except (OSError, ValueError):
        stamp = None
    ck = json.dumps([stamp, spec.train, spec.preset, spec.dynamics, spec.device, method, benchmark, task, seed,
                     dict(agent_over)], sort_keys=True, default=repr)
    if stamp is not None and ck in _RUN_CONFIG_CACHE:
        return copy.deepcopy(_RUN_CONFIG_CACHE[ck])
    d = _resolve_run_config(spec, method, benchmark, task, seed, agent_over)
    if stamp is not None:
        _RUN_CONFIG_CACHE[ck] = copy.deepcopy(d)
    return d


def _resolve_run_config(spec: ExperimentSpec, method: str, benchmark: str, task: str | None, seed: int,
                        agent_over: Mapping[str, Any]) -> dict[str, Any]:
    from ..training.config import load_config

    train = copy.deepcopy(spec.train)
    agent = {**dict(train.pop("agent", {}) or {}), **dict(agent_over)}
    env = dict(train.pop("env", {}) or {})
    try:
        cfg = load_config(None, method=method, benchmark=benchmark, task=task, seed=seed, preset=spec.preset,
                          dynamics=spec.dynamics, device=spec.device, agent=agent or None, env=env or None, **train)
    except ValueError as exc:
        raise ValueError(f"{spec.source}: run {method} on {benchmark} (seed {seed}, preset {spec.preset}): {exc}") from exc
    d = cfg.to_dict()
    d.pop("out_dir", None)
    # the full resolved hyperparameters (defaults included), so that one configuration has
    # one hash however it was written (e.g. lambda_sw: 0.05 given or left at its default)
    from ..agents import get_agent

    full = get_agent(method).config_cls.from_mapping(cfg.agent)
    d["agent"] = json.loads(json.dumps(dataclasses.asdict(full)))
    return d


def _eval_plan(split: str, episodes: int, seed: int, task: str | None, env: Mapping[str, Any], label: str) -> EvalPlan:
    body = {"split": split, "episodes": episodes, "seed": seed, "task": task, "env": dict(env)}
    return EvalPlan(eval_id=stable_hash(body, 12), split=split, episodes=episodes, seed=seed, task=task,
                    env=dict(env), label=label)


def expand(spec: ExperimentSpec, *, preset: str | None = None, code_version: str) -> list[RunPlan]:
    """The runs of a spec under ``preset`` (default: the spec's), for ``code_version``.

    Runs shared by several cells (e.g. one training evaluated under every current speed)
    appear once with all their evaluations. Pending methods give no runs.
    """
    return _expand(spec.resolved(preset), code_version)[0]


def cells(spec: ExperimentSpec, *, preset: str | None = None) -> list[Cell]:
    """The table's cells under ``preset`` (one per benchmark, task, condition and method)."""
    return _expand(spec.resolved(preset), "cells")[1]


def _split_size(benchmark: str) -> int:
    from ..envs.episodes import split_ids

    return len(split_ids(benchmark, "test"))


def _expand(spec: ExperimentSpec, code_version: str) -> tuple[list[RunPlan], list[Cell]]:
    runs: dict[str, RunPlan] = {}
    out_cells: list[Cell] = []
    registered = set(spec.registered_methods)
    axes: list[tuple[Condition | None, Any]] = [(c, v) for c in spec.conditions for v in c.values] or [(None, None)]
    for bench in spec.benchmarks:
        tasks: list[str | None] = list(spec.tasks) if bench == "crossdomain" else [None]
        episodes = min(spec.test_episodes, _split_size(bench))
        for task in tasks:
            for cond, value in axes:
                label = "nominal" if cond is None else cond.cell_label(value)
                for method in spec.methods:
                    entries: list[tuple[int, str, str]] = []
                    if method in registered:
                        for seed in spec.seeds:
                            agent_over = {cond.name: value} if cond is not None and cond.kind == "agent" else {}
                            config = _run_config(spec, method, bench, task, seed, agent_over)
                            key = stable_hash({"config": config})
                            env = {cond.name: value} if cond is not None and cond.kind == "env" else {}
                            eval_task = value if cond is not None and cond.kind == "task" else config.get("task")
                            ev = _eval_plan("test", episodes, seed, eval_task, env, label)
                            if key not in runs:
                                runs[key] = RunPlan(run_id=stable_hash({"config": config, "code_version": code_version}),
                                                    key=key, code_version=code_version, config=config, evals=[],
                                                    specs=[spec.name])
                            if ev.eval_id not in {e.eval_id for e in runs[key].evals}:
                                runs[key].evals.append(ev)
                            entries.append((seed, key, ev.eval_id))
                    out_cells.append(Cell(benchmark=bench, task=task if cond is None or cond.kind != "task" else value,
                                          condition=label, axis=None if cond is None else cond.name, value=value,
                                          method=method, pending=method not in registered, entries=tuple(entries),
                                          episodes=episodes))
    return list(runs.values()), out_cells


def merge_plans(plans: Sequence[RunPlan]) -> list[RunPlan]:
    """Plans of several specs merged by run id (their evaluations and spec names united)."""
    out: dict[str, RunPlan] = {}
    for p in plans:
        if p.run_id not in out:
            out[p.run_id] = RunPlan(run_id=p.run_id, key=p.key, code_version=p.code_version, config=p.config,
                                    evals=list(p.evals), specs=list(p.specs))
            continue
        q = out[p.run_id]
        have = {e.eval_id for e in q.evals}
        q.evals.extend(e for e in p.evals if e.eval_id not in have)
        q.specs.extend(s for s in p.specs if s not in q.specs)
    return list(out.values())
