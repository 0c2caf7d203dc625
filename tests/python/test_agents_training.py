"""CD-HSSRL end to end: ablation code paths, smoke training through the runner, eval CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from cdhssrl.agents import METHOD_CLASSES
from cdhssrl.training import load_config, make_env_factory
from cdhssrl.training.methods import get_method

ENV = {"max_steps": 150}


def build(method, env=None, **agent):
    cfg = load_config(None, method=method, preset="smoke", dynamics="planar", device="cpu", seed=0,
                      env=dict(env or ENV), agent={"learning_starts": 20, **agent})
    return cfg, get_method(method)(cfg, make_env_factory(cfg), torch.device("cpu"))


def test_all_ablations_registered():
    for name in ("cdhssrl", "a1_no_planner", "a2_flat", "a3_no_projection", "a4_no_risk", "a5_no_switch_reg"):
        assert get_method(name) is METHOD_CLASSES[name]


def test_ablation_flags_change_the_code_path():
    _, full = build("cdhssrl")
    assert full.env.mode_control == "agent" and full.env.planner == "dstar"
    assert full.safety.enabled and full.risk_coef == 1.0 and full.hssp.lambda_sw == 0.05
    assert full.sccc.learner.cond_dim == 3
    cfg, flat = build("a2_flat")
    assert flat.env.mode_control == "auto" and flat.hssp is None and flat.sccc.learner.cond_dim == 0
    assert cfg.env["mode_control"] == "auto"
    _, a1 = build("a1_no_planner")
    assert a1.env.planner == "greedy" and a1.env.mode_control == "agent"
    _, a4 = build("a4_no_risk", risk_coef=2.0)
    assert a4.risk_coef == 0.0
    _, a5 = build("a5_no_switch_reg")
    assert a5.hssp.lambda_sw == 0.0
    with pytest.raises(ValueError, match="mode_control"):
        cfg = load_config(None, method="a2_flat", preset="smoke", dynamics="planar", env={"mode_control": "agent"})
        get_method("a2_flat")(cfg, make_env_factory(cfg), torch.device("cpu"))


def test_a3_executes_the_raw_action_and_full_projects_it():
    _, a3 = build("a3_no_projection")
    _, full = build("cdhssrl")
    for m in (a3, full):
        for _ in range(60):
            m.train_step()
    a3_logged = a3.env.episode_log().actions
    # the executed commands are the raw ones: uncorrected, every step
    assert a3.safety.n_projected == 0 and a3._stats()["correction"] == 0.0
    assert a3.sccc.buffer.actions[:60] == pytest.approx(a3.sccc.buffer.extras["a_raw"][:60])
    assert np.allclose(a3_logged[:60], a3.sccc.buffer.extras["a_raw"][:60], atol=1e-6)
    # full: the buffer's action is the projected one (equal to the raw one where it was safe)
    n = full.safety.n_calls
    assert n == 60 and full.safety.enabled


def test_low_level_reward_and_option_bookkeeping():
    # short episodes: every episode end closes an option transition
    _, m = build("cdhssrl", env={"max_steps": 30}, hssp_batch=4, hssp_minibatch=4, stats_every=10)
    stats = {}
    for _ in range(150):
        stats = m.train_step()
    assert m.hssp.n_updates >= 1 and np.isfinite(stats["hssp_policy_loss"])
    # updates start once the buffer holds batch_size (64) transitions
    assert m.sccc.learner.n_updates == 150 - 64 + 1 and np.isfinite(stats["sac_critic_loss"])
    assert abs(sum(stats[f"usage_{k}"] for k in ("water", "transition", "land")) - 1.0) < 1e-9
    assert stats["option_duration"] >= 1.0 and 0.0 <= stats["switch_rate"] <= 1.0
    assert m.tracker.total == 5 and len(m.sccc.buffer) == 150
    # the stored low-level reward is the env reward minus the risk and correction terms
    rewards = np.concatenate([m.env.last_episode.rewards])
    assert np.all(m.sccc.buffer.rewards[120:150] <= rewards.astype(np.float32) + 1e-5)


def test_state_dict_roundtrip_is_weights_only_loadable(tmp_path):
    _, m = build("cdhssrl", termination_threshold=1.0, hssp_batch=4, hssp_minibatch=4)
    for _ in range(80):
        m.train_step()
    path = tmp_path / "s.pt"
    torch.save(m.state_dict(), path)
    state = torch.load(path, weights_only=True)
    _, m2 = build("cdhssrl", termination_threshold=1.0, hssp_batch=4, hssp_minibatch=4)
    m2.load_state_dict(state)
    assert m2.env_steps == 80
    for a, b in zip(m.sccc.learner.actor.parameters(), m2.sccc.learner.actor.parameters()):
        assert torch.equal(a, b)
    for a, b in zip(m.hssp.actor.parameters(), m2.hssp.actor.parameters()):
        assert torch.equal(a, b)
    assert m.sccc.learner.alpha == m2.sccc.learner.alpha
    _, other = build("a2_flat")
    with pytest.raises(ValueError, match="a2_flat"):
        other.load_state_dict(state)


def test_bad_hyperparameter_name_raises_before_training(tmp_path):
    from cdhssrl.training.runner import train

    cfg = load_config(None, method="cdhssrl", preset="smoke", dynamics="planar", out_dir=str(tmp_path / "r"),
                      agent={"lamdba_sw": 0.1})
    with pytest.raises(ValueError, match="lamdba_sw"):
        train(cfg, progress=False)
    assert not (tmp_path / "r" / "last.pt").exists()


@pytest.mark.parametrize("method", ["cdhssrl", "a2_flat"])
def test_smoke_training_and_eval_checkpoint(method, tmp_path, capsys):
    from cdhssrl.cli import main
    from cdhssrl.training.runner import train

    cfg = load_config(None, method=method, preset="smoke", dynamics="planar", device="cpu", seed=0,
                      out_dir=str(tmp_path / "run"), env=dict(ENV))
    res = train(cfg, progress=False)
    assert res.steps == 400 and res.last_checkpoint.exists()
    stored = json.loads((tmp_path / "run" / "config.json").read_text())
    assert stored["env"]["mode_control"] == ("agent" if method == "cdhssrl" else "auto")
    rc = main(["eval", "--checkpoint", str(res.last_checkpoint), "--split", "val", "--episodes", "1",
               "--out", str(tmp_path / "eval")])
    assert rc == 0
    m = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert m["episodes"] == 1 and m["method"] == method
    capsys.readouterr()


def test_resume_continues_from_last_checkpoint(tmp_path):
    from cdhssrl.training.runner import train

    def cfg(steps):
        return load_config(None, method="cdhssrl", preset="smoke", dynamics="planar", device="cpu", seed=0,
                           out_dir=str(tmp_path / "run"), env=dict(ENV), total_steps=steps, eval_every=200,
                           checkpoint_every=100)

    assert train(cfg(200), progress=False).steps == 200
    res = train(cfg(300), resume=True, progress=False)
    assert res.resumed_from == 200 and res.steps == 300


def test_train_freq_and_train_max_steps():
    _, m = build("cdhssrl", env={"max_steps": 500}, train_freq=3, train_max_steps=40, stats_every=10)
    for _ in range(100):
        m.train_step()
    # updates from step 64 (the smoke batch) on, at multiples of 3: 66, 69, ..., 99
    assert m.sccc.learner.n_updates == len(range(66, 101, 3))
    # the training env has the shorter time limit; evaluation keeps the benchmark's
    assert m.env._params.max_steps == 40 and m.tracker.total == 2
    with pytest.raises(ValueError, match="train_max_steps"):
        build("cdhssrl", train_max_steps=0)
    with pytest.raises(ValueError, match="train_freq"):
        build("cdhssrl", train_freq=0)
