"""Networks for the RL core: MLP builder, actors and critics.

Shapes use ``B`` for the batch, ``O`` for the observation size, ``C`` for the size of an
optional conditioning vector (e.g. a one-hot of the hierarchical agent's 3 options), ``A``
for the action size and ``K`` for the number of discrete actions.

Conditioning: every actor/critic takes ``cond_dim`` (default 0). With ``cond_dim > 0`` its
first layer has ``O + C`` inputs and ``forward`` needs ``cond`` of shape ``(B, C)``, which
is concatenated after the observation: ``cat([obs, cond], -1)``. ``one_hot`` builds the
vector from option indices.

Initialisation is explicit and draws only from the ``generator`` given (never from
PyTorch's global RNG), so the same generator seed gives bitwise the same weights.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F

__all__ = [
    "mlp",
    "one_hot",
    "resolve_device",
    "make_generator",
    "SquashedGaussianActor",
    "GaussianActor",
    "CategoricalActor",
    "ValueCritic",
    "TwinQCritic",
    "LOG_STD_MIN",
    "LOG_STD_MAX",
]

LOG_STD_MIN = -20.0
LOG_STD_MAX = 2.0
_LOG2 = math.log(2.0)


def resolve_device(device: str | torch.device) -> torch.device:
    """``"auto"`` -> CUDA when available, else CPU; anything else -> ``torch.device``."""
    if isinstance(device, str) and device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        return torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"device: not a torch device: {device!r}") from exc


def make_generator(seed: int | torch.Generator | None, device: str | torch.device = "cpu"
                   ) -> torch.Generator:
    """A ``torch.Generator`` on ``device`` from an int seed (``None``: a random seed), or the
    generator itself when one is given."""
    if isinstance(seed, torch.Generator):
        return seed
    gen = torch.Generator(device=resolve_device(device))
    if seed is None:
        gen.seed()
    else:
        if not isinstance(seed, (int,)) or isinstance(seed, bool):
            raise ValueError(f"seed: expected an int, a torch.Generator or None, got {seed!r}")
        gen.manual_seed(int(seed) % (2**63))
    return gen


def _check_dim(name: str, value: int, minimum: int = 1) -> int:
    if not isinstance(value, (int,)) or isinstance(value, bool) or value < minimum:
        raise ValueError(f"{name}: expected an int >= {minimum}, got {value!r}")
    return int(value)


def _linear(in_features: int, out_features: int) -> nn.Linear:
    """An ``nn.Linear`` built without touching the global RNG (``_init_linear`` inits it)."""
    return nn.utils.skip_init(nn.Linear, in_features, out_features)


def _init_linear(layer: nn.Linear, gain: float | None, generator: torch.Generator | None) -> None:
    """Orthogonal weights with ``gain`` and zero bias; ``gain=None``: PyTorch's default
    uniform(-1/sqrt(fan_in), 1/sqrt(fan_in)) for weight and bias, drawn from ``generator``."""
    with torch.no_grad():
        if gain is None:
            bound = 1.0 / math.sqrt(layer.in_features)
            layer.weight.uniform_(-bound, bound, generator=generator)
            layer.bias.uniform_(-bound, bound, generator=generator)
        else:
            nn.init.orthogonal_(layer.weight, gain=gain, generator=generator)
            layer.bias.zero_()


def mlp(
    in_dim: int,
    out_dim: int,
    hidden: Sequence[int] = (256, 256),
    activation: type[nn.Module] = nn.ReLU,
    output_gain: float | None = None,
    *,
    ortho_init: bool = False,
    hidden_gain: float = math.sqrt(2.0),
    output_activation: type[nn.Module] | None = None,
    generator: torch.Generator | None = None,
) -> nn.Sequential:
    """A multilayer perceptron ``(B, in_dim) -> (B, out_dim)``.

    Layers: ``Linear(in_dim, h0), activation, ..., Linear(h_last, out_dim)`` (then
    ``output_activation`` when given). ``out_dim=0`` leaves the output layer out (a trunk
    ending with the last hidden activation, ``hidden`` must then be non-empty).

    Init: ``ortho_init=True`` gives orthogonal weights (gain ``hidden_gain`` for hidden
    layers, ``output_gain`` for the output layer, default 1.0) and zero biases; otherwise
    PyTorch's default uniform init, except that an ``output_gain`` given still makes the
    output layer orthogonal with that gain.
    """
    _check_dim("in_dim", in_dim)
    _check_dim("out_dim", out_dim, 0)
    hidden = tuple(hidden)
    for h in hidden:
        _check_dim("hidden", h)
    if out_dim == 0 and not hidden:
        raise ValueError("out_dim: 0 (a trunk) needs at least one hidden layer")
    layers: list[nn.Module] = []
    last = in_dim
    for h in hidden:
        lin = _linear(last, h)
        _init_linear(lin, hidden_gain if ortho_init else None, generator)
        layers += [lin, activation()]
        last = h
    if out_dim > 0:
        lin = _linear(last, out_dim)
        gain = output_gain if output_gain is not None else (1.0 if ortho_init else None)
        _init_linear(lin, gain, generator)
        layers.append(lin)
        if output_activation is not None:
            layers.append(output_activation())
    return nn.Sequential(*layers)


def one_hot(index: torch.Tensor, n: int) -> torch.Tensor:
    """``(B,)`` integer indices -> ``(B, n)`` float one-hot (for ``cond``)."""
    return F.one_hot(index.long(), n).to(torch.float32)


def _cat_cond(x: torch.Tensor, cond: torch.Tensor | None, cond_dim: int) -> torch.Tensor:
    if cond_dim == 0:
        if cond is not None:
            raise ValueError("cond: given, but the network was built with cond_dim=0")
        return x
    if cond is None or cond.shape[-1] != cond_dim:
        raise ValueError(f"cond: expected shape (B, {cond_dim}), got "
                         f"{None if cond is None else tuple(cond.shape)}")
    return torch.cat([x, cond.to(x.dtype)], dim=-1)


class SquashedGaussianActor(nn.Module):
    """Tanh-squashed diagonal Gaussian policy (SAC).

    ``u ~ N(mu(s), std(s)^2)``, ``a = tanh(u)`` in ``(-1, 1)^A``; the caller rescales to
    the action bounds. ``log_std`` is clamped to ``[LOG_STD_MIN, LOG_STD_MAX] = [-20, 2]``.
    ``log pi(a|s) = sum_j [log N(u_j) - log(1 - tanh(u_j)^2)]`` with the stable form
    ``log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u))``.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (256, 256),
                 activation: type[nn.Module] = nn.ReLU, cond_dim: int = 0,
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.obs_dim = _check_dim("obs_dim", obs_dim)
        self.act_dim = _check_dim("act_dim", act_dim)
        self.cond_dim = _check_dim("cond_dim", cond_dim, 0)
        self.trunk = mlp(obs_dim + cond_dim, 0, hidden, activation, generator=generator)
        last = tuple(hidden)[-1]
        self.mu = _linear(last, act_dim)
        self.log_std = _linear(last, act_dim)
        _init_linear(self.mu, None, generator)
        _init_linear(self.log_std, None, generator)

    def forward(self, obs: torch.Tensor, cond: torch.Tensor | None = None, *,
                deterministic: bool = False, with_log_prob: bool = True,
                generator: torch.Generator | None = None,
                ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``obs (B, O)`` [, ``cond (B, C)``] -> ``(action (B, A) in (-1, 1), log_prob (B,))``.

        ``deterministic=True`` returns ``tanh(mu)`` (its log-prob is that of ``u = mu``).
        Noise is drawn from ``generator`` (``None``: the global RNG).
        ``with_log_prob=False`` returns ``None`` for the log-prob.
        """
        h = self.trunk(_cat_cond(obs, cond, self.cond_dim))
        mu = self.mu(h)
        log_std = self.log_std(h).clamp(LOG_STD_MIN, LOG_STD_MAX)
        if deterministic:
            u = mu
            eps = torch.zeros_like(mu) if with_log_prob else None
        else:
            eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
            u = mu + log_std.exp() * eps
        action = torch.tanh(u)
        if not with_log_prob:
            return action, None
        assert eps is not None
        # log N(u; mu, std) = -eps^2/2 - log_std - log(2 pi)/2, eps = (u - mu) / std
        log_prob = (-0.5 * eps.pow(2) - log_std).sum(-1) - 0.5 * math.log(2 * math.pi) * self.act_dim
        log_prob = log_prob - (2.0 * (_LOG2 - u - F.softplus(-2.0 * u))).sum(-1)
        return action, log_prob

    @staticmethod
    def log_prob_of(mu: torch.Tensor, log_std: torch.Tensor, action: torch.Tensor,
                    eps: float = 1e-6) -> torch.Tensor:
        """Log-prob ``(B,)`` of a given squashed ``action (B, A)`` under ``N(mu, exp(log_std))``
        pushed through tanh (``atanh`` of the action clipped to ``+-(1 - eps)``)."""
        a = action.clamp(-1 + eps, 1 - eps)
        u = torch.atanh(a)
        z = (u - mu) / log_std.exp()
        lp = (-0.5 * z.pow(2) - log_std).sum(-1) - 0.5 * math.log(2 * math.pi) * mu.shape[-1]
        return lp - (2.0 * (_LOG2 - u - F.softplus(-2.0 * u))).sum(-1)


class GaussianActor(nn.Module):
    """Diagonal Gaussian policy with a state-independent ``log_std`` parameter (PPO, Box).

    ``mean = mlp(s)`` of shape ``(B, A)``; ``std = exp(log_std)`` of shape ``(A,)``.
    Orthogonal init (SB3's PPO choice): hidden gain sqrt(2), output gain 0.01.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (64, 64),
                 activation: type[nn.Module] = nn.Tanh, cond_dim: int = 0,
                 log_std_init: float = 0.0, ortho_init: bool = True,
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.act_dim = _check_dim("act_dim", act_dim)
        self.cond_dim = _check_dim("cond_dim", cond_dim, 0)
        self.net = mlp(_check_dim("obs_dim", obs_dim) + cond_dim, act_dim, hidden, activation,
                       output_gain=0.01 if ortho_init else None, ortho_init=ortho_init,
                       generator=generator)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std_init)))

    def forward(self, obs: torch.Tensor, cond: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """``obs (B, O)`` -> ``(mean (B, A), log_std (A,))``."""
        return self.net(_cat_cond(obs, cond, self.cond_dim)), self.log_std

    def sample(self, obs: torch.Tensor, cond: torch.Tensor | None = None, *,
               deterministic: bool = False, generator: torch.Generator | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """-> ``(action (B, A), log_prob (B,))`` (the mean when deterministic)."""
        mean, log_std = self(obs, cond)
        if deterministic:
            action = mean
        else:
            noise = torch.randn(mean.shape, generator=generator, device=mean.device,
                                dtype=mean.dtype)
            action = mean + log_std.exp() * noise
        return action, self._log_prob(mean, log_std, action)

    @staticmethod
    def _log_prob(mean: torch.Tensor, log_std: torch.Tensor, action: torch.Tensor
                  ) -> torch.Tensor:
        z = (action - mean) * torch.exp(-log_std)
        return (-0.5 * z.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)

    def log_prob_entropy(self, obs: torch.Tensor, actions: torch.Tensor,
                         cond: torch.Tensor | None = None
                         ) -> tuple[torch.Tensor, torch.Tensor]:
        """``obs (B, O)``, ``actions (B, A)`` -> ``(log_prob (B,), entropy (B,))``."""
        mean, log_std = self(obs, cond)
        ent = (log_std + 0.5 * (1.0 + math.log(2 * math.pi))).sum(-1).expand(mean.shape[0])
        return self._log_prob(mean, log_std, actions), ent


class CategoricalActor(nn.Module):
    """Categorical policy over ``K`` actions, with an optional action mask.

    ``mask (B, K)`` bool: ``True`` marks a valid action; invalid actions get the logit
    ``finfo.min`` (probability 0, finite entropy). Every row needs one valid action.
    Orthogonal init by default (hidden gain sqrt(2), output gain 0.01).
    """

    def __init__(self, obs_dim: int, n_actions: int, hidden: Sequence[int] = (64, 64),
                 activation: type[nn.Module] = nn.Tanh, cond_dim: int = 0,
                 ortho_init: bool = True, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.n_actions = _check_dim("n_actions", n_actions)
        self.cond_dim = _check_dim("cond_dim", cond_dim, 0)
        self.net = mlp(_check_dim("obs_dim", obs_dim) + cond_dim, n_actions, hidden, activation,
                       output_gain=0.01 if ortho_init else None, ortho_init=ortho_init,
                       generator=generator)

    def forward(self, obs: torch.Tensor, cond: torch.Tensor | None = None,
                mask: torch.Tensor | None = None) -> torch.Tensor:
        """``obs (B, O)`` -> normalised log-probabilities ``(B, K)`` (masked)."""
        logits = self.net(_cat_cond(obs, cond, self.cond_dim))
        if mask is not None:
            if mask.shape != logits.shape:
                raise ValueError(f"mask: expected shape {tuple(logits.shape)}, got "
                                 f"{tuple(mask.shape)}")
            logits = logits.masked_fill(~mask.bool(), torch.finfo(logits.dtype).min)
        return torch.log_softmax(logits, dim=-1)

    def sample(self, obs: torch.Tensor, cond: torch.Tensor | None = None,
               mask: torch.Tensor | None = None, *, deterministic: bool = False,
               generator: torch.Generator | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """-> ``(action (B,) int64, log_prob (B,))``; deterministic: the argmax."""
        logp = self(obs, cond, mask)
        if deterministic:
            action = logp.argmax(-1)
        else:
            action = torch.multinomial(logp.exp(), 1, generator=generator).squeeze(-1)
        return action, logp.gather(-1, action.unsqueeze(-1)).squeeze(-1)

    def log_prob_entropy(self, obs: torch.Tensor, actions: torch.Tensor,
                         cond: torch.Tensor | None = None, mask: torch.Tensor | None = None
                         ) -> tuple[torch.Tensor, torch.Tensor]:
        """``obs (B, O)``, ``actions (B,)`` -> ``(log_prob (B,), entropy (B,))``."""
        logp = self(obs, cond, mask)
        lp = logp.gather(-1, actions.long().reshape(-1, 1)).squeeze(-1)
        ent = -(logp.exp() * logp).sum(-1)
        return lp, ent


class ValueCritic(nn.Module):
    """State value ``V(s)``: ``obs (B, O)`` [, ``cond (B, C)``] -> ``(B,)``.
    Orthogonal init by default (hidden gain sqrt(2), output gain 1)."""

    def __init__(self, obs_dim: int, hidden: Sequence[int] = (64, 64),
                 activation: type[nn.Module] = nn.Tanh, cond_dim: int = 0,
                 ortho_init: bool = True, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.cond_dim = _check_dim("cond_dim", cond_dim, 0)
        self.net = mlp(_check_dim("obs_dim", obs_dim) + cond_dim, 1, hidden, activation,
                       output_gain=1.0 if ortho_init else None, ortho_init=ortho_init,
                       generator=generator)

    def forward(self, obs: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        return self.net(_cat_cond(obs, cond, self.cond_dim)).squeeze(-1)


class TwinQCritic(nn.Module):
    """``n`` (default 2) Q networks ``Q_i(s, a)`` evaluated in one batched pass.

    Layer ``l`` holds ``weight (n, in_l, out_l)`` and ``bias (n, 1, out_l)``; the forward is
    ``baddbmm`` over the stacked input ``(n, B, in)``, so both heads cost one kernel per
    layer. Each head is initialised like ``nn.Linear`` (uniform +-1/sqrt(fan_in)),
    independently. ``forward`` returns a tuple of ``n`` tensors ``(B,)``; ``all_q`` the
    stacked ``(n, B)``.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (256, 256),
                 activation: type[nn.Module] = nn.ReLU, cond_dim: int = 0, n: int = 2,
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.n = _check_dim("n", n)
        self.cond_dim = _check_dim("cond_dim", cond_dim, 0)
        in_dim = _check_dim("obs_dim", obs_dim) + _check_dim("act_dim", act_dim) + cond_dim
        sizes = [in_dim, *[_check_dim("hidden", h) for h in hidden], 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(fan_in)
            w = torch.empty(self.n, fan_in, fan_out).uniform_(-bound, bound, generator=generator)
            b = torch.empty(self.n, 1, fan_out).uniform_(-bound, bound, generator=generator)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(b))
        self.act = activation()

    def all_q(self, obs: torch.Tensor, action: torch.Tensor,
              cond: torch.Tensor | None = None) -> torch.Tensor:
        """``obs (B, O)``, ``action (B, A)`` [, ``cond (B, C)``] -> ``(n, B)``."""
        x = torch.cat([obs, action] if cond is None else [obs, action, cond.to(obs.dtype)], -1)
        if x.shape[-1] != self.weights[0].shape[1]:
            raise ValueError(f"obs/action/cond: concatenated width {x.shape[-1]}, expected "
                             f"{self.weights[0].shape[1]}")
        h = x.unsqueeze(0).expand(self.n, -1, -1)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = self.act(h)
        return h.squeeze(-1)

    def head_q(self, obs: torch.Tensor, action: torch.Tensor, cond: torch.Tensor | None = None,
               index: int = 0) -> torch.Tensor:
        """Head ``index`` alone, ``(B,)`` (equal to ``all_q(...)[index]`` at a fraction of
        the cost; TD3's and DDPG's actor loss reads only ``Q_1``)."""
        if not 0 <= index < self.n:
            raise ValueError(f"index: expected 0 <= index < {self.n}, got {index!r}")
        h = torch.cat([obs, action] if cond is None else [obs, action, cond.to(obs.dtype)], -1)
        if h.shape[-1] != self.weights[0].shape[1]:
            raise ValueError(f"obs/action/cond: concatenated width {h.shape[-1]}, expected "
                             f"{self.weights[0].shape[1]}")
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.addmm(b[index], h, w[index])
            if i < last:
                h = self.act(h)
        return h.squeeze(-1)

    def forward(self, obs: torch.Tensor, action: torch.Tensor,
                cond: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        return tuple(self.all_q(obs, action, cond).unbind(0))
