"""The reference controller and evaluate(): reaching goals, determinism, mode control, errors.

Planar backend throughout (the fast model of the same robot); the episode ids are fixed
test episodes that the controller is known to solve.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import cdhssrl.envs  # noqa: F401  (registers the environments)
from cdhssrl.controllers import Controller, ReferenceController, ReferenceParams
from cdhssrl.envs import NavigationEnv
from cdhssrl.evaluation import episode_ids, evaluate
from cdhssrl.metrics import compute_metrics


def run(env, ctrl, episode, max_steps=None):
    obs, _ = env.reset(seed=0, options={"episode": episode})
    ctrl.reset(env)
    actions, infos = [], []
    for _ in range(max_steps or 10**9):
        a = ctrl.act(obs)
        actions.append(a)
        obs, _, term, trunc, info = env.step(a)
        infos.append(info)
        if term or trunc:
            break
    return actions, infos


@pytest.mark.parametrize("bench, episode", [("land", 9), ("water", 99), ("dynamic_water", 59),
                                            ("crossdomain", 99), ("crossdomain", 109)])
def test_reaches_the_goal(bench, episode):
    env = NavigationEnv(bench, dynamics="planar", split="test")
    _, infos = run(env, ReferenceController(), episode)
    log = infos[-1]["episode_log"]
    assert log.success and log.termination == "goal"
    assert not (log.collision.any() or log.grounding.any())
    if bench == "crossdomain":  # a water-land crossing: the auto rule switched, the transition succeeded
        m = compute_metrics([log])
        assert m["n_switches"] >= 1 and m["CTS_success"] >= 1 and m["CTS"] == 1.0


def test_multi_transition_episode():
    env = NavigationEnv("crossdomain", dynamics="planar", split="test")
    _, infos = run(env, ReferenceController(), 119)
    log = infos[-1]["episode_log"]
    assert log.task == "multi_transition" and log.success
    assert set(np.unique(log.modes)) == {0, 1, 2}


def test_deterministic():
    env = NavigationEnv("water", dynamics="planar", split="test")
    a1, _ = run(env, ReferenceController(), 99, max_steps=300)
    a2, _ = run(env, ReferenceController(), 99, max_steps=300)
    assert np.array_equal(np.array(a1), np.array(a2))
    env2 = NavigationEnv("land", dynamics="planar")
    b1, i1 = run(env2, ReferenceController(), 9)
    b2, i2 = run(env2, ReferenceController(), 9)
    assert np.array_equal(np.array(b1), np.array(b2))
    assert np.array_equal(i1[-1]["episode_log"].positions, i2[-1]["episode_log"].positions)


def test_actions_in_the_action_space():
    env = NavigationEnv("dynamic_water", dynamics="planar", split="test")
    actions, _ = run(env, ReferenceController(), 59, max_steps=400)
    for a in actions:
        assert env.action_space.contains(a)


@pytest.mark.parametrize("rule, env_rule", [("env", 1), ("domain", 0)])
def test_agent_mode_rule_drives_like_auto(rule, env_rule):
    """The controller's "env" rule requests what the environment's rule picks; its "domain"
    rule is the environment's mode_rule 0."""
    auto = NavigationEnv("crossdomain", dynamics="planar", split="test", mode_rule=env_rule)
    agent = NavigationEnv("crossdomain", dynamics="planar", split="test", mode_control="agent", mode_rule=env_rule)
    a1, i1 = run(auto, ReferenceController(), 99)
    a2, i2 = run(agent, ReferenceController(mode_rule=rule), 99)
    assert all(isinstance(a, dict) and agent.action_space.contains(a) for a in a2)
    assert np.array_equal(np.array(a1), np.array([a["command"] for a in a2]))
    l1, l2 = i1[-1]["episode_log"], i2[-1]["episode_log"]
    assert np.array_equal(l1.positions, l2.positions) and np.array_equal(l1.modes, l2.modes)
    assert l2.success


def test_agent_mode_depth_rule():
    env = NavigationEnv("crossdomain", dynamics="planar", split="test", mode_control="agent")
    actions, infos = run(env, ReferenceController(mode_rule="depth"), 99)
    log = infos[-1]["episode_log"]
    assert log.success
    modes = [a["mode"] for a in actions]
    assert set(modes) <= {0, 1, 2} and modes[0] == 0 and modes[-1] == 2
    # The depth rule engages the transition mode no later than the domain rule would.
    first_transition_request = modes.index(1)
    first_transition_domain = int(np.flatnonzero(log.domains == 1)[0])
    assert first_transition_request <= first_transition_domain


def test_works_through_gym_make_and_predict():
    env = gym.make("cdhssrl/LandNav-v0", dynamics="planar")
    ctrl = ReferenceController()
    obs, _ = env.reset(options={"episode": 29})
    ctrl.reset(env)
    action, state = ctrl.predict(obs)
    assert state is None and action.shape == (2,) and action.dtype == np.float32
    assert np.array_equal(action, ctrl(obs))


def test_replan_is_followed():
    env = NavigationEnv("water", dynamics="planar", split="test")
    ctrl = ReferenceController()
    obs, _ = env.reset(options={"episode": 99})
    ctrl.reset(env)
    first = env.plan_xy
    for _ in range(20):
        obs, *_ = env.step(ctrl.act(obs))
    # Block the plan 5 m ahead: the environment replans, the controller follows the new plan.
    g = env.spec_.costmap.geometry
    x, y, _ = env.robot_pose
    s = np.hypot(*(first - [x, y]).T)
    k = int(np.argmin(np.abs(s - 5.0)))
    ix, iy = int((first[k, 0] - g.x0) // g.resolution), int((first[k, 1] - g.y0) // g.resolution)
    cells = [(iy + dy) * g.nx + ix + dx for dy in range(-1, 2) for dx in range(-1, 2)]
    env.update_obstacles(np.array(cells))
    assert env.plan_xy is not first
    obs, *_ = env.step(ctrl.act(obs))
    assert ctrl._plan_src is env.plan_xy


def test_evaluate_logs_and_metrics():
    logs = evaluate(ReferenceController, "land", episodes=3, dynamics="planar")
    assert [g.episode for g in logs] == list(episode_ids("land", "test")[:3]) == [9, 19, 29]
    assert all(g.extra["split"] == "test" for g in logs)
    m = compute_metrics(logs)
    assert m["n_episodes"] == 3 and m["SR"] == pytest.approx(np.mean([g.success for g in logs]))
    assert m["n_success"] >= 2 and math.isfinite(m["BARN"]) and 0 < m["BARN"] <= 1
    assert m["SVR"] >= m["CR"]
    # A controller instance works too, and the same seed gives the same logs.
    again = evaluate(ReferenceController(), "land", episodes=3, dynamics="planar")
    assert [g.steps for g in again] == [g.steps for g in logs]
    # split="all": every id in order.
    logs_all = evaluate(ReferenceController, "land", split="all", episodes=2, dynamics="planar")
    assert [g.episode for g in logs_all] == [0, 1] and logs_all[0].extra["split"] == "train"


def test_evaluate_bad_input():
    with pytest.raises(ValueError, match="benchmark"):
        evaluate(ReferenceController, "nope")
    with pytest.raises(ValueError, match="split"):
        evaluate(ReferenceController, "land", split="dev")
    with pytest.raises(ValueError, match="episodes"):
        evaluate(ReferenceController, "land", episodes=0)
    with pytest.raises(ValueError, match="5 episodes"):
        evaluate(ReferenceController, "land", episodes=6)
    with pytest.raises(ValueError, match="seed"):
        evaluate(ReferenceController, "land", episodes=1, seed=-1)
    with pytest.raises(TypeError, match="controller_factory"):
        evaluate(42, "land", episodes=1)
    with pytest.raises(TypeError, match="expected a Controller"):
        evaluate(lambda: "not a controller", "land", episodes=1)
    with pytest.raises(TypeError, match="unknown option"):
        evaluate(ReferenceController, "land", episodes=1, no_such_option=1)
    with pytest.raises(ValueError, match="dynamics"):
        evaluate(ReferenceController, "land", episodes=1, dynamics="bullet")


def test_controller_bad_input():
    with pytest.raises(TypeError, match="unknown"):
        ReferenceController(lookahead=1.0)
    with pytest.raises(ValueError, match="lookahead_min"):
        ReferenceController(lookahead_min=-1.0)
    with pytest.raises(ValueError, match="cruise_land"):
        ReferenceController(cruise_land=1.5)
    with pytest.raises(ValueError, match="mode_rule"):
        ReferenceController(mode_rule="magic")
    with pytest.raises(ValueError, match="finite"):
        ReferenceController(lateral_accel=float("nan"))
    with pytest.raises(TypeError, match="params"):
        ReferenceController(params={"lookahead_min": 1.0})
    ctrl = ReferenceController()
    env = NavigationEnv("land", dynamics="planar")
    with pytest.raises(RuntimeError, match="reset"):
        ctrl.act(np.zeros(env.observation_space.shape, dtype=np.float32))
    with pytest.raises(RuntimeError, match="reset"):
        ctrl.reset(env)  # the environment itself was not reset
    with pytest.raises(TypeError, match="NavigationEnv"):
        ctrl.reset(gym.make("CartPole-v1"))
    obs, _ = env.reset(options={"episode": 9})
    ctrl.reset(env)
    with pytest.raises(ValueError, match="shape"):
        ctrl.act(obs[:-1])
    bad = obs.copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        ctrl.act(bad)


def test_params_are_documented_and_copied():
    p = ReferenceParams(lookahead_max=3.0)
    ctrl = ReferenceController(p, lookahead_min=0.5)
    assert ctrl.params.lookahead_max == 3.0 and ctrl.params.lookahead_min == 0.5
    assert p.lookahead_min == ReferenceParams().lookahead_min  # the caller's params are not modified
    assert isinstance(ctrl, Controller)
    import inspect

    src = inspect.getsource(ReferenceParams)
    for name in ReferenceParams.__dataclass_fields__:
        assert f"{name}:" in src and src.split(f"{name}:", 1)[1].split("\n", 2)[1].strip().startswith('"""'), name
