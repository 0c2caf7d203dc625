"""cdhssrl.rl.networks: squashed log-prob, masks, twin critic, init, conditioning."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from cdhssrl.rl import (CategoricalActor, SquashedGaussianActor, TwinQCritic, ValueCritic,
                        mlp, one_hot)

torch.set_num_threads(1)


def test_squashed_log_prob_is_the_tanh_change_of_variables():
    gen = torch.Generator().manual_seed(0)
    actor = SquashedGaussianActor(3, 2, hidden=(16,), generator=gen)
    obs = torch.randn(64, 3, generator=gen)
    a, logp = actor(obs, generator=gen)
    h = actor.trunk(obs)
    mu, log_std = actor.mu(h), actor.log_std(h).clamp(-20, 2)
    base = torch.distributions.Normal(mu, log_std.exp())
    u = torch.atanh(a.clamp(-1 + 1e-7, 1 - 1e-7)).double()
    # independent formula: log N(u) - log(1 - tanh(u)^2), in float64
    ref = (base.log_prob(u.float()).double() - torch.log1p(-torch.tanh(u) ** 2)).sum(-1)
    torch.testing.assert_close(logp.double(), ref, rtol=1e-3, atol=1e-3)
    assert torch.all(a.abs() < 1)


def test_squashed_density_integrates_to_one_and_mc_mean():
    actor = SquashedGaussianActor(1, 1, hidden=(8,), generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        actor.mu.bias.fill_(0.3)
        actor.mu.weight.zero_()
        actor.log_std.weight.zero_()
        actor.log_std.bias.fill_(math.log(0.7))
    obs = torch.zeros(1, 1)
    grid = torch.linspace(-1 + 1e-6, 1 - 1e-6, 200001).reshape(-1, 1)
    mu, ls = torch.full((1, 1), 0.3), torch.full((1, 1), math.log(0.7))
    dens = SquashedGaussianActor.log_prob_of(mu.double(), ls.double(), grid.double(),
                                             eps=1e-9).exp()
    integral = torch.trapezoid(dens, grid.double().squeeze(-1))
    assert float(integral) == pytest.approx(1.0, abs=2e-3)
    # Monte Carlo: the sampled mean matches E[tanh(u)] computed on the density grid
    gen = torch.Generator().manual_seed(2)
    with torch.no_grad():
        samples, _ = actor(obs.expand(200_000, 1), generator=gen)
        det, _ = actor(obs, deterministic=True)
    mean_grid = torch.trapezoid(dens * grid.double().squeeze(-1), grid.double().squeeze(-1))
    assert float(samples.mean()) == pytest.approx(float(mean_grid), abs=5e-3)
    assert float(det) == pytest.approx(math.tanh(0.3), abs=1e-6)


def test_categorical_mask_and_entropy():
    actor = CategoricalActor(4, 3, generator=torch.Generator().manual_seed(0))
    obs = torch.randn(500, 4)
    mask = torch.tensor([[True, False, True]]).expand(500, 3)
    a, logp = actor.sample(obs, mask=mask, generator=torch.Generator().manual_seed(1))
    assert not torch.any(a == 1)
    lp, ent = actor.log_prob_entropy(obs, a, mask=mask)
    torch.testing.assert_close(lp, logp)
    assert torch.all(torch.isfinite(ent)) and torch.all(ent <= math.log(2) + 1e-6)
    with pytest.raises(ValueError, match="mask"):
        actor(obs, mask=mask[:, :2])


def test_twin_q_heads_equal_independent_mlps():
    q = TwinQCritic(3, 2, hidden=(5, 4), generator=torch.Generator().manual_seed(0))
    obs, act = torch.randn(7, 3), torch.randn(7, 2)
    q1, q2 = q(obs, act)
    x = torch.cat([obs, act], -1)
    for i, out in enumerate((q1, q2)):
        h = x
        for k, (w, b) in enumerate(zip(q.weights, q.biases)):
            h = h @ w[i] + b[i, 0]
            if k < len(q.weights) - 1:
                h = torch.relu(h)
        torch.testing.assert_close(out, h.squeeze(-1))
    assert not torch.equal(q1, q2)  # independently initialised heads


def test_mlp_orthogonal_init_and_shapes():
    net = mlp(6, 2, (32, 16), nn.Tanh, output_gain=0.01, ortho_init=True,
              generator=torch.Generator().manual_seed(0))
    w0 = net[0].weight  # (32, 6): orthonormal columns * sqrt(2)
    torch.testing.assert_close(w0.T @ w0, 2.0 * torch.eye(6), atol=1e-5, rtol=0)
    assert torch.all(net[0].bias == 0)
    assert net(torch.randn(5, 6)).shape == (5, 2)
    assert float(net[-1].weight.detach().norm()) < 0.05
    with pytest.raises(ValueError, match="in_dim"):
        mlp(0, 2)


def test_conditioning_on_a_one_hot_option():
    v = ValueCritic(4, cond_dim=3, generator=torch.Generator().manual_seed(0))
    obs = torch.randn(6, 4)
    cond = one_hot(torch.tensor([0, 1, 2, 0, 1, 2]), 3)
    assert v(obs, cond).shape == (6,)
    with pytest.raises(ValueError, match="cond"):
        v(obs)
    q = TwinQCritic(4, 1, cond_dim=3, hidden=(8,))
    assert q.all_q(obs, torch.zeros(6, 1), cond).shape == (2, 6)


def test_init_uses_only_the_given_generator():
    a = SquashedGaussianActor(3, 1, generator=torch.Generator().manual_seed(5))
    torch.manual_seed(123)
    b = SquashedGaussianActor(3, 1, generator=torch.Generator().manual_seed(5))
    for p, q in zip(a.parameters(), b.parameters()):
        assert torch.equal(p, q)
    assert all(torch.isfinite(p).all() for p in a.parameters())


def test_twin_q_single_head_equals_the_batched_head():
    q = TwinQCritic(4, 2, hidden=(8, 8), n=3, generator=torch.Generator().manual_seed(0))
    obs, act = torch.randn(5, 4), torch.randn(5, 2)
    allq = q.all_q(obs, act)
    for i in range(3):
        torch.testing.assert_close(q.head_q(obs, act, index=i), allq[i])
    with pytest.raises(ValueError, match="index"):
        q.head_q(obs, act, index=3)
