"""The experiment pipeline: specs and bad input, expansion and hashing, the local executor
(end to end with the reference method and a2_flat, resume, SIGKILL, locks, retries, corrupt
folders) and the report (cells, files, mixed code versions)."""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from cdhssrl.cli import main
from cdhssrl.experiments import (MixedVersions, cells, expand, list_specs, load_spec, plan_runs, run_dir,
                                 run_experiments, write_report)
from cdhssrl.experiments.store import RunLock, eval_complete, read_manifest

#: Student t quantile t_{0.975, 1} (tables: 12.706).
T975_DF1 = 12.7062047


def _spec(tmp_path: Path, name: str = "tiny", **over) -> Path:
    d = {"name": name, "kind": "table", "title": f"{name} title", "methods": ["reference"],
         "benchmarks": ["land"], "seeds": [0, 1], "preset": "smoke", "test_episodes": 1, "dynamics": "planar",
         "metrics": ["SR", "CR", "EC", "mean_return"], "train": {"env": {"max_steps": 200}}}
    d.update(over)
    for k in [k for k, v in d.items() if v is None]:
        del d[k]
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


# ---------------------------------------------------------------------- specs
def test_every_shipped_spec_validates_and_covers_the_paper() -> None:
    names = set(list_specs())
    assert {f"table{k}" for k in range(1, 8)} | {f"figure{k}" for k in range(5, 11)} <= names
    t1 = load_spec("table1")
    assert set(t1.benchmarks) == {"crossdomain", "water", "dynamic_water", "land"}
    assert set(t1.benchmark_metrics["crossdomain"]) == {"SSI", "CTS"}
    assert load_spec("table4").conditions[0].values == (0.0, 0.5, 1.0, 1.5)
    assert load_spec("table5").conditions[0].values == (0.0, 0.1, 0.2, 0.3)
    assert len(load_spec("figure9").conditions[0].values) >= 4
    for t in ("table4", "table5", "figure9"):
        assert "nominal" in load_spec(t).caption
    assert set(load_spec("table3").methods) == {"cdhssrl", "a1_no_planner", "a2_flat", "a3_no_projection",
                                                 "a4_no_risk", "a5_no_switch_reg"}
    # figures drawn from tables use exactly the tables' runs
    for fig, tab in (("figure5", "table1"), ("figure8", "table3")):
        for preset in ("smoke", "paper"):
            a = {p.run_id for p in expand(load_spec(fig), preset=preset, code_version="v")}
            b = {p.run_id for p in expand(load_spec(tab), preset=preset, code_version="v")}
            assert a == b and a
    f10 = {p.run_id for p in expand(load_spec("figure10"), preset="quick", code_version="v")}
    t67 = {p.run_id for t in ("table6", "table7") for p in expand(load_spec(t), preset="quick", code_version="v")}
    assert f10 == t67
    # one training per hyperparameter value (values equal to the preset's share a run)
    t6 = load_spec("table6")
    assert len(expand(t6, preset="paper", code_version="v")) == 5 * (5 + 5 - 1)


@pytest.mark.parametrize("over, needle", [
    ({"colour": "red"}, "unknown key 'colour'"),
    ({"methods": ["reference", "nosuch"]}, "unknown method 'nosuch'"),
    ({"benchmarks": ["mars"]}, "unknown benchmark 'mars'"),
    ({"conditions": [{"name": "wind", "kind": "env", "values": [1.0]}]}, "unknown condition 'wind'"),
    ({"conditions": [{"name": "lambda_sw", "kind": "agent", "values": [0.1]}]},
     "not a hyperparameter of method 'reference'"),
    ({"conditions": [{"name": "noise_std", "kind": "weather", "values": [0.1]}]}, "unknown condition kind 'weather'"),
    ({"conditions": [{"name": "noise_std", "values": [0.1], "step": 2}]}, "unknown key 'step'"),
    ({"metrics": ["SR", "XYZ"]}, "unknown metric 'XYZ'"),
    ({"pending": ["ghost"]}, "'ghost' is not in methods"),
    ({"seeds": []}, "seeds"),
    ({"preset": "huge"}, "unknown preset 'huge'"),
    ({"train": {"totl_steps": 5}}, "unknown key 'totl_steps'"),
    ({"train": {"method": "a2_flat"}}, "set by the spec itself"),
    ({"train": {"env": {"max_stepz": 5}}}, "env.max_stepz"),
    ({"presets": {"smoke": {"seedz": [0]}}}, "unknown key 'seedz'"),
    ({"tasks": ["mixed"]}, "tasks belong to the crossdomain benchmark"),
    ({"figure": {"type": "pie"}}, "unknown figure type 'pie'"),
    ({"presets": {"smoke": {"condition_values": {"wind": [1.0]}}}}, "unknown condition 'wind'"),
    ({"conditions": [{"name": "noise_std", "kind": "env", "values": [0.0, 0.2]}],
      "presets": {"smoke": {"condition_values": {"noise_std": [0.1]}}}}, "0.1 is not one of the condition's values"),
])
def test_bad_specs_are_clear_errors_naming_the_item(tmp_path, over, needle) -> None:
    p = _spec(tmp_path, **over)
    with pytest.raises(ValueError, match=None) as exc:
        load_spec(p)
    assert needle in str(exc.value) and str(p) in str(exc.value)


def test_bad_spec_files_and_names(tmp_path, capsys) -> None:
    with pytest.raises(ValueError, match="neither a file nor a shipped spec"):
        load_spec("table99")
    p = _spec(tmp_path, name="tiny")
    p2 = tmp_path / "other.yaml"
    p2.write_text(p.read_text())
    with pytest.raises(ValueError, match="differs from the file's stem"):
        load_spec(p2)
    (tmp_path / "bad.yaml").write_text("name: [unclosed\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_spec(tmp_path / "bad.yaml")
    fig = tmp_path / "fig.yaml"
    fig.write_text(yaml.safe_dump({"name": "fig", "kind": "figure", "from": "tiny", "seeds": [3],
                                   "figure": {"type": "bars"}}))
    with pytest.raises(ValueError, match="takes its runs from 'tiny'"):
        load_spec(fig)
    # the command line reports it and exits 2
    assert main(["experiment", "run", str(_spec(tmp_path, name="cli", benchmarks=["mars"])), "--dry-run",
                 "--out", str(tmp_path / "runs")]) == 2
    assert "unknown benchmark 'mars'" in capsys.readouterr().err


def test_a_preset_may_take_a_subset_of_the_condition_values(tmp_path) -> None:
    spec = load_spec(_spec(tmp_path, conditions=[{"name": "noise_std", "kind": "env", "values": [0.0, 0.1, 0.2]}],
                           presets={"smoke": {"condition_values": {"noise_std": [0.0, 0.2]}}}))
    smoke = expand(spec, preset="smoke", code_version="v")
    quick = expand(spec, preset="quick", code_version="v")
    assert sorted(e.env["noise_std"] for e in smoke[0].evals) == [0.0, 0.2]
    assert sorted(e.env["noise_std"] for e in quick[0].evals) == [0.0, 0.1, 0.2]
    assert sorted(c.condition for c in cells(spec, preset="smoke")) == ["noise_std=0.0", "noise_std=0.2"]


def test_pending_methods_are_missing_cells_not_runs(tmp_path) -> None:
    spec = load_spec(_spec(tmp_path, methods=["reference", "future_baseline"], pending=["future_baseline"]))
    assert spec.missing_methods == ("future_baseline",)
    plans = expand(spec, code_version="v")
    assert {p.method for p in plans} == {"reference"}
    by_method = {c.method: c for c in cells(spec)}
    assert by_method["future_baseline"].pending and by_method["future_baseline"].entries == ()
    assert not by_method["reference"].pending and len(by_method["reference"].entries) == 2


# ---------------------------------------------------------------------- expansion and hashing
def test_run_folders_hash_the_resolved_config_and_the_code_version(tmp_path) -> None:
    spec = load_spec(_spec(tmp_path, methods=["reference", "a2_flat"],
                           conditions=[{"name": "noise_std", "kind": "env", "values": [0.0, 0.2]}]))
    a = expand(spec, code_version="vA")
    b = expand(spec, code_version="vB")
    assert len(a) == 4  # 2 methods x 2 seeds; the env condition is evaluated on the same training
    assert all(len(p.evals) == 2 for p in a)
    for pa, pb in zip(a, b):
        assert pa.key == pb.key and pa.run_id != pb.run_id and pa.config == pb.config
        blob = json.dumps({"config": pa.config, "code_version": "vA"}, sort_keys=True, separators=(",", ":"))
        assert pa.run_id == hashlib.sha256(blob.encode()).hexdigest()[:16]
        assert pa.run_id in run_dir(tmp_path, pa).name
        assert "out_dir" not in pa.config and pa.config["dynamics"] == "planar" and pa.config["preset"] == "smoke"
    assert len({p.run_id for p in a}) == 4
    # the number of test episodes changes the evaluations, not the training
    c = expand(load_spec(_spec(tmp_path, name="tiny2", methods=["reference", "a2_flat"], test_episodes=2,
                               conditions=[{"name": "noise_std", "kind": "env", "values": [0.0, 0.2]}])),
               code_version="vA")
    assert [p.run_id for p in c] == [p.run_id for p in a]
    assert {e.eval_id for p in c for e in p.evals}.isdisjoint({e.eval_id for p in a for e in p.evals})
    # a training key changes the run
    d = expand(load_spec(_spec(tmp_path, name="tiny3", methods=["a2_flat"], train={"total_steps": 800})),
               code_version="vA")
    assert {p.run_id for p in d}.isdisjoint({p.run_id for p in a})
    # agent conditions: one training per value; a value equal to the default is the nominal run
    e = expand(load_spec(_spec(tmp_path, name="tiny4", methods=["a2_flat"], seeds=[0],
                               conditions=[{"name": "lambda_sw", "kind": "agent", "values": [0.05, 0.5]}])),
               code_version="vA")
    nominal = next(p for p in a if p.method == "a2_flat" and p.seed == 0)
    assert len(e) == 2 and e[0].config["agent"]["lambda_sw"] == 0.05 and e[1].config["agent"]["lambda_sw"] == 0.5
    assert e[0].key == nominal.key


def test_runs_shared_by_specs_are_merged(tmp_path) -> None:
    p1 = _spec(tmp_path, name="s1")
    p2 = _spec(tmp_path, name="s2", conditions=[{"name": "noise_std", "kind": "env", "values": [0.1]}])
    plans = plan_runs([p1, p2], code_version="v")
    assert len(plans) == 2 and all(len(p.evals) == 2 and p.specs == ["s1", "s2"] for p in plans)


# ---------------------------------------------------------------------- executor and report
def _csv_rows(path: Path) -> list[dict]:
    return list(csv.DictReader(path.read_text().splitlines()))


def _metrics_files(root: Path, method: str, env: dict) -> list[dict]:
    """The metrics.json of every evaluation of ``method`` under ``env`` (read independently)."""
    out = []
    for m in sorted((root / "runs").glob(f"{method}-*/run.json")):
        for ev in sorted((m.parent / "eval").iterdir()):
            if json.loads((ev / "done.json").read_text())["plan"]["env"] == env:
                out.append(json.loads((ev / "metrics.json").read_text()))
    return out


@pytest.fixture(scope="module")
def reference_sweep(tmp_path_factory):
    """The reference method on land (planar, 1 test episode, seeds 0 and 1), code version vA."""
    tmp = tmp_path_factory.mktemp("ref")
    spec = _spec(tmp, name="ref", methods=["reference", "future_baseline"], pending=["future_baseline"],
                 kind="figure", figure={"type": "bars", "metrics": ["SR", "EC"]},
                 conditions=[{"name": "noise_std", "kind": "env", "values": [0.0, 0.3]}])
    root = tmp / "runs"
    res = run_experiments([spec], out=root, workers=2, code_version="vA", command=["test"])
    return tmp, spec, root, res


def test_end_to_end_reference_runs_and_manifests(reference_sweep) -> None:
    tmp, spec, root, res = reference_sweep
    assert res.ok and len(res.done) == 2 and not res.skipped
    plans = expand(load_spec(spec), code_version="vA")
    assert len(plans) == 2 and all(len(p.evals) == 2 for p in plans)
    for plan in plans:
        folder = run_dir(root, plan)
        m = read_manifest(folder)
        assert m["status"] == "done" and m["code_version"] == "vA" and m["seed"] == plan.seed
        assert m["config"] == plan.config and m["command"] == ["test"] and m["host"]
        assert m["start"] and m["end"] and m["wall_time"] > 0 and len(m["attempts"]) == 1
        for e in plan.evals:
            assert eval_complete(folder / "eval" / e.eval_id, e.eval_id)
            metrics = json.loads((folder / "eval" / e.eval_id / "metrics.json").read_text())
            assert metrics["episodes"] == 1 and metrics["split"] == "test" and metrics["seed"] == plan.seed


def test_report_cells_and_files(reference_sweep) -> None:
    tmp, spec, root, _ = reference_sweep
    out = tmp / "report"
    assert main(["experiment", "report", str(spec), "--runs", str(root), "--out", str(out)]) == 0
    for ext in ("md", "csv", "tex", "png", "pdf"):
        assert (out / f"ref.{ext}").stat().st_size > 100
    assert (out / "ref.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "ref.pdf").read_bytes()[:5] == b"%PDF-"
    per_seed = _metrics_files(root, "reference", {"noise_std": 0.3})
    assert len(per_seed) == 2 and {m["seed"] for m in per_seed} == {0, 1}
    ret = [m["metrics"]["mean_return"] for m in per_seed]
    mean = sum(ret) / 2
    half = T975_DF1 * abs(ret[0] - ret[1]) / math.sqrt(2) / math.sqrt(2)  # s = |a-b|/sqrt(2) for n=2
    rows = _csv_rows(out / "ref.csv")
    ref = next(r for r in rows if r["method"] == "reference" and r["condition"] == "noise_std=0.3")
    assert ref["status"] == "ok" and ref["n_seeds"] == "2" and ref["code_version"] == "vA"
    assert ref["preset"] == "smoke" and ref["episodes"] == "1"
    assert float(ref["mean_return_mean"]) == pytest.approx(mean, rel=1e-9)
    assert float(ref["mean_return_ci95"]) == pytest.approx(half, rel=1e-6, abs=1e-9)
    fut = next(r for r in rows if r["method"] == "future_baseline")
    assert fut["status"] == "pending" and fut["SR_mean"] == ""
    md = (out / "ref.md").read_text()
    assert "commit vA" in md and "preset smoke" in md and "seeds 0, 1" in md and "land 1" in md
    assert "smoke preset: values are not results" in md and "future_baseline" in md
    line = next(ln for ln in md.splitlines() if ln.startswith("| noise_std=0.3 | reference"))
    assert f"{mean:.3f} ± {half:.3f}" in line and "2/2" in line
    assert "| noise_std=0.3 | future_baseline | 0/2 | pending" in md
    tex = (out / "ref.tex").read_text()
    assert r"\begin{tabular}" in tex and "vA" in tex and r"$\pm$" in tex and r"future\_baseline" in tex
    # the manifests of the runs used, copied byte for byte beside the tables
    used = json.loads((out / "report.json").read_text())["specs"][0]["runs"]
    assert used and sorted(p.name for p in (out / "manifests").iterdir()) == sorted(
        f"{Path(r).name}.json" for r in used)
    for r in used:
        assert (out / "manifests" / f"{Path(r).name}.json").read_bytes() == (root / r / "run.json").read_bytes()
    stale = out / "manifests" / "gone-run.json"
    stale.write_text("{}")
    assert main(["experiment", "report", str(spec), "--runs", str(root), "--out", str(out)]) == 0
    assert not stale.exists() and len(list((out / "manifests").iterdir())) == len(used)


def test_episode_figures_from_a_tables_runs(reference_sweep) -> None:
    tmp, spec, root, _ = reference_sweep
    specs = []
    for name, kind in (("traj", "trajectories"), ("modes", "modes")):
        p = tmp / f"{name}.yaml"
        p.write_text(yaml.safe_dump({"name": name, "kind": "figure", "title": name, "from": "ref",
                                     "figure": {"type": kind, "condition": "noise_std=0.3", "episode": 0}}))
        specs.append(p)
    bad = tmp / "badfig.yaml"
    bad.write_text(yaml.safe_dump({"name": "badfig", "kind": "figure", "from": "ref",
                                   "figure": {"type": "modes", "condition": "noise_std=9"}}))
    with pytest.raises(ValueError, match="unknown condition 'noise_std=9'"):
        load_spec(bad)
    out = tmp / "episode_figs"
    write_report(specs, runs=root, out=out)
    for name in ("traj", "modes"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / f"{name}.pdf").read_bytes()[:5] == b"%PDF-"
    assert {"figure6", "figure7"} <= set(list_specs())


@pytest.mark.parametrize("path", sorted((Path(__file__).parents[2] / "benchmarks" / "specs").glob("*.yaml")),
                         ids=lambda p: p.stem)
def test_benchmark_specs_stay_valid(path) -> None:
    # the probes docs/benchmarks.md cites must still load and expand into their runs
    spec = load_spec(path)
    plans = expand(spec, code_version="vA")
    values = [v for c in spec.conditions for v in c.values]
    assert spec.name == path.stem and len(plans) == len(values) * len(spec.seeds)


@pytest.mark.parametrize("n", [1, 10, 15, 20, 27])
def test_every_method_gets_its_own_colour(n) -> None:
    # Table 1 draws 15 methods; matplotlib's default cycle repeats after ten
    from cdhssrl.experiments.report import method_colours

    names = [f"m{i}" for i in range(n)]
    cols = method_colours(names)
    assert list(cols) == names and len(set(cols.values())) == n
    assert method_colours(names[::-1])[names[-1]] == cols[names[0]]  # set by position


def test_rerun_skips_finished_runs(reference_sweep) -> None:
    tmp, spec, root, _ = reference_sweep
    before = {p: p.read_text() for p in (root / "runs").glob("*/run.json")}
    res = run_experiments([spec], out=root, workers=1, code_version="vA", command=["test"])
    assert sorted(res.skipped) == sorted(p.run_id for p in expand(load_spec(spec), code_version="vA"))
    assert not res.done and res.ok
    assert {p: p.read_text() for p in (root / "runs").glob("*/run.json")} == before


def test_mixed_code_versions_are_refused_unless_allowed(reference_sweep, tmp_path) -> None:
    _, spec, root, _ = reference_sweep
    mixed_root = tmp_path / "runs"
    subprocess.run(["cp", "-a", str(root), str(mixed_root)], check=True)
    one = _spec(tmp_path, name="ref", methods=["reference"], seeds=[1], kind="figure",
                figure={"type": "bars", "metrics": ["SR", "EC"]},
                conditions=[{"name": "noise_std", "kind": "env", "values": [0.0, 0.3]}])
    assert run_experiments([one], out=mixed_root, code_version="vB", command=["test"]).ok
    with pytest.raises(MixedVersions) as exc:
        write_report([spec], runs=mixed_root, out=tmp_path / "rep")
    assert "vA" in str(exc.value) and "vB" in str(exc.value) and "--allow-mixed" in str(exc.value)
    assert not (tmp_path / "rep").exists()
    assert main(["experiment", "report", str(spec), "--runs", str(mixed_root), "--out", str(tmp_path / "rep")]) == 2
    assert main(["experiment", "report", str(spec), "--runs", str(mixed_root), "--out", str(tmp_path / "rep"),
                 "--allow-mixed"]) == 0
    md = (tmp_path / "rep" / "ref.md").read_text()
    assert "MIXED code versions" in md and "vA (1 run)" in md and "vB (1 run)" in md
    # one version picked explicitly: no mixing
    write_report([spec], runs=mixed_root, out=tmp_path / "repA", code_version="vA")
    assert "commit vA" in (tmp_path / "repA" / "ref.md").read_text()


def test_corrupt_evaluation_is_never_aggregated_and_is_redone(reference_sweep, tmp_path) -> None:
    _, spec, root, _ = reference_sweep
    croot = tmp_path / "runs"
    subprocess.run(["cp", "-a", str(root), str(croot)], check=True)
    plan = next(p for p in expand(load_spec(spec), code_version="vA") if p.seed == 1)
    npz = run_dir(croot, plan) / "eval" / plan.evals[0].eval_id / "episodes.npz"
    npz.write_bytes(npz.read_bytes()[:100])  # truncated
    write_report([spec], runs=croot, out=tmp_path / "rep")
    label = plan.evals[0].label
    ref = next(r for r in _csv_rows(tmp_path / "rep" / "ref.csv")
               if r["method"] == "reference" and r["condition"] == label)
    assert ref["status"] == "partial" and ref["n_seeds"] == "1" and ref["seeds"] == "0"
    res = run_experiments([spec], out=croot, code_version="vA", command=["test"])
    assert res.done == [plan.run_id] and len(res.skipped) == 1
    assert eval_complete(npz.parent, plan.evals[0].eval_id)
    # a manifest that is not JSON: the run is redone, not trusted
    (run_dir(croot, plan) / "run.json").write_text("{not json")
    res = run_experiments([spec], out=croot, code_version="vA", command=["test"])
    assert res.done == [plan.run_id]


def test_a_locked_run_is_left_to_its_holder(tmp_path) -> None:
    spec = _spec(tmp_path, seeds=[0])
    plan = expand(load_spec(spec), code_version="vA")[0]
    folder = run_dir(tmp_path / "runs", plan)
    with RunLock(folder):
        res = run_experiments([spec], out=tmp_path / "runs", code_version="vA", command=["test"])
    assert res.busy == [plan.run_id] and not res.done and not res.ok
    assert sorted(p.name for p in folder.iterdir()) == [".lock"]  # nothing written beside the holder's lock
    # a worker started on it anyway (another executor's race) refuses too
    from cdhssrl.experiments.worker import EXIT_BUSY, run_job

    with RunLock(folder):
        assert run_job({"run_dir": str(folder), "plan": plan.to_dict(), "command": ["test"]}) == EXIT_BUSY
    assert sorted(p.name for p in folder.iterdir()) == [".lock"]


def test_a_failing_run_is_recorded_and_retried_once(tmp_path, capsys) -> None:
    spec = _spec(tmp_path, seeds=[0], conditions=[{"name": "obstacle_density", "kind": "env", "values": [0.9]}])
    rc = main(["experiment", "run", str(spec), "--out", str(tmp_path / "runs"), "--code-version", "vA"])
    assert rc == 1
    plan = expand(load_spec(spec), code_version="vA")[0]
    m = read_manifest(run_dir(tmp_path / "runs", plan))
    assert m["status"] == "failed" and len(m["attempts"]) == 2
    assert all(a["status"] == "failed" and "obstacle_density" in a["error"] for a in m["attempts"])
    assert "Traceback" in m["attempts"][0]["traceback"]
    assert "obstacle_density" in capsys.readouterr().err


# ---------------------------------------------------------------------- a2_flat, SIGKILL
def _a2_spec(tmp_path: Path) -> Path:
    return _spec(tmp_path, name="a2", methods=["a2_flat"], seeds=[0],
                 train={"total_steps": 2400, "checkpoint_every": 200, "eval_every": 1200, "eval_episodes": 1,
                        "env": {"max_steps": 200}})


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 240.0) -> None:
    t0 = time.monotonic()
    while not path.exists():
        assert proc.poll() is None, "the sweep ended before its first checkpoint"
        assert time.monotonic() - t0 < timeout, f"no {path} after {timeout} s"
        time.sleep(0.05)


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "cdhssrl.cli", *args]


def test_a_sigkilled_worker_is_retried_and_resumes_from_its_checkpoint(tmp_path) -> None:
    spec = _a2_spec(tmp_path)
    plan = expand(load_spec(spec), code_version="vA")[0]
    folder = run_dir(tmp_path / "runs", plan)
    proc = subprocess.Popen(_cli("experiment", "run", str(spec), "--out", str(tmp_path / "runs"),
                                 "--code-version", "vA"), stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        _wait_for(folder / "train" / "last.pt", proc)
        worker_pid = int((folder / ".lock").read_text().split()[1])
        assert worker_pid != proc.pid
        os.kill(worker_pid, signal.SIGKILL)
        out, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out.decode()
    assert b"killed by SIGKILL; retrying" in out
    m = read_manifest(folder)
    assert m["status"] == "done" and [a["status"] for a in m["attempts"]] == ["killed", "done"]
    assert any("training resumed from step" in n for n in m["attempts"][1].get("notes", []))
    results = json.loads((folder / "train" / "results.json").read_text())
    assert results["resumed_from"] >= 200 and results["steps"] >= 2400
    assert eval_complete(folder / "eval" / plan.evals[0].eval_id, plan.evals[0].eval_id)


def test_a_sigkilled_sweep_resumes_when_restarted(tmp_path) -> None:
    spec = _a2_spec(tmp_path)
    plan = expand(load_spec(spec), code_version="vA")[0]
    folder = run_dir(tmp_path / "runs", plan)
    args = _cli("experiment", "run", str(spec), "--out", str(tmp_path / "runs"), "--code-version", "vA")
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        _wait_for(folder / "train" / "last.pt", proc)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the executor and its worker at once
        proc.wait(timeout=60)
    for _ in range(100):  # the worker's death releases the lock
        if not _locked(folder):
            break
        time.sleep(0.1)
    m = read_manifest(folder)
    assert m is not None and m["status"] == "running"  # what the killed worker left
    assert subprocess.run(args, capture_output=True, timeout=300).returncode == 0
    m = read_manifest(folder)
    assert m["status"] == "done" and m["attempts"][-1]["status"] == "done"
    assert any("training resumed from step" in n for n in m["attempts"][-1].get("notes", []))
    assert json.loads((folder / "train" / "results.json").read_text())["resumed_from"] >= 200


def _locked(folder: Path) -> bool:
    from cdhssrl.experiments.store import is_locked

    return is_locked(folder)


def test_dry_run_lists_runs(tmp_path, capsys) -> None:
    spec = _spec(tmp_path)
    assert main(["experiment", "run", str(spec), "--dry-run", "--out", str(tmp_path / "r"),
                 "--code-version", "vA"]) == 0
    out = capsys.readouterr().out
    assert out.count("todo  ") == 2 and "2 runs, code version vA" in out
    assert not (tmp_path / "r").exists()
    np.testing.assert_equal(len(expand(load_spec(spec), code_version="vA")), 2)


# ---------------------------------------------------------------------- Ray
def test_ray_executor_without_ray_is_a_clear_error(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    spec = _spec(tmp_path, seeds=[0])
    with pytest.raises(ValueError, match="needs the ray package"):
        run_experiments([spec], out=tmp_path / "r", code_version="vA", executor="ray")
    assert main(["experiment", "run", str(spec), "--executor", "local", "--gpus-per-run", "1",
                 "--out", str(tmp_path / "r")]) == 2
    assert "--executor ray" in capsys.readouterr().err


def test_ray_executor_gives_the_local_executor_results(tmp_path) -> None:
    """Two smoke runs (reference, a2_flat) under both executors: the same folders, metrics
    and episodes. Needs the optional ray package (``pip install 'cdhssrl[ray]'``)."""
    pytest.importorskip("ray", reason="the Ray executor needs the optional ray package (cdhssrl[ray])")
    spec = _spec(tmp_path, name="two", methods=["reference", "a2_flat"], seeds=[0])
    outs = {}
    for ex in ("local", "ray"):
        root = tmp_path / ex
        r = subprocess.run(_cli("experiment", "run", str(spec), "--executor", ex, "--workers", "2", "--out",
                                str(root), "--code-version", "vA"), capture_output=True, timeout=600)
        assert r.returncode == 0, r.stdout.decode() + r.stderr.decode()
        outs[ex] = root
    plans = expand(load_spec(spec), code_version="vA")
    assert len(plans) == 2
    for plan in plans:
        a, b = run_dir(outs["local"], plan), run_dir(outs["ray"], plan)
        assert read_manifest(a)["status"] == read_manifest(b)["status"] == "done"
        for e in plan.evals:
            ma = json.loads((a / "eval" / e.eval_id / "metrics.json").read_text())
            mb = json.loads((b / "eval" / e.eval_id / "metrics.json").read_text())
            assert ma == mb
            assert (a / "eval" / e.eval_id / "episodes.npz").read_bytes() == \
                (b / "eval" / e.eval_id / "episodes.npz").read_bytes()
