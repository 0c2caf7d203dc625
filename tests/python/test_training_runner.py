"""train(): determinism, resume (also after SIGKILL), the reference method end to end."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import training_fakes  # noqa: F401 - registers "fake"

from cdhssrl.training import load_checkpoint, load_config, train

HERE = Path(__file__).resolve().parent


def _cfg(out, **kw):
    base = {"method": "fake", "benchmark": "land", "dynamics": "planar", "preset": "smoke", "device": "cpu",
            "total_steps": 120, "eval_every": 60, "eval_episodes": 1, "checkpoint_every": 40, "log_every": 20,
            "env": {"max_steps": 30}, "out_dir": str(out)}
    base.update(kw)
    return load_config(base)


def _steps(path):
    return [int(r["step"]) for r in csv.DictReader(io.StringIO(Path(path).read_text()))]


def test_same_seed_same_run_and_outputs(tmp_path) -> None:
    a = train(_cfg(tmp_path / "a"), progress=False)
    b = train(_cfg(tmp_path / "b"), progress=False)
    assert a.steps == b.steps == 120 and a.best_checkpoint is not None
    sa, sb = (load_checkpoint(r.last_checkpoint)["state"] for r in (a, b))
    assert torch.equal(sa["w"], sb["w"]) and sa["tracker"] == sb["tracker"]
    assert _steps(tmp_path / "a" / "progress.csv") == [20, 40, 60, 80, 100, 120]
    assert _steps(tmp_path / "a" / "eval.csv") == [60, 120]
    for name in ("manifest.json", "results.json", "config.json", "best.pt"):
        assert (tmp_path / "a" / name).is_file()
    assert list((tmp_path / "a" / "tb").glob("events.out.tfevents.*"))
    res = json.loads((tmp_path / "a" / "results.json").read_text())
    assert res["steps"] == 120 and res["method"] == "fake"
    c = train(_cfg(tmp_path / "c", seed=1), progress=False)
    assert not torch.equal(load_checkpoint(c.last_checkpoint)["state"]["w"], sa["w"])
    with pytest.raises(ValueError, match="already holds a run"):
        train(_cfg(tmp_path / "a"), progress=False)


def test_keep_checkpoints_keeps_each_validated_state(tmp_path) -> None:
    res = train(_cfg(tmp_path / "k"), progress=False, keep_checkpoints=True)
    kept = sorted((tmp_path / "k" / "checkpoints").glob("step_*.pt"))
    # one per validation (eval_every 60 of 120 steps), none for the checkpoints in between
    assert [p.name for p in kept] == ["step_000000060.pt", "step_000000120.pt"]
    first, last = (load_checkpoint(p) for p in kept)
    assert first["step"] == 60 and last["step"] == 120
    assert torch.equal(last["state"]["w"], load_checkpoint(res.last_checkpoint)["state"]["w"])
    assert not torch.equal(first["state"]["w"], last["state"]["w"])
    assert first["metrics"] and "val/SR" in first["metrics"]
    train(_cfg(tmp_path / "n"), progress=False)
    assert not (tmp_path / "n" / "checkpoints").exists()


def test_resume_continues_and_extends(tmp_path) -> None:
    full = train(_cfg(tmp_path / "full"), progress=False)
    part = train(_cfg(tmp_path / "part", total_steps=80), progress=False)
    assert part.steps == 80
    res = train(_cfg(tmp_path / "part"), resume=True, progress=False)
    assert res.resumed_from == 80 and res.steps == 120
    # w follows the torch stream only, which the checkpoint restores: bitwise equal.
    wf = load_checkpoint(full.last_checkpoint)["state"]["w"]
    assert torch.equal(load_checkpoint(res.last_checkpoint)["state"]["w"], wf)
    assert _steps(tmp_path / "part" / "progress.csv") == [20, 40, 60, 80, 100, 120]
    with pytest.raises(ValueError, match="config seed 0 \\(this run: 4\\)"):
        train(_cfg(tmp_path / "part", seed=4), resume=True, progress=False)


_SCRIPT = """
import sys, training_fakes
from cdhssrl.training import load_config, train
cfg = load_config({cfg!r})
train(cfg, resume={resume}, progress=False)
"""


def _run_script(tmp_path, cfg, resume):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), *sys.path])}
    code = _SCRIPT.format(cfg=cfg.to_dict(), resume=resume)
    return subprocess.Popen([sys.executable, "-c", code], env=env, cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_sigkill_loses_at_most_one_checkpoint_interval(tmp_path) -> None:
    out = tmp_path / "run"
    cfg = _cfg(out, total_steps=400, eval_every=1000, checkpoint_every=50, log_every=10,
               agent={"sleep": 0.004})
    proc = _run_script(tmp_path, cfg, resume=False)
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if (out / "last.pt").exists() and (out / "progress.csv").exists() \
                    and max(_steps(out / "progress.csv") or [0]) >= 130:
                break
            if proc.poll() is not None:
                pytest.fail(f"training ended early: {proc.communicate()[1].decode()[-2000:]}")
            time.sleep(0.02)
        else:
            pytest.fail("training made no progress")
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    logged = max(_steps(out / "progress.csv"))
    ckpt_step = load_checkpoint(out / "last.pt")["step"]
    assert logged - ckpt_step <= 50 and ckpt_step % 50 == 0
    res = train(load_config(cfg.to_dict()), resume=True, progress=False)
    assert res.resumed_from == ckpt_step and res.steps == 400
    steps = _steps(out / "progress.csv")
    assert steps == sorted(set(steps)) and steps == list(range(10, 401, 10))
    assert load_checkpoint(out / "last.pt")["step"] == 400


def test_reference_method_only_evaluates(tmp_path) -> None:
    cfg = load_config(None, method="reference", benchmark="land", dynamics="planar", preset="smoke",
                      eval_episodes=1, out_dir=str(tmp_path / "ref"))
    res = train(cfg, progress=False)
    assert res.steps == 0 and res.best_step == 0 and res.best_metrics["val/SR"] == 1.0
    assert _steps(tmp_path / "ref" / "eval.csv") == [0]
