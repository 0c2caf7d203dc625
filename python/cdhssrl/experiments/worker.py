"""One run in its own process: ``python -m cdhssrl.experiments.worker <run>/job.json``.

Takes the run folder's lock (exit code 75 if another worker holds it), trains with
``cdhssrl.training.train(config, resume=True)`` unless training finished (a corrupt
``last.pt`` is moved to ``train.corrupt/`` and training restarts), then runs each
evaluation that is not complete. The manifest records every attempt; an exception is
recorded with its traceback (exit code 1).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import socket
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from .._io import atomic_write_json
from .store import FORMAT, MANIFEST, RunBusy, RunLock, commit_of, eval_complete, mark_eval_done, read_json, \
    read_manifest, utc_now

EXIT_BUSY = 75


def new_manifest(job: dict[str, Any]) -> dict[str, Any]:
    plan = job["plan"]
    return {"format": FORMAT, "version": 1, "run_id": plan["run_id"], "key": plan["key"],
            "code_version": plan["code_version"], "commit": commit_of(plan["code_version"]),
            "method": plan["config"]["method"], "seed": plan["config"]["seed"], "config": plan["config"],
            "specs": plan["specs"], "command": job.get("command"), "host": socket.gethostname(),
            "status": "new", "start": None, "end": None, "wall_time": 0.0, "attempts": [], "train": None,
            "evaluations": {}}


def load_or_new_manifest(folder: Path, job: dict[str, Any]) -> dict[str, Any]:
    m = read_manifest(folder)
    if m is None or m.get("run_id") != job["plan"]["run_id"]:
        return new_manifest(job)
    plan = job["plan"]
    m["specs"] = sorted(set(m.get("specs") or []) | set(plan["specs"]))
    m["command"] = job.get("command")
    return m


def write_manifest(folder: Path, m: dict[str, Any]) -> None:
    from ..training.checkpoint import _json_safe

    atomic_write_json(folder / MANIFEST, _json_safe(m))


def _train(folder: Path, config: dict[str, Any], attempt: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
    """The agent to evaluate (trained, or built untrained) and what the manifest records."""
    from ..agents import get_agent
    from ..training import load_agent, load_config, make_env_factory, resolve_device, train
    from ..training.checkpoint import load_checkpoint

    tdir = folder / "train"
    cfg = load_config({**config, "out_dir": str(tdir)})
    cls = get_agent(cfg.method)
    if not cls.trainable:
        return cls(cfg, make_env_factory(cfg), resolve_device(cfg.device)), {"trained": False}
    last = tdir / "last.pt"
    if last.exists():
        try:
            load_checkpoint(last)
        except (ValueError, FileNotFoundError) as exc:
            attempt.setdefault("notes", []).append(f"corrupt checkpoint, training restarted: {exc}")
            aside = folder / "train.corrupt"
            shutil.rmtree(aside, ignore_errors=True)
            tdir.rename(aside)
    results = read_json(tdir / "results.json")
    ckpt = None
    if results is not None and int(results.get("steps") or -1) >= cfg.total_steps:
        for name in ("best.pt", "last.pt"):
            try:
                load_checkpoint(tdir / name)
                ckpt = tdir / name
                break
            except (ValueError, FileNotFoundError):
                continue
    info: dict[str, Any] = {"trained": True}
    if ckpt is None:
        res = train(cfg, resume=True, progress=True, stream=sys.stdout, command=attempt.get("command"))
        ckpt = res.best_checkpoint or res.last_checkpoint
        info.update(steps=res.steps, resumed_from=res.resumed_from, best_step=res.best_step,
                    train_wall_time=res.wall_time)
        if res.resumed_from is not None:
            attempt.setdefault("notes", []).append(f"training resumed from step {res.resumed_from}")
    else:
        info.update(steps=results.get("steps"), resumed_from=results.get("resumed_from"),
                    best_step=results.get("best_step"), train_wall_time=results.get("wall_time"))
    info["checkpoint"] = str(Path(ckpt).relative_to(folder))
    return load_agent(ckpt, device=cfg.device), info


def run_job(job: dict[str, Any]) -> int:
    """Executes one job (see the module docstring); returns the exit code."""
    folder = Path(job["run_dir"])
    folder.mkdir(parents=True, exist_ok=True)
    lock = RunLock(folder)
    try:
        lock.acquire()
    except RunBusy as exc:
        print(f"busy: {exc}", file=sys.stderr)
        return EXIT_BUSY
    try:
        return _run_locked(folder, job)
    finally:
        lock.release()


def _run_locked(folder: Path, job: dict[str, Any]) -> int:
    import torch

    plan = job["plan"]
    if read_manifest(folder) is not None and all(eval_complete(folder / "eval" / e["eval_id"], e["eval_id"])
                                                 for e in plan["evals"]):
        return 0  # finished by another worker between the executor's check and this lock: nothing to add
    torch.set_num_threads(max(1, int(job.get("threads", 1))))
    m = load_or_new_manifest(folder, job)
    from ..training import resolve_device

    attempt: dict[str, Any] = {"start": utc_now(), "end": None, "pid": os.getpid(), "host": socket.gethostname(),
                               "status": "running", "command": job.get("command"),
                               "device": str(resolve_device(plan["config"]["device"]))}
    m["attempts"].append(attempt)
    m["status"] = "running"
    m["start"] = m.get("start") or attempt["start"]
    m["end"] = None
    write_manifest(folder, m)
    t0 = time.monotonic()
    agent = None
    try:
        todo = [e for e in plan["evals"] if not eval_complete(folder / "eval" / e["eval_id"], e["eval_id"])]
        if todo:
            agent, info = _train(folder, plan["config"], attempt)
            m["train"] = info
            write_manifest(folder, m)
        for e in plan["evals"]:
            m["evaluations"].setdefault(e["eval_id"], dict(e))
        for e in todo:
            _evaluate(folder, agent, e)
            m["evaluations"][e["eval_id"]] = {**e, "status": "done", "end": utc_now()}
            write_manifest(folder, m)
        status, code = "done", 0
    except BaseException as exc:  # noqa: BLE001 - recorded, then re-raised for KeyboardInterrupt
        attempt["error"] = f"{type(exc).__name__}: {exc}"
        attempt["traceback"] = traceback.format_exc()
        status, code = ("interrupted", 130) if isinstance(exc, KeyboardInterrupt) else ("failed", 1)
        traceback.print_exc()
    finally:
        if agent is not None:
            try:
                agent.close()
            except Exception:  # noqa: BLE001
                pass
    attempt["end"] = utc_now()
    attempt["status"] = status
    attempt["wall_time"] = time.monotonic() - t0
    m["status"] = status
    m["end"] = attempt["end"]
    m["wall_time"] = float(m.get("wall_time") or 0.0) + attempt["wall_time"]
    if status == "failed":
        m["error"] = attempt["error"]
    else:
        m.pop("error", None)
    write_manifest(folder, m)
    return code


def _evaluate(folder: Path, agent: Any, e: dict[str, Any]) -> None:
    from ..jobs.evaluate import evaluate_to

    base = agent.config
    cfg = dataclasses.replace(base, env={**base.env, **e["env"]}, task=e["task"])
    out = folder / "eval" / e["eval_id"]
    (out / "done.json").unlink(missing_ok=True)
    evaluate_to(out, agent, cfg, split=e["split"], episodes=e["episodes"], seed=e["seed"], label=base.method)
    mark_eval_done(out, e)


def main(argv: list[str] | None = None) -> int:
    import json

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m cdhssrl.experiments.worker RUN/job.json", file=sys.stderr)
        return 2
    job = json.loads(Path(args[0]).read_text(encoding="utf-8"))
    return run_job(job)


if __name__ == "__main__":
    sys.exit(main())
