"""Evaluation jobs shared by ``cdhssrl eval`` and the main job: a checkpoint or an
untrained method on a benchmark split's fixed episodes, with metrics and output files."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from .._io import atomic_write_bytes, atomic_write_json

#: The paper's metrics (Eq. 23-30), in table order.
PAPER_METRICS = ("SR", "CR", "SVR", "APL", "ANT", "EC", "SSI", "CTS")


def load_method(checkpoint: str | Path | None = None, *, method: str | None = None, device: str = "cpu",
                benchmark: str | None = None, task: str | None = None, dynamics: str | None = None,
                preset: str | None = None) -> tuple[Any, Any]:
    """``(method, config)`` from a checkpoint (its stored configuration, with the given
    benchmark / task / dynamics overriding it) or an untrained method by name, in the
    environment of ``preset`` (its ``env`` options, e.g. the quick preset's plan map, so
    that the method runs where the learned ones were trained; default ``smoke``: the
    environment's defaults).

    Raises:
        ValueError: a corrupt or mismatched checkpoint, an unknown method, or a method that
            must be trained first.
    """
    from ..agents import get_agent
    from ..training import load_agent, load_config, make_env_factory, resolve_device

    if checkpoint is not None:
        if preset is not None:
            raise ValueError("preset: a checkpoint runs in its own stored environment; --preset goes with --method")
        m = load_agent(checkpoint, device=device, benchmark=benchmark, task=task, dynamics=dynamics)
        return m, m.config
    if method is None:
        raise ValueError("method: give a checkpoint or a method name")
    cfg = load_config(None, method=method, benchmark=benchmark or "crossdomain", task=task, dynamics=dynamics or "ode",
                      device=device, preset=preset or "smoke")
    cls = get_agent(cfg.method)
    if cls.trainable:
        raise ValueError(f"method: {cfg.method!r} must be trained first; evaluate its checkpoint with --checkpoint")
    m = cls(cfg, make_env_factory(cfg), resolve_device(device))
    return m, cfg


def evaluate_to(out: str | Path, method: Any, cfg: Any, *, split: str = "test", episodes: int | None = 100,
                seed: int = 0, label: str | None = None) -> dict[str, Any]:
    """Runs the agent's deterministic policy on the split's first ``episodes`` episodes; writes
    ``metrics.json``, ``metrics.md`` and ``episodes.npz`` under ``out``; returns the summary
    (``metrics`` and ``logs`` included)."""
    from ..episodes import save_npz
    from ..evaluation import evaluate
    from ..metrics import compute_metrics, markdown_table

    env_kwargs = {k: v for k, v in cfg.env.items() if k != "episodes"}
    logs = evaluate(method, cfg.benchmark, split=split, episodes=episodes, seed=seed,
                    dynamics=cfg.dynamics, task=cfg.task, **env_kwargs)
    env_info = {"benchmark": cfg.benchmark, "task": cfg.task, "dynamics": cfg.dynamics, "env": env_kwargs}
    for log in logs:
        log.extra["env"] = env_info
    m = compute_metrics(logs)
    out = Path(out)
    label = label or cfg.method
    summary = {"method": cfg.method, "label": label, "benchmark": cfg.benchmark, "task": cfg.task,
               "dynamics": cfg.dynamics, "split": split, "episodes": len(logs), "seed": seed, "env": env_kwargs,
               "metrics": {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in m.items()}}
    atomic_write_json(out / "metrics.json", summary)
    table = markdown_table([{"method": label, **{k: m[k] for k in PAPER_METRICS}}], ["method", *PAPER_METRICS])
    atomic_write_bytes(out / "metrics.md", (f"{cfg.benchmark} {split}, {len(logs)} episodes "
                                            f"({cfg.dynamics})\n\n{table}\n").encode("utf-8"))
    save_npz(out / "episodes.npz", logs)
    return {**summary, "metrics_raw": m, "logs": logs, "table": table}
