"""Checkpoints of a run: ``last.pt``, ``best.pt`` and ``manifest.json``, written atomically.

A checkpoint is a ``torch.save`` of a plain dict (loadable with
``torch.load(weights_only=True)``)::

    {"format": "cdhssrl-checkpoint", "version": 1, "step": int, "method": str,
     "config": dict, "config_hash": str, "signature": {"obs_dim": int, "action": str},
     "metrics": dict | None, "history": [...], "best": {...} | None,
     "state": <Method.state_dict()>, "runner": dict, "digest": str}

``digest`` is a SHA-256 over everything else (keys, numbers, strings and tensor bytes):
a file that is truncated, or altered anywhere, fails to load with a ValueError naming it.
``best.pt`` is the checkpoint with the best validation score (:data:`BEST_KEYS`, compared
in order: val success rate, then val mean return). Every file is written to a temporary
name, synced and renamed over the old one (``os.replace``), so a kill at any moment
leaves the previous complete file or the new one.

With ``keep_evaluated`` every validated state is also kept as
``checkpoints/step_<step>.pt`` (same format), e.g. for a learning curve on the test split
drawn after training (``benchmarks/learning_report.py --test-curve``).
"""

from __future__ import annotations

import hashlib
import io
import math
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .._io import atomic_write_bytes, atomic_write_json

__all__ = ["BEST_KEYS", "CheckpointManager", "git_commit", "load_agent", "load_checkpoint", "save_agent"]

FORMAT = "cdhssrl-checkpoint"
VERSION = 1
#: Validation metrics that choose ``best.pt``, compared in this order (larger is better).
BEST_KEYS = ("val/SR", "val/mean_return")


def git_commit(cwd: str | Path | None = None) -> str | None:
    """``git rev-parse HEAD`` of the source tree (None without git or outside a checkout)."""
    try:
        r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd or Path(__file__).resolve().parent,
                           capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    out = r.stdout.strip()
    return out if r.returncode == 0 and len(out) == 40 else None


def _digest(obj: Any, h: Any) -> None:
    if isinstance(obj, Mapping):
        h.update(b"{")
        for k in sorted(obj, key=str):
            h.update(repr(k).encode() + b":")
            _digest(obj[k], h)
        h.update(b"}")
    elif isinstance(obj, (list, tuple)):
        h.update(b"[" if isinstance(obj, list) else b"(")
        for v in obj:
            _digest(v, h)
        h.update(b"]")
    elif isinstance(obj, torch.Tensor):
        t = obj.detach().cpu().contiguous()
        h.update(f"T{t.dtype}{tuple(t.shape)}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    elif isinstance(obj, float):
        h.update(b"f" + (b"nan" if math.isnan(obj) else repr(obj).encode()))
    else:
        h.update(f"{type(obj).__name__}:{obj!r}".encode())


def payload_digest(payload: Mapping[str, Any]) -> str:
    """The SHA-256 of a checkpoint payload without its ``digest`` key."""
    h = hashlib.sha256()
    _digest({k: v for k, v in payload.items() if k != "digest"}, h)
    return h.hexdigest()


def to_saveable(obj: Any, where: str = "state") -> Any:
    """``obj`` with numpy arrays and scalars turned into tensors and numbers; raises
    TypeError naming the path of anything torch.load(weights_only=True) would refuse."""
    if isinstance(obj, Mapping):
        return {k: to_saveable(v, f"{where}[{k!r}]") for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        seq = [to_saveable(v, f"{where}[{i}]") for i, v in enumerate(obj)]
        return seq if isinstance(obj, list) else tuple(seq)
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj).copy())
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str, torch.Tensor, torch.dtype, torch.device)):
        return obj.detach().cpu() if isinstance(obj, torch.Tensor) else obj
    raise TypeError(f"{where}: {type(obj).__name__} cannot go into a checkpoint "
                    "(tensors, numbers, strings, lists and dicts only)")


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Reads and checks a checkpoint (format, version, digest).

    Raises:
        FileNotFoundError: no such file.
        ValueError: naming the file, when it is corrupt, truncated or not a checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds on a bad file
        raise ValueError(f"{path}: corrupt or unreadable checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{path}: not a cdhssrl checkpoint")
    if payload.get("version") != VERSION:
        raise ValueError(f"{path}: checkpoint version {payload.get('version')!r}, this code reads {VERSION}")
    if payload.get("digest") != payload_digest(payload):
        raise ValueError(f"{path}: corrupt checkpoint (its digest does not match its content)")
    return payload


def _score(metrics: Mapping[str, Any] | None, keys: Sequence[str]) -> list[float] | None:
    if not metrics or any(k not in metrics for k in keys):
        return None
    out = []
    for k in keys:
        v = metrics[k]
        out.append(float(v) if isinstance(v, (int, float)) and math.isfinite(float(v)) else -math.inf)
    return out


class CheckpointManager:
    """Saves and loads the checkpoints of one run folder.

    Args:
        run_dir: the run folder (``last.pt``, ``best.pt``, ``manifest.json``).
        method: the run's method name (stored; checked on load).
        config: the run's :class:`TrainConfig` (stored with its hash; checked on load).
        signature: ``{"obs_dim": ..., "action": ...}`` of the run's environments (checked on load).
        command: the command line (default ``sys.argv``).
        best_keys: validation metrics choosing ``best.pt``.
        keep_evaluated: also keep every validated state as ``checkpoints/step_<step>.pt``.
    """

    def __init__(self, run_dir: str | Path, *, method: str, config: Any = None,
                 signature: Mapping[str, Any] | None = None, command: Sequence[str] | None = None,
                 best_keys: Sequence[str] = BEST_KEYS, keep_evaluated: bool = False) -> None:
        self.keep_evaluated = bool(keep_evaluated)
        self.run_dir = Path(run_dir)
        self.method = method
        self.config = config
        self.signature = dict(signature or {})
        self.command = list(command if command is not None else sys.argv)
        self.best_keys = tuple(best_keys)
        self.history: list[dict[str, Any]] = []
        self.best: dict[str, Any] | None = None
        self._commit = git_commit()
        self._created = time.strftime("%Y-%m-%dT%H:%M:%S%z")

    @property
    def last_path(self) -> Path:
        return self.run_dir / "last.pt"

    @property
    def best_path(self) -> Path:
        return self.run_dir / "best.pt"

    def kept_path(self, step: int) -> Path:
        """Where ``keep_evaluated`` keeps the validated state of ``step``."""
        return self.run_dir / "checkpoints" / f"step_{int(step):09d}.pt"

    @property
    def manifest_path(self) -> Path:
        return self.run_dir / "manifest.json"

    def _config_dict(self) -> dict[str, Any] | None:
        return self.config.to_dict() if self.config is not None else None

    def save(self, state: Mapping[str, Any], step: int, metrics: Mapping[str, Any] | None = None, *,
             runner: Mapping[str, Any] | None = None) -> Path:
        """Writes ``last.pt`` (and ``best.pt`` when ``metrics`` beat the best so far), then
        the manifest. ``metrics`` with the :data:`BEST_KEYS` values are validation results
        of this very state; other saves (between evaluations) only update ``last.pt``."""
        metrics = {k: (float(v) if isinstance(v, (int, float, np.number)) and not isinstance(v, bool) else v)
                   for k, v in (metrics or {}).items()}
        score = _score(metrics, self.best_keys)
        if metrics:
            self.history.append({"step": int(step), "time": time.time(), **metrics})
        is_best = score is not None and (self.best is None or score > list(self.best["score"]))
        if is_best:
            self.best = {"step": int(step), "score": score, "metrics": dict(metrics)}
        payload: dict[str, Any] = {
            "format": FORMAT, "version": VERSION, "step": int(step), "method": self.method,
            "config": self._config_dict(),
            "config_hash": self.config.config_hash() if self.config is not None else None,
            "signature": dict(self.signature), "metrics": metrics or None,
            "history": [dict(h) for h in self.history], "best": dict(self.best) if self.best else None,
            "state": to_saveable(dict(state)), "runner": to_saveable(dict(runner or {}), "runner"),
        }
        payload["digest"] = payload_digest(payload)
        buf = io.BytesIO()
        torch.save(payload, buf)
        data = buf.getvalue()
        atomic_write_bytes(self.last_path, data)
        if is_best:
            atomic_write_bytes(self.best_path, data)
        if self.keep_evaluated and score is not None:
            self.kept_path(step).parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(self.kept_path(step), data)
        self.write_manifest(int(step))
        return self.last_path

    def write_manifest(self, step: int) -> Path:
        return atomic_write_json(self.manifest_path, _json_safe({
            "method": self.method,
            "config": self._config_dict(),
            "config_hash": self.config.config_hash() if self.config is not None else None,
            "seed": getattr(self.config, "seed", None),
            "step": int(step),
            "signature": self.signature,
            "git_commit": self._commit,
            "command": self.command,
            "python": sys.version.split()[0],
            "torch": torch.__version__,
            "numpy": np.__version__,
            "created": self._created,
            "updated": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "best": self.best,
            "history": self.history,
        }))

    def load(self, path: str | Path | None = None, *, check: bool = True) -> dict[str, Any]:
        """Reads a checkpoint (default ``last.pt``); with ``check``, raises ValueError naming
        what differs from this run (method, observation/action signature, config hash), and
        restores the metric history and best score for further saves."""
        path = Path(path) if path is not None else self.last_path
        payload = load_checkpoint(path)
        if check:
            self.check_compatible(payload, path)
        self.history = [dict(h) for h in payload.get("history") or []]
        self.best = dict(payload["best"]) if payload.get("best") else None
        return payload

    def check_compatible(self, payload: Mapping[str, Any], path: str | Path = "checkpoint") -> None:
        diffs = []
        if payload.get("method") != self.method:
            diffs.append(f"method {payload.get('method')!r} (this run: {self.method!r})")
        stored_sig = payload.get("signature") or {}
        for k in sorted(set(stored_sig) | set(self.signature)):
            if stored_sig.get(k) != self.signature.get(k):
                diffs.append(f"{k} {stored_sig.get(k)!r} (this run: {self.signature.get(k)!r})")
        if self.config is not None and payload.get("config_hash") != self.config.config_hash():
            old = payload.get("config") or {}
            new = self.config.to_dict()
            from .config import HASHED_FIELDS

            fields = [f for f in HASHED_FIELDS if old.get(f) != new.get(f)] or ["config_hash"]
            diffs.append("config " + ", ".join(f"{f} {old.get(f)!r} (this run: {new.get(f)!r})" for f in fields))
        if diffs:
            raise ValueError(f"{path}: checkpoint does not match this run: " + "; ".join(diffs))


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else (1e308 if obj > 0 else -1e308)
    if isinstance(obj, (np.generic,)):
        return _json_safe(obj.item())
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    return repr(obj)


def save_agent(agent: Any, path: str | Path) -> Path:
    """Writes ``agent`` (an :class:`~cdhssrl.agents.Agent` built by the runner or
    :func:`load_agent`) as a checkpoint: method, configuration, observation signature and
    layout, commit and state, loadable by :func:`load_agent` and ``cdhssrl eval``."""
    from .runner import env_signature

    path = Path(path)
    probe = agent.env_factory("val")
    try:
        sig = env_signature(probe)
    finally:
        probe.close()
    mgr = CheckpointManager(path.parent, method=agent.name, config=agent.config, signature=sig)
    payload: dict[str, Any] = {
        "format": FORMAT, "version": VERSION, "step": int(agent.env_steps), "method": agent.name,
        "config": mgr._config_dict(), "config_hash": agent.config.config_hash(), "signature": sig,
        "metrics": None, "history": [], "best": None, "state": to_saveable(dict(agent.state_dict())),
        "runner": {}, "commit": git_commit(),
    }
    payload["digest"] = payload_digest(payload)
    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write_bytes(path, buf.getvalue())
    return path


def load_agent(path: str | Path, *, device: str = "cpu", **config_overrides: Any) -> Any:
    """The agent of a checkpoint: its method's class built from the stored configuration
    (``config_overrides`` on top, e.g. ``benchmark``), its state loaded.

    Raises:
        ValueError: naming the file: corrupt, or its observation signature or layout differs
            from what the environment of its configuration produces now (another layout).
    """
    from ..agents import get_agent
    from .config import load_config, resolve_device
    from .runner import env_signature, make_env_factory

    payload = load_checkpoint(path)
    stored = dict(payload["config"] or {})
    stored.update({k: v for k, v in config_overrides.items() if v is not None})
    if config_overrides.get("benchmark") not in (None, "crossdomain") and config_overrides.get("task") is None:
        stored["task"] = None  # tasks belong to crossdomain
    stored["device"] = device
    stored.pop("out_dir", None)
    cfg = load_config(stored)
    factory = make_env_factory(cfg)
    probe = factory("val")
    try:
        sig = env_signature(probe)
    finally:
        probe.close()
    old = payload.get("signature") or {}
    for k in ("obs_dim", "obs_layout", "action"):
        if k in old and old[k] != sig.get(k):
            raise ValueError(f"{path}: checkpoint {k} {old[k]!r} does not match the environment's {sig.get(k)!r}")
    agent = get_agent(cfg.method)(cfg, factory, resolve_device(device))
    agent.load_state_dict(payload["state"])
    return agent
