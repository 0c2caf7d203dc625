"""Reports: the tables (Markdown, CSV, LaTeX) and figures (PNG, PDF) of specs from finished runs.

For every cell of a spec (benchmark, task, condition, method) the report finds, for each
seed, a run of the same resolved configuration (any code version; the latest finished
when several) whose evaluation is complete and intact, and aggregates the seeds with
:func:`cdhssrl.metrics.aggregate` (mean and Student-t 95 % half-width; ``n`` shown).
A report whose runs come from more than one code version is refused unless
``allow_mixed`` (then every output names the versions and how many runs each gave).
Pending methods and runs not done appear as missing cells, never as numbers.
"""

from __future__ import annotations

import csv
import io
import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .._io import atomic_write_bytes, atomic_write_json
from .spec import Cell, ExperimentSpec, cells, load_spec
from .store import MANIFEST, commit_of, eval_metrics, read_manifest

__all__ = ["SMOKE_LABEL", "MixedVersions", "RunIndex", "build_report", "method_colours", "table_status",
           "write_report"]

#: The label every smoke-preset table and figure carries (caption, CSV column, figure title).
SMOKE_LABEL = "smoke preset: values are not results"


class MixedVersions(ValueError):
    """The runs of a report come from different code versions."""


class RunIndex:
    """The finished runs under a runs root, by configuration key."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.by_key: dict[str, list[tuple[Path, dict[str, Any]]]] = {}
        base = self.root / "runs"
        for folder in sorted(base.iterdir()) if base.is_dir() else []:
            m = read_manifest(folder)
            if m is None or not isinstance(m.get("key"), str):
                continue
            self.by_key.setdefault(m["key"], []).append((folder, m))
        for lst in self.by_key.values():
            lst.sort(key=lambda fm: str(fm[1].get("end") or ""), reverse=True)

    def lookup(self, key: str, eval_id: str, code_version: str | None = None) -> tuple[Path, dict[str, Any],
                                                                                         dict[str, Any]] | None:
        """``(folder, manifest, metrics)`` of the latest run with a complete evaluation."""
        for folder, m in self.by_key.get(key, []):
            if code_version is not None and m.get("code_version") != code_version:
                continue
            metrics = eval_metrics(folder / "eval" / eval_id)
            if metrics is not None:
                return folder, m, metrics
        return None


def _num(v: Any) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def _columns(spec: ExperimentSpec) -> list[str]:
    cols = list(spec.metrics)
    for ms in spec.benchmark_metrics.values():
        cols.extend(m for m in ms if m not in cols)
    return cols


def build_report(spec: ExperimentSpec, index: RunIndex, *, preset: str | None = None, allow_mixed: bool = False,
                 code_version: str | None = None) -> dict[str, Any]:
    """The aggregated rows of one spec (see the module docstring).

    Raises:
        MixedVersions: runs of several code versions, without ``allow_mixed``.
    """
    from ..metrics import aggregate

    spec = spec.resolved(preset)
    cols = _columns(spec)
    rows: list[dict[str, Any]] = []
    versions: Counter[str] = Counter()  # distinct run folders per code version
    seen_folders: set[Path] = set()
    where: dict[str, str] = {}
    runs_used: list[str] = []
    for cell in cells(spec):
        shown = set(spec.metrics) | set(spec.benchmark_metrics.get(cell.benchmark, ()))
        per_seed, seeds, hits = [], [], []
        for seed, key, eval_id in cell.entries:
            hit = index.lookup(key, eval_id, code_version)
            if hit is None:
                continue
            folder, m, metrics = hit
            hits.append((seed, folder / "eval" / eval_id))
            if folder not in seen_folders:
                seen_folders.add(folder)
                versions[m["code_version"]] += 1
            where.setdefault(m["code_version"], f"{cell.method} {cell.benchmark} {cell.condition} seed {seed}")
            runs_used.append(str(folder.relative_to(index.root)))
            per_seed.append({k: _num(metrics.get(k)) for k in cols})
            seeds.append(seed)
        agg = aggregate(per_seed) if per_seed else {}
        rows.append({"cell": cell, "seeds": seeds, "hits": hits, "expected": len(cell.entries) if not cell.pending else len(spec.seeds),
                     "values": {k: agg.get(k) for k in cols if k in shown}, "shown": shown,
                     "status": "pending" if cell.pending else ("missing" if not per_seed else
                                                               "partial" if len(per_seed) < len(cell.entries) else "ok")})
    if len(versions) > 1 and not allow_mixed:
        lines = "; ".join(f"{v} ({_runs(n)}, e.g. {where[v]})" for v, n in versions.most_common())
        raise MixedVersions(f"{spec.name}: the runs come from {len(versions)} code versions: {lines}; "
                            "rerun the sweep on one version, or pass --allow-mixed")
    return {"spec": spec, "columns": cols, "rows": rows, "versions": dict(versions), "runs": sorted(set(runs_used))}


# ---------------------------------------------------------------------- text
def _runs(n: int) -> str:
    return f"{n} run" + ("" if n == 1 else "s")


def _provenance(rep: dict[str, Any]) -> list[str]:
    spec: ExperimentSpec = rep["spec"]
    versions = rep["versions"]
    if not versions:
        ver = "no finished runs"
    elif len(versions) == 1:
        v = next(iter(versions))
        ver = f"commit {commit_of(v)}" + (f" (code version {v})" if v != commit_of(v) else "")
    else:
        ver = "MIXED code versions: " + ", ".join(f"{v} ({_runs(n)})" for v, n in sorted(versions.items()))
    eps = sorted({(r["cell"].benchmark, r["cell"].episodes) for r in rep["rows"]})
    ep_txt = ", ".join(f"{b} {n}" for b, n in dict(eps).items())
    out = [f"Produced by {ver}; preset {spec.preset}; test split, episodes per run: {ep_txt}; "
           f"seeds {', '.join(map(str, spec.seeds))} (mean ± Student-t 95 % half-width over seeds, n = seeds "
           f"with a finished run); dynamics {spec.dynamics}."]
    if spec.preset == "smoke":
        out.append(f"{SMOKE_LABEL} (a pipeline check with tiny budgets).")
    if spec.missing_methods:
        out.append("Pending (not implemented yet, cells read 'pending'): " + ", ".join(spec.missing_methods) + ".")
    return out


def table_status(rep: dict[str, Any]) -> dict[str, Any]:
    """Whether a report's table is complete: every cell of a registered method has all its
    seeds (``ok``); cells of pending methods do not count against it (they are listed)."""
    rows = rep["rows"]
    todo = [r for r in rows if r["status"] in ("missing", "partial")]
    pending = sorted({r["cell"].method for r in rows if r["status"] == "pending"})
    return {"complete": not todo, "cells": len(rows), "ok_cells": sum(r["status"] == "ok" for r in rows),
            "incomplete_cells": len(todo), "pending_methods": pending}


def _label_cols(rep: dict[str, Any]) -> list[str]:
    spec: ExperimentSpec = rep["spec"]
    rows = rep["rows"]
    labels = []
    if len({r["cell"].benchmark for r in rows}) > 1:
        labels.append("benchmark")
    task_axis = any(c.kind == "task" for c in spec.conditions)  # then the condition names the task
    if not task_axis and (len({r["cell"].task for r in rows}) > 1
                          or spec.tasks != ("mixed",) and "crossdomain" in spec.benchmarks):
        labels.append("task")
    if spec.conditions:
        labels.append("condition")
    labels.append("method")
    labels.append("n")
    return labels


def _label(r: dict[str, Any], col: str) -> str:
    c: Cell = r["cell"]
    if col == "n":
        return f"{len(r['seeds'])}/{r['expected']}"
    v = {"benchmark": c.benchmark, "task": c.task or "-", "condition": c.condition, "method": c.method}[col]
    return str(v)


def _cell_text(r: dict[str, Any], k: str, digits: int = 3) -> str:
    from ..metrics import format_cell

    if k not in r["shown"]:
        return ""
    if r["status"] == "pending":
        return "pending"
    v = r["values"].get(k)
    if v is None:
        return "missing"
    mean, ci, n = v
    txt = format_cell((mean, ci, n), digits)
    if math.isfinite(mean) and math.isfinite(ci) and n != len(r["seeds"]):
        txt += f" (n={n})"
    return txt


def markdown(rep: dict[str, Any]) -> str:
    spec: ExperimentSpec = rep["spec"]
    labels, cols = _label_cols(rep), rep["columns"]
    lines = [f"# {spec.title}", ""]
    if spec.preset == "smoke":
        lines += [f"> **{SMOKE_LABEL}**", ""]
    if spec.caption:
        lines += [spec.caption, ""]
    lines += [*_provenance(rep), ""]
    lines.append("| " + " | ".join(labels + cols) + " |")
    lines.append("|" + "---|" * (len(labels) + len(cols)))
    for r in rep["rows"]:
        vals = [_label(r, c).replace("|", "\\|") for c in labels] + [_cell_text(r, k) for k in cols]
        lines.append("| " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"


def csv_text(rep: dict[str, Any]) -> str:
    spec: ExperimentSpec = rep["spec"]
    versions = rep["versions"]
    ver = ";".join(sorted(versions)) if versions else ""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = rep["columns"]
    head = ["spec", "benchmark", "task", "condition", "method", "status", "n_seeds", "seeds"]
    for k in cols:
        head += [f"{k}_mean", f"{k}_ci95", f"{k}_n"]
    head += ["code_version", "preset", "episodes", "dynamics", "note"]
    note = SMOKE_LABEL if spec.preset == "smoke" else ""
    w.writerow(head)
    for r in rep["rows"]:
        c: Cell = r["cell"]
        row = [spec.name, c.benchmark, c.task or "", c.condition, c.method, r["status"], len(r["seeds"]),
               " ".join(map(str, r["seeds"]))]
        for k in cols:
            v = r["values"].get(k) if k in r["shown"] else None
            if v is None:
                row += ["", "", ""]
            else:
                row += ["" if not math.isfinite(v[0]) else repr(v[0]), "" if not math.isfinite(v[1]) else repr(v[1]),
                        v[2]]
        row += [ver, spec.preset, c.episodes, spec.dynamics, note]
        w.writerow(row)
    return buf.getvalue()


_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "#": r"\#", "_": r"\_", "$": r"\$",
        "{": r"\{", "}": r"\}", "±": r"$\pm$", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}


def _tex(s: str) -> str:
    return "".join(_TEX.get(ch, ch) for ch in s)


def latex(rep: dict[str, Any]) -> str:
    spec: ExperimentSpec = rep["spec"]
    labels, cols = _label_cols(rep), rep["columns"]
    cap = " ".join([spec.title + ".", spec.caption, *_provenance(rep)]).strip()
    lines = [r"% generated by cdhssrl experiment report; needs \usepackage{booktabs}", r"\begin{table}[t]",
             r"\centering", r"\caption{" + _tex(cap) + "}", r"\label{tab:" + _tex(spec.name) + "}",
             r"\begin{tabular}{" + "l" * len(labels) + "c" * len(cols) + "}", r"\toprule",
             " & ".join(_tex(c) for c in labels + cols) + r" \\", r"\midrule"]
    for r in rep["rows"]:
        lines.append(" & ".join([_tex(_label(r, c)) for c in labels] + [_tex(_cell_text(r, k)) for k in cols]) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------- figures
def _mean_ci(r: dict[str, Any], k: str) -> tuple[float, float]:
    v = r["values"].get(k)
    if v is None or r["status"] == "pending":
        return math.nan, 0.0
    return float(v[0]), float(v[1]) if math.isfinite(v[1]) else 0.0


def method_colours(methods: Sequence[str]) -> dict[str, tuple[float, float, float, float]]:
    """One colour per method, distinct for up to 20 methods: matplotlib's ``tab10`` for up to
    ten, ``tab20`` (its dark and light pairs) for more (Table 1 has fifteen); beyond twenty
    the colours come from ``hsv`` at evenly spaced hues. The order of ``methods`` fixes them."""
    from matplotlib import colormaps

    n = len(methods)
    if n > 20:
        return {m: colormaps["hsv"](i / n) for i, m in enumerate(methods)}
    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    return {m: cmap(i) for i, m in enumerate(methods)}


def _episode_figure(rep: dict[str, Any], kind: str, note: str) -> Any:
    """Figures 6 and 7: one test episode (``figure.episode``, default 0) of the first seed
    of every method under ``figure.condition`` (default: the first), drawn by
    :mod:`cdhssrl.plots.episodes` (trajectories coloured by mode on the map; mode timelines)."""
    from ..episodes import load_npz
    from ..plots.episodes import plot_mode_timeline, plot_trajectories

    spec: ExperimentSpec = rep["spec"]
    f = spec.figure or {}
    rows = rep["rows"]
    cond = f.get("condition") or (rows[0]["cell"].condition if rows else "nominal")
    k = int(f.get("episode", 0))
    logs, labels = [], []
    for r in rows:
        c = r["cell"]
        if c.condition != cond or c.benchmark != spec.benchmarks[0] or not r["hits"]:
            continue
        seed, folder = r["hits"][0]
        ep = load_npz(folder / "episodes.npz")
        if k >= len(ep):
            raise ValueError(f"{spec.name}: figure.episode {k}: the runs evaluated {len(ep)} episodes")
        logs.append(ep[k])
        labels.append(f"{c.method} (seed {seed})")
    title = f"{spec.title} - {cond}, test episode {k}\n{note}"
    if not logs:
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 2))
        ax.text(0.5, 0.5, "no finished runs", ha="center", va="center")
        ax.set_axis_off()
        fig.suptitle(title, fontsize=9)
        return fig
    if kind == "trajectories":
        from ..envs.episode_map import episode_map

        domain, extent, obstacles = episode_map(logs[0])
        return plot_trajectories(logs, domain=domain, extent=extent, obstacles=obstacles, labels=labels, title=title)
    return plot_mode_timeline(logs, labels=labels, title=title)


def figure(rep: dict[str, Any], out_base: Path) -> list[Path]:
    """Draws the spec's figure as ``<out_base>.png`` and ``.pdf``; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    spec: ExperimentSpec = rep["spec"]
    f = spec.figure or {}
    kind = f["type"]
    metrics = list(f.get("metrics") or rep["columns"])
    rows = rep["rows"]
    # pending methods (not implemented yet) are not drawn as bars or lines; the note names them
    methods = [m for m in spec.methods if m not in spec.missing_methods]
    colour = method_colours(methods)
    note = ("commit " + ", ".join(commit_of(v)[:10] for v in sorted(rep["versions"])) if rep["versions"]
            else "no finished runs") + f" · preset {spec.preset} · seeds: {len(spec.seeds)}"
    if spec.preset == "smoke":
        note += f" · {SMOKE_LABEL}"
    if spec.missing_methods:
        import textwrap

        note += "\n" + "\n".join(textwrap.wrap("pending (not implemented yet): " + ", ".join(spec.missing_methods),
                                               120))
    if kind in ("trajectories", "modes"):
        fig = _episode_figure(rep, kind, note)
    elif kind == "bars":
        benches = list(spec.benchmarks)
        first = rows[0]["cell"].condition if rows else "nominal"  # bars of the first (or only) condition
        fig, axes = plt.subplots(1, len(metrics), figsize=(3.2 * len(metrics) + 1, 3.4), squeeze=False)
        width = 0.8 / max(len(methods), 1)
        for ax, k in zip(axes[0], metrics):
            for j, meth in enumerate(methods):
                ys, es = [], []
                for b in benches:
                    r = next((r for r in rows if r["cell"].benchmark == b and r["cell"].method == meth
                              and r["cell"].condition == first), None)
                    y, e = _mean_ci(r, k) if r is not None and k in r["shown"] else (math.nan, 0.0)
                    ys.append(y)
                    es.append(e)
                x = np.arange(len(benches)) + (j - (len(methods) - 1) / 2) * width
                # a missing cell (nan) draws no bar
                ax.bar(x, ys, width, yerr=es, label=meth, capsize=2, color=colour[meth])
            ax.set_xticks(np.arange(len(benches)), benches, rotation=20, fontsize=8)
            ax.set_title(k)
        axes[0][-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    elif kind == "ablation":
        base = f["baseline"]
        others = [m for m in methods if m != base]
        fig, ax = plt.subplots(figsize=(max(6.0, 1.3 * len(metrics) + 2.5), 3.6))
        width = 0.8 / max(len(others), 1)
        bench = spec.benchmarks[0]
        ref = next((r for r in rows if r["cell"].method == base and r["cell"].benchmark == bench), None)
        for j, meth in enumerate(others):
            r = next((r for r in rows if r["cell"].method == meth and r["cell"].benchmark == bench), None)
            ys, es = [], []
            for k in metrics:
                y0, e0 = _mean_ci(ref, k) if ref else (math.nan, 0.0)
                y1, e1 = _mean_ci(r, k) if r else (math.nan, 0.0)
                ys.append(y1 - y0)
                es.append(math.hypot(e0, e1))
            x = np.arange(len(metrics)) + (j - (len(others) - 1) / 2) * width
            ax.bar(x, ys, width, yerr=es, label=meth, capsize=2, color=colour[meth])
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xticks(np.arange(len(metrics)), metrics)
        ax.set_ylabel(f"ablation − {base}")
        ax.legend(fontsize=7)
    else:  # lines
        axes_list = list(spec.conditions)
        fig, axes = plt.subplots(len(axes_list), len(metrics), figsize=(3.2 * len(metrics), 2.8 * len(axes_list)),
                                 squeeze=False)
        for i, cond in enumerate(axes_list):
            for jx, k in enumerate(metrics):
                ax = axes[i][jx]
                for meth in methods:
                    pts = [r for r in rows if r["cell"].axis == cond.name and r["cell"].method == meth]
                    xs = list(range(len(pts)))
                    ys = [_mean_ci(r, k)[0] for r in pts]
                    es = [_mean_ci(r, k)[1] for r in pts]
                    ax.errorbar(xs, ys, yerr=es, marker="o", capsize=2, label=meth, color=colour[meth])
                    ax.set_xticks(xs, [str(r["cell"].value) for r in pts], fontsize=8)
                ax.set_xlabel(cond.label)
                ax.set_title(k)
        axes[0][-1].legend(fontsize=7)
    if kind not in ("trajectories", "modes"):
        fig.suptitle(f"{spec.title}\n{note}", fontsize=9)
        fig.tight_layout()
    paths = []
    out_base.parent.mkdir(parents=True, exist_ok=True)
    # the caption (title, provenance, the smoke label) also goes into the files' metadata
    caption = " ".join([spec.title + ".", spec.caption, *_provenance(rep)]).strip()
    meta = {"png": {"Title": spec.title, "Description": caption, "Software": "cdhssrl experiment report"},
            "pdf": {"Title": spec.title, "Subject": caption, "Creator": "cdhssrl experiment report"}}
    for ext in ("png", "pdf"):
        p = out_base.with_suffix(f".{ext}")
        fig.savefig(p, dpi=120, metadata=meta[ext])
        paths.append(p)
    plt.close(fig)
    return paths


def write_report(specs: Sequence[str | ExperimentSpec], *, runs: str | Path, out: str | Path,
                 preset: str | None = None, allow_mixed: bool = False,
                 code_version: str | None = None) -> list[Path]:
    """Writes ``<out>/<spec>.md``, ``.csv``, ``.tex`` (and ``.png`` / ``.pdf`` for specs with a
    figure), ``<out>/report.json`` (provenance, runs used) and ``<out>/manifests/<run>.json``,
    a copy of the manifest of every run the tables use (command, config, seed, commit, times,
    host: what a report committed without its runs keeps of them; copies of runs no longer
    used are removed); returns the files written.

    Raises:
        MixedVersions: see :func:`build_report` (checked for every spec before writing).
    """
    index = RunIndex(runs)
    loaded = [s if isinstance(s, ExperimentSpec) else load_spec(s) for s in specs]
    reps = [build_report(s, index, preset=preset, allow_mixed=allow_mixed, code_version=code_version) for s in loaded]
    if not allow_mixed:
        allv = {v for r in reps for v in r["versions"]}
        if len(allv) > 1:
            raise MixedVersions(f"the specs' runs come from {len(allv)} code versions ({', '.join(sorted(allv))}); "
                                "rerun on one version, or pass --allow-mixed")
    out = Path(out)
    written: list[Path] = []
    summary = []
    for rep in reps:
        spec = rep["spec"]
        for ext, text in (("md", markdown(rep)), ("csv", csv_text(rep)), ("tex", latex(rep))):
            written.append(atomic_write_bytes(out / f"{spec.name}.{ext}", text.encode("utf-8")))
        if spec.figure is not None:
            written.extend(figure(rep, out / spec.name))
        st = table_status(rep)
        summary.append({"spec": spec.name, "title": spec.title, "kind": spec.kind, "figure": spec.figure is not None,
                        "preset": spec.preset, "seeds": list(spec.seeds), "versions": rep["versions"],
                        "pending": list(spec.missing_methods), "complete": st["complete"], "cells": st["cells"],
                        "ok_cells": st["ok_cells"], "missing_cells": st["incomplete_cells"],
                        "pending_cells": sum(r["status"] == "pending" for r in rep["rows"]), "runs": rep["runs"]})
    written.extend(_copy_manifests(index.root, sorted({r for rep in reps for r in rep["runs"]}), out / "manifests"))
    written.append(atomic_write_json(out / "report.json", {"allow_mixed": allow_mixed, "specs": summary}))
    return written


def _copy_manifests(root: Path, used: Sequence[str], dest: Path) -> list[Path]:
    """``dest/<run folder name>.json``: the manifest of each used run (``runs/<name>``
    relative to ``root``), byte for byte; other ``*.json`` in ``dest`` are removed."""
    written = []
    names = set()
    for rel in used:
        src = root / rel / MANIFEST
        names.add(f"{src.parent.name}.json")
        written.append(atomic_write_bytes(dest / f"{src.parent.name}.json", src.read_bytes()))
    if dest.is_dir():
        for old in dest.glob("*.json"):
            if old.name not in names:
                old.unlink()
    return written
