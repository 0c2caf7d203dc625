"""The ``cdhssrl`` command line: plan on every world source, the demo, and bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from PIL import Image

from cdhssrl.cli import main
from cdhssrl.datasets import data_path


def _summary(out) -> dict:
    s = json.loads((out / "plan.json").read_text())
    with Image.open(out / "plan.png") as im:
        assert im.size[0] > 800 and im.size[1] > 500
    return s


def test_plan_on_a_generated_scene_writes_picture_and_summary(tmp_path, capsys) -> None:
    out = tmp_path / "scene"
    assert main(["plan", "--scene", "river", "--seed", "2", "--size", "80", "80", "--task", "water_to_land",
                 "--nav2", "--out", str(out)]) == 0
    s = _summary(out)
    assert s["found"] and s["planner"] == "dstar"
    assert s["domain_sequence"][0] == "water" and s["domain_sequence"][-1] == "land"
    assert s["transitions"] == len(s["domain_sequence"]) - 1
    # The path starts and ends at the task's start and goal and its length is at least the straight line.
    assert s["length_m"] >= math.dist(s["start"], s["goal"]) - 1e-6
    assert s["cost"] >= s["length_m"]  # every metre costs at least 1
    wps = s["waypoints"]
    assert [w["x"] for w in (wps[0], wps[-1])] == [s["start"][0], s["goal"][0]]
    assert (out / "costmap.pgm").exists() and (out / "costmap.yaml").exists()
    printed = capsys.readouterr().out
    assert "path found" in printed and "domain transitions" in printed


def test_plan_on_a_barn_world_and_with_astar_agree(tmp_path) -> None:
    world = str(data_path("barn", "worlds", "world_0.world"))
    assert main(["plan", "--barn", world, "--out", str(tmp_path / "d")]) == 0
    assert main(["plan", "--barn", world, "--planner", "astar", "--out", str(tmp_path / "a")]) == 0
    d, a = _summary(tmp_path / "d"), _summary(tmp_path / "a")
    assert d["found"] and a["found"]
    assert d["cost"] == pytest.approx(a["cost"], rel=1e-9)
    assert d["start"] == [-2.25, 3.0] and d["goal"] == [-2.25, 13.0]
    assert d["domain_sequence"] == ["land"]


def test_plan_on_a_heightmap_with_explicit_start_and_goal(tmp_path) -> None:
    # A ramp from -2 m (west) to +2 m (east) on 1 m pixels.
    png = tmp_path / "ramp.png"
    ramp = np.tile(np.linspace(0, 255, 60), (40, 1)).astype(np.uint8)
    Image.fromarray(ramp).save(png)
    out = tmp_path / "hm"
    assert main(["plan", "--heightmap", str(png), "--resolution", "1.0", "--z-min", "-2", "--z-max", "2",
                 "--start", "-25", "0", "--goal", "25", "0", "--planner", "ompl", "--time-limit", "0.3",
                 "--out", str(out)]) == 0
    s = _summary(out)
    assert s["found"] and s["planner"] == "ompl" and s["cost"] >= 50.0 - 1.0


def test_no_path_is_an_answer(tmp_path, capsys) -> None:
    # Start inside an obstacle block of a BARN world: found is false with a reason, exit code 0.
    world = str(data_path("barn", "worlds", "world_0.world"))
    out = tmp_path / "none"
    assert main(["plan", "--barn", world, "--start", "-4.4", "7.0", "--goal", "-2.25", "13", "--out", str(out)]) == 0
    s = json.loads((out / "plan.json").read_text())
    assert s["found"] is False and s["reason"] == "start_lethal" and s["cost"] is None
    assert "no path" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["plan", "--scene", "volcano"], "kind"),
        (["plan", "--heightmap", "/nonexistent/map.png", "--resolution", "1", "--z-min", "0", "--z-max", "1",
          "--start", "0", "0", "--goal", "1", "1"], "map.png"),
        (["plan", "--heightmap", "x.png"], "--resolution"),
        (["plan", "--scene", "coast", "--size", "60", "60", "--start", "1e6", "0", "--goal", "0", "0"], "start"),
        (["plan", "--barn", "/nonexistent/w.world"], "w.world"),
    ],
)
def test_bad_input_is_a_clear_error(argv, needle, capsys, tmp_path) -> None:
    assert main([*argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "error" in err and needle in err


def test_demo_plans_trains_evaluates_and_reports(tmp_path, capsys) -> None:
    from cdhssrl.training import load_config
    from cdhssrl.training.runner import train

    out = tmp_path / "demo"
    # a demo run of another version (here: another seed) in the demo's train folder is moved
    # aside, not resumed into and not an error
    old = load_config(None, method="cdhssrl", benchmark="crossdomain", task="mixed", preset="quick", seed=5,
                      total_steps=32, dynamics="planar", out_dir=str(out / "train"), eval_every=10_000,
                      checkpoint_every=16)
    train(old, progress=False)
    assert main(["demo", "--out", str(out), "--steps", "300", "--episodes", "1"]) == 0
    assert (out / "train.stale" / "last.pt").is_file()
    printed = capsys.readouterr().out
    for word in ("path length", "cost", "domain transitions", "planning time", "replan", "report.md"):
        assert word in printed
    report = (out / "report.md").read_text()
    d = json.loads((out / "demo.json").read_text())
    # the vector environment steps all its members at once: at least the steps asked for
    steps = d["train"]["steps"]
    assert 300 <= steps < 300 + 64 and len(d["eval"]) >= 2
    assert "| reference controller |" in report and f"CD-HSSRL (this run, {steps} steps)" in report
    for e in d["eval"]:
        assert set(("SR", "CR", "CTS")) <= set(e["metrics"])
    s = json.loads((out / "plan" / "plan.json").read_text())
    assert s["found"] and "land" in s["domain_sequence"][1:-1]
    assert s["replan"]["dstar_cost"] == pytest.approx(s["replan"]["astar_cost"], rel=1e-9)


# ---------------------------------------------------------------------- train / eval / render
def test_eval_reference_then_render(tmp_path, capsys) -> None:
    out = tmp_path / "eval"
    assert main(["eval", "--method", "reference", "--benchmark", "land", "--episodes", "1", "--dynamics", "planar",
                 "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["episodes"] == 1 and m["split"] == "test" and m["benchmark"] == "land"
    for key in ("SR", "CR", "SVR", "APL", "ANT", "EC", "SSI", "CTS"):
        assert key in m["metrics"]
    md = (out / "metrics.md").read_text()
    assert "| method | SR | CR | SVR | APL | ANT | EC | SSI | CTS |" in md
    assert (out / "episodes.npz").is_file()
    assert "SR" in capsys.readouterr().out
    r = tmp_path / "render"
    assert main(["render", "--episodes-file", str(out / "episodes.npz"), "--episodes", "0", "--out", str(r)]) == 0
    for name in ("trajectory_0.png", "modes_0.png"):
        with Image.open(r / name) as im:
            assert im.size[0] > 300
    assert main(["render", "--episodes-file", str(out / "episodes.npz"), "--episodes", "3", "--out", str(r)]) == 2
    assert "out of range" in capsys.readouterr().err


def test_eval_preset_gives_an_untrained_method_the_presets_environment(tmp_path, capsys) -> None:
    from cdhssrl.jobs.evaluate import load_method
    from cdhssrl.training import load_preset

    _, plain = load_method(method="reference")
    _, quick = load_method(method="reference", preset="quick")
    assert plain.env == {} and quick.env == load_preset("quick")["env"] and quick.env["plan_margin"] > 0
    out = tmp_path / "eval"
    assert main(["eval", "--method", "reference", "--preset", "quick", "--episodes", "1", "--dynamics", "planar",
                 "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["env"] == quick.env  # recorded with the metrics
    assert main(["eval", "--method", "reference", "--preset", "fast", "--out", str(out)]) == 2
    assert "preset" in capsys.readouterr().err
    with pytest.raises(ValueError, match="preset"):
        load_method("some.pt", preset="quick")


def test_train_reference_and_eval_its_checkpoint(tmp_path, capsys) -> None:
    run = tmp_path / "run"
    assert main(["train", "--benchmark", "land", "--method", "reference", "--preset", "smoke", "--dynamics",
                 "planar", "--eval-episodes", "1", "--device", "cpu", "--quiet", "--out", str(run)]) == 0
    assert (run / "last.pt").is_file() and (run / "best.pt").is_file()
    assert "trained reference" in capsys.readouterr().out
    out = tmp_path / "eval"
    assert main(["eval", "--checkpoint", str(run / "best.pt"), "--episodes", "1", "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["dynamics"] == "planar"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["train", "--method", "nope", "--benchmark", "land"], "method: unknown method 'nope'"),
        (["train", "--method", "reference", "--benchmark", "sea"], "benchmark: unknown benchmark 'sea'"),
        (["train", "--method", "reference", "--preset", "giant"], "preset: unknown preset 'giant'"),
        (["train", "--method", "reference", "--device", "tpu"], "device: unknown device 'tpu'"),
        (["train", "--method", "reference", "--benchmark", "land", "--task", "water_to_land"], "task:"),
        (["train", "--method", "reference", "--dynamics", "rigid"], "dynamics: unknown dynamics"),
        (["eval", "--method", "reference", "--benchmark", "land", "--episodes", "99"], "episodes"),
        (["eval", "--checkpoint", "/nonexistent/last.pt"], "last.pt"),
        (["render", "--episodes-file", "/nonexistent/e.npz"], "e.npz"),
    ],
)
def test_training_commands_reject_bad_input(argv, needle, capsys, tmp_path) -> None:
    assert main([*argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "error" in err and needle in err
    assert not (tmp_path / "x" / "last.pt").exists()
