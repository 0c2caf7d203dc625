"""``cdhssrl reproduce``: every shipped spec at one preset, then the report (issue #12).

:func:`reproduce` runs the runs of all shipped specs (``table1``..``table7``,
``figure5``..``figure10``; runs they share are run once) with
:func:`~cdhssrl.experiments.executor.run_experiments` under ``<out>`` and writes the
report of every spec to ``<out>/report`` (or ``report_dir``): the tables as Markdown, CSV
and LaTeX, the figures as PNG and PDF, ``report.json`` and an ``index.md`` saying, per
table and figure, whether it is complete. A table is complete when every cell of a
registered method has all its seeds; methods not implemented yet (``pending`` in the
spec) are listed as pending, never as failures. Smoke-preset outputs carry
:data:`~cdhssrl.experiments.report.SMOKE_LABEL`.

The sweep is resumable (finished runs are skipped, interrupted ones resume from their
checkpoint), so it can run in parts: ``stop_after`` (``--hours``) stops starting runs
after that much time, and the same command later goes on.

:func:`estimate` gives, per run, its state and an estimated wall time (``--dry-run``):
from the finished runs under ``<out>`` of the same method, benchmark and preset when
there are any (their training s/step and evaluation s/episode), else from the rates
measured on this project's 2-core machine (:data:`RATES`, docs/benchmarks.md).
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from .._io import atomic_write_bytes
from .executor import SweepResult, _fmt_s, plan_runs, run_complete, run_experiments
from .report import SMOKE_LABEL, write_report
from .spec import ExperimentSpec, RunPlan, list_specs, load_spec
from .store import read_json, read_manifest, run_dir

__all__ = ["RATES", "ReproduceResult", "RunEstimate", "estimate", "estimate_text", "reproduce"]

#: Per-preset rates of one run on the 2-core machine, two runs at a time (docs/benchmarks.md,
#: "Run of 2026-12-24: the learning curve on the test split" and "Experiment pipeline"; the
#: smoke ones from the smoke sweep at load 8, where a worker's start dominates):
#: ``train_steps_per_s`` env steps per second of a training over its whole budget (updates
#: and validations included: CD-HSSRL's quick 600k steps took 9.3 min per run, about 1,080
#: steps/s, after the vectorised collection of issue #9), ``eval_s`` the
#: seconds per test episode of a trained agent and of an untrained controller, and
#: ``overhead_s`` a worker's start (interpreter, torch import, environment build).
RATES: dict[str, dict[str, float]] = {
    "smoke": {"train_steps_per_s": 35.0, "eval_s_trained": 6.0, "eval_s_untrained": 0.1, "overhead_s": 6.0},
    "quick": {"train_steps_per_s": 1080.0, "eval_s_trained": 3.0, "eval_s_untrained": 0.7, "overhead_s": 10.0},
    "paper": {"train_steps_per_s": 1080.0, "eval_s_trained": 3.0, "eval_s_untrained": 0.7, "overhead_s": 10.0},
}


@dataclasses.dataclass
class RunEstimate:
    """One run of a sweep: its state (``done``, ``todo``, ``partial``, ``failed``) and the
    estimated wall time it still needs (0 when done)."""

    plan: RunPlan
    folder: Path
    state: str
    seconds: float
    source: str
    trained: bool
    train_steps: int
    episodes: int


@dataclasses.dataclass
class ReproduceResult:
    """What :func:`reproduce` did: the sweep, the report's files and per-spec status."""

    sweep: SweepResult
    report_dir: Path
    written: list[Path]
    status: dict[str, dict[str, Any]]

    @property
    def ok(self) -> bool:
        return self.sweep.ok


def all_specs(names: Sequence[str] | None = None) -> list[ExperimentSpec]:
    """The shipped specs (or ``names``), loaded; an unknown name is a ValueError naming it."""
    return [load_spec(n) for n in (list(names) if names else list_specs())]


def _trainable(method: str) -> bool:
    from ..agents import get_agent

    return bool(get_agent(method).trainable)


def _measured_rates(root: Path) -> dict[tuple[str, str, str], dict[str, float]]:
    """Training s/step and evaluation s/episode of the finished runs under ``root``,
    medians by (method, benchmark, preset): training wall time / steps of runs trained in
    one attempt, and (wall time - training - the worker's start) / test episodes."""
    acc: dict[tuple[str, str, str], dict[str, list[float]]] = {}
    base = root / "runs"
    for folder in sorted(base.iterdir()) if base.is_dir() else []:
        m = read_manifest(folder)
        if m is None or m.get("status") != "done":
            continue
        cfg = m.get("config") or {}
        k = (str(cfg.get("method")), str(cfg.get("benchmark")), str(cfg.get("preset")))
        d = acc.setdefault(k, {"step": [], "episode": []})
        train = m.get("train") or {}
        wall = float(m.get("wall_time") or 0.0)
        tw = train.get("train_wall_time")
        steps = train.get("steps")
        if train.get("trained") and isinstance(tw, (int, float)) and isinstance(steps, int) and steps > 0 \
                and train.get("resumed_from") is None:
            d["step"].append(float(tw) / steps)
        else:
            tw = 0.0 if not train.get("trained") else None
        episodes = sum(int(e.get("episodes") or 0) for e in (m.get("evaluations") or {}).values())
        over = RATES.get(k[2], RATES["quick"])["overhead_s"]  # the worker's start, counted apart
        if tw is not None and episodes > 0 and wall > tw:
            d["episode"].append(max(wall - float(tw) - over, 0.0) / episodes)
    return {k: {n: statistics.median(v) for n, v in d.items() if v} for k, d in acc.items()}


def _state(root: Path, plan: RunPlan) -> str:
    if run_complete(root, plan):
        return "done"
    m = read_manifest(run_dir(root, plan))
    if m is None:
        return "todo"
    if m.get("status") == "failed":
        return "failed"
    return "partial"


def _steps_done(folder: Path) -> int:
    """Training steps a partial run has behind it (its last validation row's step, a lower
    bound of its last checkpoint), 0 when none."""
    res = read_json(folder / "train" / "results.json")
    if res is not None and isinstance(res.get("steps"), int):
        return res["steps"]
    try:
        lines = (folder / "train" / "eval.csv").read_text(encoding="utf-8").splitlines()
    except OSError:
        return 0
    for line in reversed(lines[1:]):
        head = line.split(",", 1)[0]
        if head.isdigit():
            return int(head)
    return 0


def estimate(preset: str, *, out: str | Path, code_version: str, specs: Sequence[str] | None = None
             ) -> list[RunEstimate]:
    """Every run of the specs at ``preset``: its state and the wall time it still needs
    (see the module docstring)."""
    root = Path(out)
    plans = plan_runs(all_specs(specs), preset=preset, code_version=code_version)
    measured = _measured_rates(root)
    out_list = []
    for plan in plans:
        cfg = plan.config
        folder = run_dir(root, plan)
        state = _state(root, plan)
        trained = _trainable(plan.method)
        steps = int(cfg["total_steps"]) if trained else 0
        episodes = sum(e.episodes for e in plan.evals)
        rates = RATES.get(str(cfg.get("preset")), RATES["quick"])
        got = measured.get((plan.method, str(cfg.get("benchmark")), str(cfg.get("preset"))), {})
        s_step = got.get("step", 1.0 / rates["train_steps_per_s"])
        s_ep = got.get("episode", rates["eval_s_trained" if trained else "eval_s_untrained"])
        source = "measured here" if got else "docs/benchmarks.md rates"
        if state == "done":
            seconds = 0.0
        else:
            left = max(steps - (_steps_done(folder) if state == "partial" else 0), 0)
            seconds = rates["overhead_s"] + left * s_step + episodes * s_ep
        out_list.append(RunEstimate(plan=plan, folder=folder, state=state, seconds=seconds, source=source,
                                    trained=trained, train_steps=steps, episodes=episodes))
    return out_list


def estimate_text(ests: Sequence[RunEstimate], *, preset: str, workers: int, code_version: str,
                  verbose: bool = True) -> str:
    """The ``--dry-run`` listing: one line per run, then per-spec counts and the ETA."""
    lines = []
    if verbose:
        for e in ests:
            eta = "-" if e.state == "done" else _fmt_s(e.seconds)
            what = (f"train {e.train_steps} steps, " if e.trained else "untrained, ") + f"{e.episodes} test episodes"
            lines.append(f"{e.state:<8}{eta:>9}  {e.folder}  ({what}; {', '.join(e.plan.specs)})")
    per_spec: dict[str, list[RunEstimate]] = {}
    for e in ests:
        for s in e.plan.specs:
            per_spec.setdefault(s, []).append(e)
    lines.append("")
    lines.append(f"{'spec':<10}{'runs':>6}{'done':>6}{'run time left':>15}")
    for s in sorted(per_spec):
        es = per_spec[s]
        lines.append(f"{s:<10}{len(es):>6}{sum(e.state == 'done' for e in es):>6}"
                     f"{_fmt_s(sum(e.seconds for e in es)):>15}")
    done = sum(e.state == "done" for e in ests)
    total_s = sum(e.seconds for e in ests)
    trainings = sum(e.trained for e in ests)
    states = {k: sum(e.state == k for e in ests) for k in ("done", "partial", "failed", "todo")}
    longest = max((e.seconds for e in ests), default=0.0)
    eta = max(total_s / max(workers, 1), longest)
    sources = sorted({e.source for e in ests if e.state != "done"})
    lines.append("")
    lines.append(f"preset {preset}, code version {code_version}: {len(ests)} runs ({trainings} trainings, "
                 f"{len(ests) - trainings} untrained), {done} done, " + ", ".join(f"{v} {k}" for k, v in states.items()
                                                                                if k != "done"))
    lines.append(f"run time left {_fmt_s(total_s)} ({total_s / 3600:.1f} h); ETA with {workers} worker(s): "
                 f"{_fmt_s(eta)} ({eta / 3600:.1f} h); estimates from {' and '.join(sources) or '-'}")
    if preset == "smoke":
        lines.append(SMOKE_LABEL)
    if preset == "paper" and "docs/benchmarks.md rates" in sources:
        lines.append("paper preset: no paper-preset run has been timed; these figures use the quick preset's "
                     "per-step rate, a lower bound on a CPU (2x256 networks, one update per 2 env steps); "
                     "finish one paper run on the target machine and the estimate uses its rates")
    return "\n".join(lines) + "\n"


def _status_line(name: str, st: dict[str, Any]) -> str:
    if st["complete"] and not st["pending"]:
        return "complete"
    if st["complete"]:
        return f"complete (pending methods, not implemented yet: {', '.join(st['pending'])})"
    txt = f"incomplete: {st['missing_cells']} of {st['cells']} cells without all their seeds"
    if st["pending"]:
        txt += f"; pending methods: {', '.join(st['pending'])}"
    return txt


def runs_summary(report_dir: Path) -> str | None:
    """One line on the runs a report uses, from its ``manifests/`` copies: how many, the
    first start and last end (UTC), their summed wall time and the hosts; ``None`` without
    manifests. Unlike the sweep line it covers every part of a sweep run in parts."""
    ms = [m for m in (read_json(p) for p in sorted((report_dir / "manifests").glob("*.json"))) if m]
    if not ms:
        return None
    starts = sorted(str(m["start"]) for m in ms if m.get("start"))
    ends = sorted(str(m["end"]) for m in ms if m.get("end"))
    wall = sum(float(m.get("wall_time") or 0.0) for m in ms)
    hosts = sorted({str(m["host"]) for m in ms if m.get("host")})
    span = f" from {starts[0]} to {ends[-1]}" if starts and ends else ""
    return (f"Runs used: {len(ms)} (manifests/), run{span}, {_fmt_s(wall)} of run time in all "
            f"(the sum of their wall times), on {', '.join(hosts) or 'an unrecorded host'}.")


def write_index(report_dir: Path, *, preset: str, code_version: str, sweep: SweepResult | None) -> Path:
    """``index.md``: per table and figure its status and files (from ``report.json``)."""
    rep = read_json(report_dir / "report.json") or {"specs": []}
    lines = [f"# Reproduction report: preset {preset}", ""]
    if preset == "smoke":
        lines += [f"> **{SMOKE_LABEL}**", ""]
    lines += [f"Code version {code_version}. Written by `cdhssrl reproduce --preset {preset}` "
              "(docs/experiments.md).", ""]
    if sweep is not None:
        lines += [f"Sweep: {sweep.total} runs; {len(sweep.skipped)} already done, {len(sweep.done)} done now, "
                  f"{len(sweep.failed)} failed, {len(sweep.busy)} busy, {len(sweep.left)} left for a later part.", ""]
    used = runs_summary(report_dir)
    if used is not None:
        lines += [used, ""]
    lines += ["| spec | title | status | files |", "|---|---|---|---|"]
    for s in rep["specs"]:
        files = [f"[{ext}]({s['spec']}.{ext})" for ext in ("md", "csv", "tex")]
        if s.get("figure"):
            files += [f"[{ext}]({s['spec']}.{ext})" for ext in ("png", "pdf")]
        lines.append(f"| {s['spec']} | {s['title']} | {_status_line(s['spec'], s)} | {' '.join(files)} |")
    return atomic_write_bytes(report_dir / "index.md", ("\n".join(lines) + "\n").encode("utf-8"))


def reproduce(preset: str, *, out: str | Path, code_version: str, report_dir: str | Path | None = None,
              specs: Sequence[str] | None = None, workers: int = 1, executor: str = "local",
              ray_address: str | None = None, cpus_per_run: float = 1.0, gpus_per_run: float = 0.0,
              retries: int = 1, threads: int = 1, stop_after: float | None = None, allow_mixed: bool = False,
              command: Sequence[str] | None = None, stream: TextIO | None = None) -> ReproduceResult:
    """Runs every run of the specs (default: all shipped) at ``preset`` under ``out`` and
    writes their report (see the module docstring).

    The report takes the runs of ``code_version`` only (a runs root shared with older code
    versions gives no mixed table); ``allow_mixed`` takes the latest finished run of any
    version instead, and the tables then name the versions.
    """
    from ..training.config import PRESETS

    if preset not in PRESETS:
        raise ValueError(f"preset: unknown preset {preset!r}; expected one of {', '.join(PRESETS)}")
    stream = sys.stderr if stream is None else stream
    loaded = all_specs(specs)
    root = Path(out)
    rdir = root / "report" if report_dir is None else Path(report_dir)
    sweep = run_experiments(loaded, out=root, workers=workers, preset=preset, code_version=code_version,
                            retries=retries, threads=threads, command=command, stream=stream, executor=executor,
                            ray_address=ray_address, cpus_per_run=cpus_per_run, gpus_per_run=gpus_per_run,
                            stop_after=stop_after)
    written = write_report(loaded, runs=root, out=rdir, preset=preset, allow_mixed=allow_mixed,
                           code_version=None if allow_mixed else code_version)
    written.append(write_index(rdir, preset=preset, code_version=code_version, sweep=sweep))
    rep = read_json(rdir / "report.json") or {"specs": []}
    status = {s["spec"]: s for s in rep["specs"]}
    return ReproduceResult(sweep=sweep, report_dir=rdir, written=written, status=status)


def hours_to_seconds(hours: float | None) -> float | None:
    """``--hours`` as seconds (None: no limit); a non-positive or non-finite value is an error."""
    if hours is None:
        return None
    if not (isinstance(hours, (int, float)) and math.isfinite(hours) and hours > 0):
        raise ValueError(f"--hours: expected a positive number of hours, got {hours!r}")
    return float(hours) * 3600.0
