"""The executors: runs of one or more specs on worker processes of this machine, or on Ray.

:func:`run_experiments` expands the specs, merges runs they share, skips runs whose
evaluations are all complete (:func:`cdhssrl.experiments.store.eval_complete`), and starts
one worker process per run (``python -m cdhssrl.experiments.worker``), at most
``workers`` at a time. A worker that fails (an exception, or a death by a signal such as
SIGKILL) is recorded in the run's manifest and retried ``retries`` times (default once);
the retry resumes training from the run's last checkpoint. A run locked by another
process (another ``experiment run`` on the same folder) is left to it and reported as
busy. The Ray executor runs the same worker command as a Ray task per run (its CPU and
GPU needs declared); the scheduling, retries and records are the same. One progress line per event: runs done, failed, running, elapsed time and an ETA
(mean wall time of the runs finished so far x the runs left / workers).
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from .._io import atomic_write_json
from .spec import ExperimentSpec, RunPlan, expand, load_spec, merge_plans
from .store import eval_complete, is_locked, read_manifest, run_dir, utc_now
from .worker import EXIT_BUSY, load_or_new_manifest, write_manifest

__all__ = ["SweepResult", "plan_runs", "run_experiments"]


@dataclasses.dataclass
class SweepResult:
    """What :func:`run_experiments` did, by run id."""

    total: int
    skipped: list[str]
    done: list[str]
    failed: dict[str, str]
    busy: list[str]
    wall_time: float
    #: runs not started because ``stop_after`` had passed (a later sweep does them)
    left: list[str] = dataclasses.field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failed and not self.busy and not self.left


def plan_runs(specs: Sequence[str | ExperimentSpec], *, preset: str | None = None,
              code_version: str) -> list[RunPlan]:
    """The merged runs of several specs."""
    plans: list[RunPlan] = []
    for s in specs:
        spec = s if isinstance(s, ExperimentSpec) else load_spec(s)
        plans.extend(expand(spec, preset=preset, code_version=code_version))
    return merge_plans(plans)


def run_complete(root: str | Path, plan: RunPlan) -> bool:
    folder = run_dir(root, plan)
    m = read_manifest(folder)
    if m is None or m.get("run_id") != plan.run_id:
        return False
    return all(eval_complete(folder / "eval" / e.eval_id, e.eval_id) for e in plan.evals)


def _fmt_s(s: float) -> str:
    s = int(round(max(s, 0.0)))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _signal_name(code: int) -> str:
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f"signal {-code}"


class _LocalLauncher:
    """Worker processes on this machine."""

    name = "local"

    def start(self, folder: Path, log: Any) -> Any:
        return subprocess.Popen([sys.executable, "-m", "cdhssrl.experiments.worker", str(folder / "job.json")],
                                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=dict(os.environ))

    def poll(self, handle: Any) -> int | None:
        return handle.poll()

    def pid(self, handle: Any) -> str:
        return f"pid {handle.pid}"

    def interrupt(self, handle: Any) -> None:
        try:
            handle.wait(timeout=30)  # the workers got the SIGINT too and save a checkpoint
        except subprocess.TimeoutExpired:
            handle.kill()

    def close(self) -> None:
        pass


def _ray_task(job_path: str, log_path: str) -> int:
    """A Ray task: the worker process on the Ray node (the run folder on a shared file system)."""
    with open(log_path, "ab") as log:
        return subprocess.run([sys.executable, "-m", "cdhssrl.experiments.worker", job_path], stdout=log,
                              stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, check=False).returncode


class _RayLauncher:
    """Each run a Ray task with ``cpus`` CPUs (and ``gpus`` GPUs); ``address`` an existing
    cluster (``ray.init(address=...)``), else a local instance of ``workers`` CPUs."""

    name = "ray"

    def __init__(self, *, address: str | None, workers: int, cpus: float, gpus: float) -> None:
        try:
            import ray
        except ImportError as exc:
            raise ValueError("executor: the ray executor needs the ray package (pip install 'cdhssrl[ray]' "
                             "or pip install ray)") from exc
        self.ray = ray
        env = {k: os.environ[k] for k in ("PYTHONPATH", "CDHSSRL_CODE_VERSION", "CDHSSRL_CORE_DIR") if k in os.environ}
        kw: dict[str, Any] = {"log_to_driver": False, "runtime_env": {"env_vars": env} if env else None}
        if address:
            ray.init(address=address, **kw)
        else:
            ray.init(num_cpus=max(1, int(math.ceil(workers * cpus))), include_dashboard=False, **kw)
        self.task = ray.remote(num_cpus=cpus, num_gpus=gpus, max_retries=0)(_ray_task)

    def start(self, folder: Path, log: Any) -> Any:
        log.close()  # the task appends to log.txt itself (on its node)
        return self.task.remote(str(folder / "job.json"), str(folder / "log.txt"))

    def poll(self, handle: Any) -> int | None:
        ready, _ = self.ray.wait([handle], timeout=0)
        if not ready:
            return None
        try:
            return int(self.ray.get(handle))
        except Exception:  # noqa: BLE001 - a task lost with its node: a failed attempt
            return -int(signal.SIGKILL)

    def pid(self, handle: Any) -> str:
        return f"ray task {handle.task_id().hex()[:12]}"

    def interrupt(self, handle: Any) -> None:
        self.ray.cancel(handle)

    def close(self) -> None:
        self.ray.shutdown()


def run_experiments(specs: Sequence[str | ExperimentSpec], *, out: str | Path, workers: int = 1,
                    preset: str | None = None, code_version: str, retries: int = 1, threads: int = 1,
                    command: Sequence[str] | None = None, stream: TextIO | None = None,
                    poll_s: float = 0.2, executor: str = "local", ray_address: str | None = None,
                    cpus_per_run: float = 1.0, gpus_per_run: float = 0.0,
                    stop_after: float | None = None) -> SweepResult:
    """Runs every run of ``specs`` under ``out`` (see the module docstring).

    ``executor``: ``local`` (worker processes here) or ``ray`` (Ray tasks of
    ``cpus_per_run`` CPUs and ``gpus_per_run`` GPUs on the cluster at ``ray_address``, or
    on a local ``ray.init()``); the same runs and results either way.

    ``stop_after`` (seconds): no run is started after that much wall time; the runs in
    flight finish, the others are listed in ``SweepResult.left`` (a sweep in parts).
    """
    if executor not in ("local", "ray"):
        raise ValueError(f"executor: unknown executor {executor!r}; expected local or ray")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: expected a positive integer, got {workers!r}")
    if not isinstance(retries, int) or retries < 0:
        raise ValueError(f"retries: expected a non-negative integer, got {retries!r}")
    if stop_after is not None and not (isinstance(stop_after, (int, float)) and stop_after >= 0):
        raise ValueError(f"stop_after: expected a non-negative number of seconds, got {stop_after!r}")
    stream = sys.stderr if stream is None else stream
    root = Path(out)
    plans = plan_runs(specs, preset=preset, code_version=code_version)
    cmd = list(command) if command is not None else ["cdhssrl", *sys.argv[1:]]
    t0 = time.monotonic()
    skipped = [p.run_id for p in plans if run_complete(root, p)]
    queue = deque(p for p in plans if p.run_id not in set(skipped))
    res = SweepResult(total=len(plans), skipped=skipped, done=[], failed={}, busy=[], wall_time=0.0)
    tries: dict[str, int] = {}
    running: dict[str, tuple[subprocess.Popen[bytes], RunPlan, float, Any]] = {}
    durations: list[float] = []

    def progress(event: str) -> None:
        finished = len(res.done) + len(res.skipped) + len(res.failed) + len(res.busy) + len(res.left)
        left = res.total - finished
        eta = "?"
        if durations:
            eta = _fmt_s(sum(durations) / len(durations) * left / workers)
        elif left == 0:
            eta = _fmt_s(0)
        print(f"experiment: {finished}/{res.total} runs ({len(res.skipped)} skipped, {len(res.done)} done, "
              f"{len(res.failed)} failed, {len(running)} running) elapsed {_fmt_s(time.monotonic() - t0)} "
              f"ETA {eta} | {event}", file=stream, flush=True)

    progress(f"{len(plans)} runs, {len(queue)} to do, {workers} worker(s), {executor} executor, "
             f"code version {code_version}")
    if not queue:
        res.wall_time = time.monotonic() - t0
        return res
    launcher: Any = (_LocalLauncher() if executor == "local" else
                     _RayLauncher(address=ray_address, workers=workers, cpus=cpus_per_run, gpus=gpus_per_run))

    def start(plan: RunPlan) -> None:
        folder = run_dir(root, plan)
        if run_complete(root, plan):  # finished meanwhile by another executor on this root
            res.skipped.append(plan.run_id)
            progress(f"skip {folder.name}: finished by another worker meanwhile")
            return
        if folder.is_dir() and is_locked(folder):
            # another executor's worker holds it: write nothing there (its worker would
            # find the lock too; this check keeps even job.json and log.txt untouched)
            res.busy.append(plan.run_id)
            progress(f"busy {folder.name}: another worker holds its lock; left to it")
            return
        folder.mkdir(parents=True, exist_ok=True)
        job = {"run_dir": str(folder), "plan": plan.to_dict(), "command": cmd, "threads": threads}
        atomic_write_json(folder / "job.json", job)
        log = open(folder / "log.txt", "ab")
        log.write(f"\n==== {utc_now()} attempt on {socket.gethostname()} ====\n".encode())
        log.flush()
        proc = launcher.start(folder, log)
        tries[plan.run_id] = tries.get(plan.run_id, 0) + 1
        running[plan.run_id] = (proc, plan, time.monotonic(), log)
        progress(f"start {folder.name} ({launcher.pid(proc)}, try {tries[plan.run_id]})")

    def record_signal(plan: RunPlan, code: int, t_start: float) -> str:
        folder = run_dir(root, plan)
        job = {"plan": plan.to_dict(), "command": cmd}
        m = load_or_new_manifest(folder, job)
        err = f"worker killed by {_signal_name(code)}"
        if m["attempts"] and m["attempts"][-1].get("status") == "running":
            a = m["attempts"][-1]
        else:
            a = {"start": None, "host": socket.gethostname()}
            m["attempts"].append(a)
        a.update(end=utc_now(), status="killed", error=err, wall_time=time.monotonic() - t_start)
        m.update(status="failed", error=err, end=a["end"])
        m["wall_time"] = float(m.get("wall_time") or 0.0) + a["wall_time"]
        write_manifest(folder, m)
        return err

    try:
        while queue or running:
            if queue and stop_after is not None and time.monotonic() - t0 >= stop_after:
                res.left.extend(p.run_id for p in queue)
                queue.clear()
                progress(f"time limit reached: {len(res.left)} run(s) left for a later sweep")
            while queue and len(running) < workers:
                start(queue.popleft())
            if not running:
                break
            time.sleep(poll_s)
            for rid in list(running):
                proc, plan, t_start, log = running[rid]
                code = launcher.poll(proc)
                if code is None:
                    continue
                if not log.closed:
                    log.close()
                del running[rid]
                name = run_dir(root, plan).name
                if code == 0 and run_complete(root, plan):
                    res.done.append(rid)
                    durations.append(time.monotonic() - t_start)
                    progress(f"done {name}")
                    continue
                if code == EXIT_BUSY:
                    res.busy.append(rid)
                    progress(f"busy {name}: another worker holds its lock; left to it")
                    continue
                if code < 0:
                    err = record_signal(plan, code, t_start)
                else:
                    m = read_manifest(run_dir(root, plan)) or {}
                    err = m.get("error") or f"worker exited with code {code} (see {run_dir(root, plan) / 'log.txt'})"
                if tries[rid] <= retries:
                    queue.append(plan)
                    progress(f"failed {name}: {err}; retrying")
                else:
                    res.failed[rid] = err
                    progress(f"failed {name}: {err}; giving up after {tries[rid]} tries")
    except KeyboardInterrupt:
        for proc, _, _, _ in running.values():
            launcher.interrupt(proc)
        raise
    finally:
        launcher.close()
    res.wall_time = time.monotonic() - t0
    progress("finished" + (f"; failed: {', '.join(res.failed)}" if res.failed else ""))
    return res
