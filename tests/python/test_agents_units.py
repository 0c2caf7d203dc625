"""CD-HSSRL units: option termination, SMDP returns, the switching loss, configuration."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cdhssrl.agents import HSSP, OptionTransition, smdp_return, switching_loss, termination_reason
from cdhssrl.agents import CDHSSRLConfig
from cdhssrl.agents.options import LAND, TRANSITION, WATER, check_threshold
from cdhssrl.rl import CategoricalActor, make_generator

U = np.full(3, 1 / 3)


def run_rule(seq, option=0, threshold=0.5):
    """Applies the rule along (domain, waypoint, plan_id, probs) tuples; returns the reasons."""
    out = []
    d0, w0, p0 = seq[0][:3]
    for d, w, p, probs in seq[1:]:
        out.append(termination_reason(d0, d, w0, w, p == p0, probs, option, threshold))
        d0, w0, p0 = d, w, p
    return out


def test_entering_transition_terminates_once():
    seq = [(WATER, 0, 1, U), (WATER, 0, 1, U), (TRANSITION, 0, 1, U), (TRANSITION, 0, 1, U), (LAND, 0, 1, U),
           (TRANSITION, 0, 1, U)]
    assert run_rule(seq) == [None, "enter_transition", None, None, "enter_transition"]


def test_waypoint_advance_terminates_but_replan_reset_does_not():
    seq = [(LAND, 0, 1, U), (LAND, 1, 1, U), (LAND, 1, 1, U), (LAND, 0, 2, U), (LAND, 1, 2, U), (LAND, 3, 3, U)]
    assert run_rule(seq) == ["waypoint", None, None, "waypoint", None]


@pytest.mark.parametrize("threshold, fires", [(0.3, False), (0.5, False), (0.7, True), (0.9, True), (1.0, True)])
def test_threshold(threshold, fires):
    p = np.array([0.3, 0.1, 0.6])  # p[0] / max = 0.5
    r = termination_reason(WATER, WATER, 0, 0, True, p, 0, threshold)
    assert r == ("threshold" if fires else None)
    # the most probable option never terminates by the threshold
    assert termination_reason(WATER, WATER, 0, 0, True, p, 2, threshold) is None


def test_threshold_validation():
    for bad in (0.0, -0.1, 1.5, True, "0.5", math.nan):
        with pytest.raises(ValueError, match="termination_threshold"):
            check_threshold(bad)


def test_option_transition_smdp_return_and_discount():
    gamma = 0.9
    rs = [1.0, -2.0, 0.5, 3.0]
    tr = OptionTransition(np.zeros(4, np.float32), 1, -1.0, 0.0, None, gamma)
    for r in rs:
        tr.add(r)
    expected = 1.0 + 0.9 * -2.0 + 0.81 * 0.5 + 0.729 * 3.0
    assert tr.k == 4
    assert tr.ret == pytest.approx(expected)
    assert tr.disc == pytest.approx(0.9 ** 4)
    assert smdp_return(rs, gamma) == pytest.approx((expected, 0.9 ** 4))
    assert not tr.has_prev


def test_hssp_advantage_is_each_option_transitions_own_td_error(monkeypatch):
    """Option transitions of N environments interleave in HSSP's list: each bootstraps from
    its own s' with its own discount gamma^k, never through the next entry."""
    import cdhssrl.agents.hssp as hssp_mod

    torch.manual_seed(0)
    h = HSSP(4, hidden=(8,), batch=2, minibatch=2, epochs=1, gamma=0.9, gae_lambda=0.0,
             generator=make_generator(0), rng=np.random.default_rng(0))
    with torch.no_grad():  # V = 0 everywhere
        for p in h.critic.parameters():
            p.zero_()
    s0, s1, s2 = (np.full(4, v, np.float32) for v in (0.1, 0.2, 0.3))
    a = OptionTransition(s0, 0, math.log(1 / 3), 0.0, None, 0.9)
    for r in (1.0, 1.0):
        a.add(r)
    b = OptionTransition(s1, 2, math.log(1 / 3), 0.0, s0, 0.9)
    b.add(2.0)
    h.finish(a, s1, False, False)
    assert h.finish(b, s2, True, False)  # ready
    seen = {}
    real = hssp_mod.ppo_update

    def spy(actor, critic, opt, buf, **kw):
        seen["adv"] = buf.advantages.copy()
        return real(actor, critic, opt, buf, **kw)

    monkeypatch.setattr(hssp_mod, "ppo_update", spy)
    out = h.update()
    # A_a = 1 + 0.9 * 1 + 0.81 * V(s1) = 1.9 (not chained into b's reward); A_b = 2
    assert seen["adv"][:, 0] == pytest.approx([1.9, 2.0])
    assert np.isfinite(out["hssp_loss"]) and h.done_transitions == []


def test_switching_loss_zero_for_identical_positive_otherwise_and_descends():
    g = make_generator(0)
    pol = CategoricalActor(5, 3, (16,), generator=g)
    x = torch.randn(8, 5, generator=g)
    y = torch.randn(8, 5, generator=g) * 3
    ones = torch.ones(8, 1)
    assert float(switching_loss(pol, x, x, ones, 0.05).detach()) == 0.0
    assert float(switching_loss(pol, x, y, torch.zeros(8, 1), 0.05).detach()) == 0.0  # no previous decision
    # make the policy input-sensitive so that different states give different distributions
    with torch.no_grad():
        pol.net[-1].weight.mul_(300)
    l0 = switching_loss(pol, x, y, ones, 0.05)
    assert float(l0.detach()) > 0
    opt = torch.optim.SGD(pol.parameters(), lr=0.5)
    opt.zero_grad()
    l0.backward()
    opt.step()
    assert float(switching_loss(pol, x, y, ones, 0.05).detach()) < float(l0.detach())


def test_agent_config_rejects_unknown_names_and_bad_values():
    with pytest.raises(ValueError, match=r"lamda_sw.*risk_kof|risk_kof.*lamda_sw"):
        CDHSSRLConfig.from_mapping({"lamda_sw": 0.1, "risk_kof": 1.0})
    hp = CDHSSRLConfig.from_mapping({"num_envs": 4})
    assert hp.lambda_sw == 0.05 and hp.termination_threshold == 0.5 and hp.num_envs == 4
    with pytest.raises(ValueError, match="hssp_batch"):
        CDHSSRLConfig.from_mapping({"hssp_batch": 0})
    with pytest.raises(ValueError, match="termination_threshold"):
        CDHSSRLConfig.from_mapping({"termination_threshold": 0})
    with pytest.raises(ValueError, match="risk_coef"):
        CDHSSRLConfig.from_mapping({"risk_coef": -1.0})
    with pytest.raises(ValueError, match=r"hidden_sizes: expected"):
        CDHSSRLConfig.from_mapping({"hidden_sizes": [64, "x"]})
    assert CDHSSRLConfig.from_mapping({"hidden_sizes": [64, 32]}).hidden_sizes == (64, 32)


def test_option_tracker_reads_info_and_times_out():
    from cdhssrl.agents import OptionTracker

    t = OptionTracker(0.5, n=1)
    assert t.reset(0, {"domain": WATER, "waypoint_index": 0, "plan_version": 0}) == "start"
    assert t.step([WATER], [0], [0], U[None], np.array([0])) == [None]
    assert t.step([WATER], [1], [0], U[None], np.array([0])) == ["waypoint"]
    assert t.step([WATER], [0], [1], U[None], np.array([0])) == [None]  # a replan resets the index
    assert t.step([TRANSITION], [0], [1], U[None], np.array([0])) == ["enter_transition"]
    # timeout (extension, off by default): counts steps since the last termination
    t = OptionTracker(0.5, max_option_steps=3, n=2)
    for i in range(2):
        t.reset(i, {"domain": WATER})
    got = [t.step([WATER] * 2, [0, 0], [0, 0], None, np.array([0, 0])) for _ in range(7)]
    assert [g[0] for g in got] == [None, None, "timeout", None, None, "timeout", None]
    # deadlock (extension): no progress deadlock_steps steps in a row
    t = OptionTracker(0.5, n=1, deadlock_steps=3)
    t.reset(0, {"domain": LAND})
    stuck = [True, True, False, True, True, True, True]
    got = [t.step([LAND], [0], [0], None, np.array([2]), np.array([s]))[0] for s in stuck]
    assert got == [None, None, None, None, None, "deadlock", None]
    # after a deadlock the next option is held: the threshold and waypoint rules are
    # suspended for hold_steps steps, a new deadlock still ends it
    t = OptionTracker(0.5, n=1, deadlock_steps=2, hold_steps=3)
    t.reset(0, {"domain": LAND})
    prefer_water = np.array([[0.8, 0.1, 0.1]])  # option 2 is far below the threshold
    assert t.step([LAND], [0], [0], None, np.array([2]), np.array([True])) == [None]
    assert t.step([LAND], [0], [0], None, np.array([2]), np.array([True])) == ["deadlock"]
    got = [t.step([LAND], [w], [0], prefer_water, np.array([1]), np.array([False]))[0] for w in (1, 2, 3)]
    assert got == [None, None, None]  # held (a waypoint and the threshold would end it)
    assert t.step([LAND], [4], [0], prefer_water, np.array([1]), np.array([False])) == ["waypoint"]
    t.reset(0, {"domain": LAND})
    t.step([LAND], [0], [0], None, np.array([2]), np.array([True]))
    t.step([LAND], [0], [0], None, np.array([2]), np.array([True]))
    assert [t.step([LAND], [0], [0], None, np.array([1]), np.array([True]))[0] for _ in range(2)] == [None, "deadlock"]
    with pytest.raises(ValueError, match="hold_steps"):
        OptionTracker(0.5, hold_steps=-1)
    with pytest.raises(ValueError, match="max_option_steps"):
        OptionTracker(0.5, max_option_steps=0)
    with pytest.raises(ValueError, match="deadlock_steps"):
        OptionTracker(0.5, deadlock_steps=0)


def test_exclude_option_removes_the_stalled_option_and_renormalises():
    from cdhssrl.agents.options import exclude_option

    p = exclude_option(np.array([0.2, 0.3, 0.5]), 2)
    np.testing.assert_allclose(p, [0.4, 0.6, 0.0])
    # no mass left on the others: uniform over them
    np.testing.assert_allclose(exclude_option(np.array([0.0, 0.0, 1.0]), 2), [0.5, 0.5, 0.0])
    with pytest.raises(ValueError, match="option"):
        exclude_option(np.array([0.2, 0.3, 0.5]), 3)
