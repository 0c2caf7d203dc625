"""``cdhssrl reproduce``: the CI smoke (every shipped spec at the smoke preset, every table
and figure written and labelled, a second invocation skipping every run), the dry-run
listing and its estimate, a sweep in parts (``--hours``), and the reliability items not
covered in test_experiments.py (a corrupt checkpoint, two sweeps on one runs root)."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from cdhssrl.cli import main
from cdhssrl.experiments import expand, list_specs, load_spec, run_dir, run_experiments
from cdhssrl.experiments.reproduce import RATES, estimate
from cdhssrl.experiments.store import eval_complete, read_manifest

LABEL = "smoke preset: values are not results"
#: The tables and figures of the paper (issue #12), written out here rather than taken from the code.
TABLES = [f"table{k}" for k in range(1, 8)]
FIGURES = [f"figure{k}" for k in range(5, 11)]
#: Table 1's baselines of issue #11 (the issue's names); those not registered yet are pending.
BASELINES = ["ippo", "ddqn", "hea_ppo", "imtcmo", "apf_dqn", "i_ddpg", "morl", "rlca", "apf_d3qnper", "clppo_gic",
             "barriernet", "ph_drl", "mp_dql"]


def _pdf_string(raw: bytes) -> str:
    """A PDF text string's bytes (after unescaping) as text: UTF-16BE after a BOM, else Latin-1."""
    if raw[:2] == b"\xfe\xff":
        return raw[2:].decode("utf-16-be")
    return raw.decode("latin-1")


def _pdf_subject(data: bytes) -> str:
    """The /Subject of a PDF's info dictionary (a hex or a literal string, PDF 1.7 7.3.4)."""
    m = re.search(rb"/Subject\s*<([0-9A-Fa-f\s]+)>", data)
    if m:
        return _pdf_string(bytes.fromhex(re.sub(rb"\s", b"", m.group(1)).decode()))
    i = data.find(b"/Subject")
    assert i >= 0, "no /Subject in the PDF"
    i = data.index(b"(", i) + 1
    out, depth = bytearray(), 1
    esc = {ord("n"): b"\n", ord("r"): b"\r", ord("t"): b"\t", ord("b"): b"\b", ord("f"): b"\f"}
    while True:
        c = data[i]
        if c == ord("\\"):
            n = data[i + 1]
            if n in esc:
                out += esc[n]
                i += 2
            elif ord("0") <= n <= ord("7"):
                j = i + 1
                while j < i + 4 and ord("0") <= data[j] <= ord("7"):
                    j += 1
                out.append(int(data[i + 1:j], 8) & 0xFF)
                i = j
            else:
                out.append(n)
                i += 2
            continue
        if c == ord("("):
            depth += 1
        elif c == ord(")"):
            depth -= 1
            if depth == 0:
                break
        out.append(c)
        i += 1
    return _pdf_string(bytes(out))


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """``cdhssrl reproduce --preset smoke`` into a temporary folder, twice."""
    tmp = tmp_path_factory.mktemp("smoke")
    out = tmp / "out"
    args = ["reproduce", "--preset", "smoke", "--out", str(out), "--workers", "2", "--code-version", "vSmoke"]
    t0 = time.monotonic()
    rc1 = main(args)
    first_s = time.monotonic() - t0
    manifests = {p: p.read_text() for p in (out / "runs").glob("*/run.json")}
    t0 = time.monotonic()
    r2 = subprocess.run([sys.executable, "-m", "cdhssrl.cli", *args], capture_output=True, text=True, timeout=600)
    second_s = time.monotonic() - t0
    return {"out": out, "rc1": rc1, "first_s": first_s, "manifests": manifests, "second": r2, "second_s": second_s}


def test_smoke_reproduce_writes_every_table_and_figure_labelled(smoke) -> None:
    out = smoke["out"]
    assert smoke["rc1"] == 0
    rep = out / "report"
    assert set(TABLES + FIGURES) <= set(list_specs())
    for name in TABLES + FIGURES:
        md = (rep / f"{name}.md").read_text()
        assert LABEL in md, name
        tex = (rep / f"{name}.tex").read_text()
        caption = next(ln for ln in tex.splitlines() if ln.startswith(r"\caption{"))
        assert LABEL in caption, name
        rows = list(csv.DictReader((rep / f"{name}.csv").read_text().splitlines()))
        assert rows and all(r["note"] == LABEL and r["preset"] == "smoke" for r in rows), name
        # every cell of a registered method has its seed: nothing missing, nothing failed
        assert {r["status"] for r in rows} <= {"ok", "pending"}, name
    for name in FIGURES:
        png, pdf = rep / f"{name}.png", rep / f"{name}.pdf"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and pdf.read_bytes()[:5] == b"%PDF-"
        from PIL import Image

        with Image.open(png) as im:
            assert LABEL in im.text["Description"], name
        assert LABEL in _pdf_subject(pdf.read_bytes()), name
    # pending baselines: 'pending' cells, the table complete without them
    t1 = list(csv.DictReader((rep / "table1.csv").read_text().splitlines()))
    from cdhssrl.agents import available_agents

    missing = {m for m in BASELINES if m not in available_agents()}
    pend = {r["method"] for r in t1 if r["status"] == "pending"}
    assert pend == missing
    assert all(r["SR_mean"] == "" for r in t1 if r["status"] == "pending")
    assert {r["method"] for r in t1 if r["status"] == "ok"} == {"cdhssrl", "reference"} | (set(BASELINES) - missing)
    index = (rep / "index.md").read_text()
    assert LABEL in index
    # the runs the tables use, from the manifests copied beside them
    copies = [json.loads(p.read_text()) for p in (rep / "manifests").glob("*.json")]
    used = next(ln for ln in index.splitlines() if ln.startswith("Runs used: "))
    first, last = min(m["start"] for m in copies), max(m["end"] for m in copies)
    wall = int(round(sum(m["wall_time"] for m in copies)))
    assert used.startswith(f"Runs used: {len(copies)} (manifests/), run from {first} to {last}, "), used
    assert f"{wall // 3600}:{wall % 3600 // 60:02d}:{wall % 60:02d} of run time" in used, used
    line = next(ln for ln in index.splitlines() if ln.startswith("| table1 |"))
    assert "failed" not in line
    if missing:
        assert "complete (pending methods" in line and all(m in line for m in missing), line
    else:
        assert "| complete" in line and "pending" not in line, line
    for name in TABLES + FIGURES:
        ln = next(ln for ln in index.splitlines() if ln.startswith(f"| {name} |"))
        assert "| complete" in ln and "incomplete" not in ln, ln
    summary = json.loads((rep / "report.json").read_text())
    assert {s["spec"] for s in summary["specs"]} == set(TABLES + FIGURES)
    assert all(s["complete"] for s in summary["specs"])
    print(f"smoke reproduce: {len(smoke['manifests'])} runs in {smoke['first_s']:.0f} s; "
          f"second invocation {smoke['second_s']:.0f} s")


def test_smoke_reproduce_second_invocation_skips_finished_runs(smoke) -> None:
    out, r2 = smoke["out"], smoke["second"]
    assert r2.returncode == 0, r2.stdout + r2.stderr
    n = len(smoke["manifests"])
    assert n > 0
    assert f"{n} runs: {n} already done, 0 done now, 0 failed" in r2.stdout
    assert {p: p.read_text() for p in (out / "runs").glob("*/run.json")} == smoke["manifests"]
    # every run of every spec is in the runs root and complete
    for name in list_specs():
        for plan in expand(load_spec(name), preset="smoke", code_version="vSmoke"):
            folder = run_dir(out, plan)
            assert all(eval_complete(folder / "eval" / e.eval_id, e.eval_id) for e in plan.evals), folder


def test_dry_run_after_the_smoke_sweep_counts_every_run_done(smoke, capsys) -> None:
    out = smoke["out"]
    assert main(["reproduce", "--preset", "smoke", "--out", str(out), "--dry-run", "--code-version", "vSmoke"]) == 0
    text = capsys.readouterr().out
    n = len(smoke["manifests"])
    assert f"{n} runs (" in text and f"{n} done, 0 partial, 0 failed, 0 todo" in text
    assert "ETA with 1 worker(s): 0:00:00" in text
    # a new code version: every run is to do again
    assert main(["reproduce", "--preset", "smoke", "--out", str(out), "--dry-run", "--code-version", "vOther"]) == 0
    assert f"0 done, 0 partial, 0 failed, {n} todo" in capsys.readouterr().out


# ---------------------------------------------------------------------- the quick preset's size
def _quick_trainings_by_hand() -> int:
    """The quick preset's 300k-step trainings, counted from the issue's tables: Tables 2, 4,
    5, Figure 9: cdhssrl and a2_flat on crossdomain; Table 3: a1, a3, a4, a5 (cdhssrl and a2
    shared); all at 3 seeds. Tables 6-7 at one seed: cdhssrl per hyperparameter value, minus
    the value equal to the preset's default (lambda_sw 5-1, lambda_safe 5-1, risk_coef 5-1,
    termination_threshold 4-1). Table 1 (150k steps, one seed) is counted by the test."""
    return 3 * (2 + 4) + 1 * (4 + 4 + 4 + 3)


#: Methods that train for zero steps (evaluated only): the reference controller and IMTCMO
#: (evolution at evaluation time, docs/baselines.md).
UNTRAINED = {"reference", "imtcmo"}


def _registered_baselines() -> list[str]:
    from cdhssrl.agents import available_agents

    return [m for m in BASELINES if m in available_agents()]


def test_quick_dry_run_lists_every_run_and_an_eta(tmp_path, capsys) -> None:
    q = yaml.safe_load(Path(__file__).resolve().parents[2].joinpath(
        "python/cdhssrl/configs/presets/quick.yaml").read_text())
    assert q["agent"]["lambda_sw"] == 0.05 and q["agent"]["risk_coef"] == 1.0
    assert q["agent"]["termination_threshold"] == 0.5
    ests = estimate("quick", out=tmp_path, code_version="vQ")
    trained = [e for e in ests if e.trained]
    # Table 1 at quick: every learned method (cdhssrl and the registered baselines that train)
    # on its four benchmarks, one seed, 150k steps; every other table 300k steps
    base = _registered_baselines()
    t1 = [e for e in trained if e.train_steps == 150_000]
    assert sorted((e.plan.config["method"], e.plan.config["benchmark"], e.plan.seed) for e in t1) == \
        sorted((m, b, 0) for m in ["cdhssrl", *sorted(set(base) - UNTRAINED)]
               for b in ("crossdomain", "water", "dynamic_water", "land"))
    rest = [e for e in trained if e.train_steps != 150_000]
    assert len(rest) == _quick_trainings_by_hand()
    assert all(e.state == "todo" and e.train_steps == 300_000 for e in rest)
    # untrained: the reference controller (and untrained baselines) on Table 1's four
    # benchmarks at seed 0, and the reference on crossdomain at 3 seeds for Tables 2, 4, 5
    untrained = ["reference", *sorted(set(base) & UNTRAINED)]
    got = [(e.plan.config["method"], e.plan.config["benchmark"], e.plan.seed) for e in ests if not e.trained]
    assert sorted(got) == sorted([(m, b, 0) for m in untrained
                                  for b in ("crossdomain", "water", "dynamic_water", "land")]
                                 + [("reference", "crossdomain", s) for s in (0, 1, 2)])
    # the estimate of a training: overhead + its steps at the documented rate + its episodes
    r = RATES["quick"]
    for e0 in (t1[0], rest[0]):
        assert e0.seconds == pytest.approx(r["overhead_s"] + e0.train_steps / r["train_steps_per_s"]
                                           + e0.episodes * r["eval_s_trained"])
    assert main(["reproduce", "--preset", "quick", "--out", str(tmp_path), "--dry-run", "--workers", "2",
                 "--code-version", "vQ"]) == 0
    text = capsys.readouterr().out
    total = sum(e.seconds for e in ests)
    assert f"{len(ests)} runs ({len(trained)} trainings, {len(ests) - len(trained)} untrained), 0 done" in text
    assert f"({total / 2 / 3600:.1f} h)" in text
    assert text.count("todo ") == len(ests)


def test_estimate_uses_the_rates_of_finished_runs_here(tmp_path) -> None:
    """A finished run's manifest (training s/step, evaluation s/episode) drives the estimate
    of the unfinished runs of the same method, benchmark and preset."""
    ests = estimate("quick", out=tmp_path, code_version="vQ", specs=["table6"])
    done, todo = ests[0], ests[1]
    steps, tw, ep = done.train_steps, 1200.0, done.episodes
    folder = done.folder
    (folder / "eval").mkdir(parents=True)
    for e in done.plan.evals:  # an intact evaluation: written as the worker writes it
        d = folder / "eval" / e.eval_id
        d.mkdir()
        (d / "metrics.json").write_text(json.dumps({"metrics": {"SR": 1.0}}))
        (d / "episodes.npz").write_bytes(b"x")
        from cdhssrl.experiments.store import mark_eval_done

        mark_eval_done(d, e.to_dict())
    m = {"format": "cdhssrl-experiment-run", "run_id": done.plan.run_id, "key": done.plan.key, "status": "done",
         "config": done.plan.config, "wall_time": tw + RATES["quick"]["overhead_s"] + ep * 3.0,
         "code_version": "vQ",
         "train": {"trained": True, "steps": steps, "train_wall_time": tw, "resumed_from": None},
         "evaluations": {e.eval_id: e.to_dict() for e in done.plan.evals}}
    (folder / "run.json").write_text(json.dumps(m))
    again = {e.plan.run_id: e for e in estimate("quick", out=tmp_path, code_version="vQ", specs=["table6"])}
    assert again[done.plan.run_id].state == "done" and again[done.plan.run_id].seconds == 0.0
    t = again[todo.plan.run_id]
    assert t.source == "measured here"
    assert t.seconds == pytest.approx(RATES["quick"]["overhead_s"] + todo.train_steps * tw / steps
                                      + todo.episodes * 3.0)


# ---------------------------------------------------------------------- a sweep in parts
def _tiny(tmp_path: Path, name: str = "tiny", **over) -> Path:
    d = {"name": name, "kind": "table", "title": name, "methods": ["reference"], "benchmarks": ["land"],
         "seeds": [0, 1], "preset": "smoke", "test_episodes": 1, "dynamics": "planar", "metrics": ["SR", "CR"],
         "train": {"env": {"max_steps": 200}}}
    d.update(over)
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


def test_hours_stops_starting_runs_and_a_rerun_goes_on(tmp_path, capsys) -> None:
    spec = _tiny(tmp_path)
    res = run_experiments([spec], out=tmp_path / "r", code_version="vA", stop_after=0.0, command=["t"])
    assert len(res.left) == 2 and not res.done and not res.ok
    assert not (tmp_path / "r" / "runs").exists()
    res = run_experiments([spec], out=tmp_path / "r", code_version="vA", workers=1, stop_after=1e-9,
                          command=["t"])
    assert not res.done and len(res.left) == 2
    res = run_experiments([spec], out=tmp_path / "r", code_version="vA", command=["t"])
    assert len(res.done) == 2 and res.ok
    with pytest.raises(ValueError, match="stop_after"):
        run_experiments([spec], out=tmp_path / "r", code_version="vA", stop_after=-1.0)
    assert main(["reproduce", "--preset", "smoke", "--specs", str(spec), "--hours", "0", "--out",
                 str(tmp_path / "x")]) == 2
    assert "--hours" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["reproduce", "--preset", "huge"])


def test_reproduce_in_parts_exit_status_3_then_0(tmp_path, capsys) -> None:
    spec = _tiny(tmp_path)
    args = ["reproduce", "--preset", "smoke", "--specs", str(spec), "--out", str(tmp_path / "o"),
            "--code-version", "vA"]
    assert main([*args, "--hours", "1e-12"]) == 3
    out = capsys.readouterr().out
    assert "2 left for a later part" in out and "tiny: incomplete" in out
    index = (tmp_path / "o" / "report" / "index.md").read_text()
    assert "| tiny |" in index and "incomplete" in index and "2 left for a later part" in index
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "2 done now" in out and "tiny: complete" in out


# ---------------------------------------------------------------------- reliability
def _a2(tmp_path: Path) -> Path:
    return _tiny(tmp_path, name="a2", methods=["a2_flat"], seeds=[0],
                 train={"total_steps": 800, "checkpoint_every": 200, "eval_every": 400, "eval_episodes": 1,
                        "env": {"max_steps": 200}})


def test_a_corrupt_checkpoint_is_set_aside_and_training_restarts(tmp_path) -> None:
    spec = _a2(tmp_path)
    plan = expand(load_spec(spec), code_version="vA")[0]
    folder = run_dir(tmp_path / "r", plan)
    assert run_experiments([spec], out=tmp_path / "r", code_version="vA", command=["t"]).ok
    # a run killed while its last.pt was being replaced by a non-atomic copy: truncated,
    # results.json gone (training not finished) and the evaluation not done
    last = folder / "train" / "last.pt"
    last.write_bytes(last.read_bytes()[:1000])
    (folder / "train" / "results.json").unlink()
    for e in plan.evals:
        (folder / "eval" / e.eval_id / "done.json").unlink()
    res = run_experiments([spec], out=tmp_path / "r", code_version="vA", command=["t"])
    assert res.done == [plan.run_id]
    m = read_manifest(folder)
    notes = m["attempts"][-1].get("notes", [])
    assert any("corrupt checkpoint" in n for n in notes), notes
    assert (folder / "train.corrupt" / "last.pt").stat().st_size == 1000
    results = json.loads((folder / "train" / "results.json").read_text())
    assert results["resumed_from"] is None and results["steps"] >= 800
    assert eval_complete(folder / "eval" / plan.evals[0].eval_id, plan.evals[0].eval_id)


def test_two_sweeps_on_one_runs_root_never_share_a_run(tmp_path) -> None:
    """Two ``experiment run`` processes on the same root at once: every run is done by
    exactly one worker (one attempt in its manifest), the other sweep skips it or finds it
    busy, and a third sweep finds everything done."""
    spec = _tiny(tmp_path, seeds=[0, 1, 2, 3])
    args = [sys.executable, "-m", "cdhssrl.cli", "experiment", "run", str(spec), "--out", str(tmp_path / "r"),
            "--code-version", "vA"]
    procs = [subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300)[0] for p in procs]
    plans = expand(load_spec(spec), code_version="vA")
    for plan in plans:
        m = read_manifest(run_dir(tmp_path / "r", plan))
        assert m["status"] == "done" and len(m["attempts"]) == 1, m["attempts"]
    done_counts = [int(re.search(r"(\d+) done now", o).group(1)) for o in outs]
    assert sum(done_counts) >= len(plans), outs
    third = run_experiments([spec], out=tmp_path / "r", code_version="vA", command=["t"])
    assert len(third.skipped) == len(plans) and not third.done
