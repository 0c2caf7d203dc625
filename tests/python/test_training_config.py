"""TrainConfig, presets and load_config: merging and validation before anything trains."""

from __future__ import annotations

import pytest
import training_fakes  # noqa: F401 - registers "fake"
import yaml

from cdhssrl.agents import available_agents, get_agent
from cdhssrl.training import load_config, load_preset
from cdhssrl.training.config import PRESETS, TrainConfig, preset_path


def test_presets_ship_with_the_package_and_hold_the_paper_budget() -> None:
    for name in PRESETS:
        assert preset_path(name).is_file()
    assert load_preset("paper")["total_steps"] == 2_000_000
    assert load_preset("quick")["total_steps"] >= 100_000
    assert load_preset("smoke")["total_steps"] <= 1000
    assert isinstance(load_preset("quick")["agent"], dict)


def test_merge_order_preset_file_overrides(tmp_path) -> None:
    f = tmp_path / "c.yaml"
    f.write_text(yaml.safe_dump({"method": "cdhssrl", "benchmark": "land", "preset": "smoke", "seed": 3,
                                 "agent": {"lr": 0.1}, "env": {"max_steps": 50}}))
    cfg = load_config(f, seed=7, agent={"batch_size": 8}, total_steps=None)
    assert cfg.seed == 7 and cfg.total_steps == load_preset("smoke")["total_steps"]
    assert cfg.agent["lr"] == 0.1 and cfg.agent["batch_size"] == 8 and "gamma" in cfg.agent
    # a method whose typed config lacks the preset's keys gets none of them (fake: only "sleep")
    assert load_config(None, method="fake", preset="smoke", agent={"sleep": 0.5}).agent == {"sleep": 0.5}
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['lr'\] for FakeConfig"):
        load_config(None, method="fake", preset="smoke", agent={"lr": 0.1})
    assert cfg.env == {"max_steps": 50}
    # The preset's 20 val episodes are fitted to the 5 of BARN; a user's 6 is an error.
    assert load_config(None, method="fake", benchmark="land", preset="quick").eval_episodes == 5
    with pytest.raises(ValueError, match="eval_episodes.*5 episodes"):
        load_config(None, method="fake", benchmark="land", eval_episodes=6)
    d = cfg.to_dict()
    assert TrainConfig.from_dict(d) == cfg and cfg.config_hash() == TrainConfig.from_dict(d).config_hash()
    assert cfg.config_hash() != load_config(d, seed=8).config_hash()
    assert cfg.config_hash() == load_config(d, total_steps=5).config_hash()  # not part of the experiment


@pytest.mark.parametrize(("kwargs", "needle"), [
    ({"benchmark": "moon"}, "benchmark: unknown benchmark 'moon'"),
    ({"benchmark": "land", "task": "water_to_land"}, "task: the land benchmark takes no task"),
    ({"task": "swim"}, "task: unknown task 'swim'"),
    ({"method": "ppo9"}, "method: unknown method 'ppo9'; known methods: .*reference"),
    ({"preset": "huge"}, "preset: unknown preset 'huge'"),
    ({"device": "tpu"}, "device: unknown device 'tpu'"),
    ({"dynamics": "rigid"}, "dynamics: unknown dynamics 'rigid'"),
    ({"seed": "1"}, "seed: expected an integer, got str '1'"),
    ({"total_steps": 1.5}, "total_steps: expected an integer or null, got float 1.5"),
    ({"seed": True}, "seed: expected an integer, got bool"),
    ({"agent": [1]}, "agent: expected a mapping"),
    ({"eval_every": 0}, "eval_every: expected an integer >= 1"),
    ({"env": {"split": "val"}}, "env.split: set by the run itself"),
    ({"env": {"warp": 1}}, "env.warp: unknown NavigationEnv argument"),
    ({"colour": "red"}, "unknown key 'colour'; known keys: benchmark, task"),
])
def test_bad_values_name_the_key(kwargs, needle) -> None:
    base = {"method": "fake", **kwargs}
    with pytest.raises(ValueError, match=needle):
        load_config(base)


def test_method_is_required_and_unknown_file_keys_are_named(tmp_path) -> None:
    with pytest.raises(ValueError, match="method: required; known methods"):
        load_config(None)
    f = tmp_path / "bad.yaml"
    f.write_text("method: fake\nlearning_rate: 3\n")
    with pytest.raises(ValueError, match="unknown key 'learning_rate'"):
        load_config(f)
    with pytest.raises(ValueError, match="is not a file"):
        load_config(tmp_path / "missing.yaml")


def test_registry_lists_known_names() -> None:
    assert {"reference", "fake"} <= set(available_agents())
    with pytest.raises(ValueError, match="known methods: .*fake.*reference"):
        get_agent("nope")
