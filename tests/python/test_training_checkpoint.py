"""CheckpointManager: atomic last/best, manifest, weights_only loading, corruption, mismatch."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import training_fakes  # noqa: F401 - registers "fake"

from cdhssrl.training import CheckpointManager, load_checkpoint, load_config

SIG = {"obs_dim": 70, "action": "box[2]"}


def _mgr(tmp_path, **kw):
    cfg = load_config(None, method="fake", benchmark="land", preset="smoke", **kw)
    return CheckpointManager(tmp_path / "run", method="fake", config=cfg, signature=SIG, command=["x"])


def test_save_keeps_last_and_best_and_a_manifest(tmp_path) -> None:
    m = _mgr(tmp_path)
    state = {"w": torch.arange(4.0), "a": np.ones((2, 2)), "n": np.int64(3), "nested": [{"s": "x"}, (1, 2.5)]}
    m.save(state, 100, {"val/SR": 0.5, "val/mean_return": 1.0})
    m.save(state, 150)  # between evaluations: last only
    m.save(state, 200, {"val/SR": 0.4, "val/mean_return": 9.0})  # worse SR: not best
    m.save(state, 300, {"val/SR": 0.5, "val/mean_return": 2.0})  # same SR, better return: best
    last = torch.load(m.last_path, weights_only=True)
    best = torch.load(m.best_path, weights_only=True)
    assert last["step"] == 300 and best["step"] == 300
    assert isinstance(last["state"]["a"], torch.Tensor) and last["state"]["n"] == 3
    man = json.loads(m.manifest_path.read_text())
    assert man["method"] == "fake" and man["step"] == 300 and man["seed"] == 0 and man["command"] == ["x"]
    assert man["best"]["step"] == 300 and [h["step"] for h in man["history"]] == [100, 200, 300]
    assert man["torch"] == torch.__version__ and man["numpy"] == np.__version__
    assert "git_commit" in man and "config_hash" in man and man["config"]["benchmark"] == "land"
    assert not list(m.run_dir.glob(".*tmp*"))  # no temporary files left behind
    # A new manager picks history and best up from last.pt.
    m2 = _mgr(tmp_path)
    m2.load()
    m2.save(state, 400, {"val/SR": 0.45, "val/mean_return": 99.0})
    assert torch.load(m2.best_path, weights_only=True)["step"] == 300


def test_unsaveable_state_is_refused(tmp_path) -> None:
    with pytest.raises(TypeError, match=r"state\['f'\]: function"):
        _mgr(tmp_path).save({"f": lambda: 0}, 1)


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty"])
def test_corrupt_files_are_named(tmp_path, damage) -> None:
    m = _mgr(tmp_path)
    m.save({"w": torch.randn(1000)}, 10)
    data = bytearray(m.last_path.read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "flip":  # inside the tensor payload: only the digest can tell
        i = data.find(b"data/0") + 2000
        data[i] ^= 0xFF
    elif damage == "garbage":
        data = bytearray(b"not a checkpoint at all")
    else:
        data = bytearray()
    m.last_path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"last\.pt.*corrupt"):
        m.load()
    with pytest.raises(FileNotFoundError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "nope.pt")


def test_mismatches_are_named(tmp_path) -> None:
    _mgr(tmp_path).save({"w": torch.zeros(2)}, 10)
    other_method = CheckpointManager(tmp_path / "run", method="reference", config=None, signature=SIG)
    with pytest.raises(ValueError, match="method 'fake' \\(this run: 'reference'\\)"):
        other_method.load()
    m = _mgr(tmp_path)
    m.signature = {"obs_dim": 72, "action": "box[2]"}
    with pytest.raises(ValueError, match="obs_dim 70 \\(this run: 72\\)"):
        m.load()
    with pytest.raises(ValueError, match="config seed 0 \\(this run: 5\\)"):
        _mgr(tmp_path, seed=5).load()
    _mgr(tmp_path, total_steps=10_000).load()  # a longer run of the same experiment resumes
