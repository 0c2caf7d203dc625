"""Observation encoders that go in front of the actors, critics and Q networks.

Every encoder is an ``nn.Module`` with ``in_dim`` (flat input width) and ``out_dim``
(feature width); the networks that take ``encoder=`` (``QNetwork``, ``DeterministicActor``,
``RecurrentActorCritic``) size their MLP from ``out_dim``, and ``Encoded(encoder, head)``
puts one in front of any existing actor or critic (``SquashedGaussianActor``,
``GaussianActor``, ``CategoricalActor``, ``ValueCritic``, ``TwinQCritic``).

- ``LidarCNN1d``: a 1-D CNN over the lidar sectors, circular padding (sector 0 and sector
  S-1 are neighbours), ``(B, S * F) -> (B, out_dim)`` (CNN features: CLPPO-GIC).
- ``LSTMEncoder``: an LSTM over a sequence of observations returning the hidden state;
  sequences with episode starts inside reset the state there (recurrent PPO), or a
  window of the last ``window`` observations stacked in the flat input (D3QN with an LSTM
  over recent observations).
- ``SectorAttention``: multi-head self-attention over sector tokens (each sector's
  features embedded, plus a learned position embedding per sector), pre-LayerNorm
  residual blocks, mean (or max) pooled (the IPPO encoder).
- ``SplitEncoder``: runs an encoder on the lidar part ``obs[:, start:stop]`` and passes the
  rest through: ``cat([enc(obs[:, start:stop]), obs[:, :start], obs[:, stop:]])``.

Initialisation draws only from the ``generator`` given (PyTorch's default-style uniform
``+-1/sqrt(fan_in)`` bounds), so the same seed gives the same weights.

References: Hochreiter & Schmidhuber, "Long Short-Term Memory", 1997; Vaswani et al.,
"Attention Is All You Need", NeurIPS 2017 (scaled dot-product multi-head attention);
Xiong et al., "On Layer Normalization in the Transformer Architecture", ICML 2020 (pre-LN).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F

from .networks import _check_dim, _init_linear, _linear

__all__ = ["LidarCNN1d", "LSTMEncoder", "SectorAttention", "SplitEncoder", "Encoded",
           "LSTMState"]

LSTMState = tuple[torch.Tensor, torch.Tensor]


def _uniform_(t: torch.Tensor, fan_in: int, generator: torch.Generator | None) -> None:
    bound = 1.0 / math.sqrt(fan_in)
    with torch.no_grad():
        t.uniform_(-bound, bound, generator=generator)


class LidarCNN1d(nn.Module):
    """1-D CNN over ``n_sectors`` lidar sectors of ``features`` values each.

    Input ``(B, n_sectors * features)`` (sector-major: sector ``i`` holds
    ``x[:, i*F:(i+1)*F]``) -> ``Conv1d(k, stride) + activation`` per entry of ``channels``
    (padding ``k // 2``, circular by default) -> flatten -> ``Linear -> activation`` to
    ``out_dim``.
    """

    def __init__(self, n_sectors: int, features: int = 1, channels: Sequence[int] = (16, 32),
                 kernel_size: int = 5, stride: int = 1, out_dim: int = 64,
                 circular: bool = True, activation: type[nn.Module] = nn.ReLU,
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.n_sectors = _check_dim("n_sectors", n_sectors)
        self.features = _check_dim("features", features)
        k = _check_dim("kernel_size", kernel_size)
        s = _check_dim("stride", stride)
        self.in_dim = self.n_sectors * self.features
        self.out_dim = _check_dim("out_dim", out_dim)
        channels = tuple(_check_dim("channels", c) for c in channels)
        if not channels:
            raise ValueError("channels: expected at least one convolution")
        layers: list[nn.Module] = []
        c_in, length = self.features, self.n_sectors
        for c in channels:
            conv = nn.utils.skip_init(nn.Conv1d, c_in, c, k, stride=s, padding=k // 2,
                                      padding_mode="circular" if circular else "zeros")
            _uniform_(conv.weight, c_in * k, generator)
            _uniform_(conv.bias, c_in * k, generator)
            layers += [conv, activation()]
            length = (length + 2 * (k // 2) - k) // s + 1
            if length < 1:
                raise ValueError(f"kernel_size/stride: the sequence of {n_sectors} sectors "
                                 "shrinks to nothing")
            c_in = c
        self.conv = nn.Sequential(*layers)
        self.flat_dim = c_in * length
        self.head = _linear(self.flat_dim, self.out_dim)
        _init_linear(self.head, None, generator)
        self.act = activation()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[-1] != self.in_dim:
            raise ValueError(f"x: expected width {self.in_dim}, got {x.shape[-1]}")
        lead = x.shape[:-1]
        h = x.reshape(-1, self.n_sectors, self.features).transpose(1, 2)  # (B, F, S)
        h = self.conv(h).flatten(1)
        return self.act(self.head(h)).reshape(*lead, self.out_dim)


class LSTMEncoder(nn.Module):
    """An LSTM (``num_layers``, ``hidden_size``) over observations of width ``in_dim``.

    - ``forward_sequence(x (L, B, in_dim), state, episode_starts (L, B))`` ->
      ``(out (L, B, H), state)``: the state ``(h, c)``, each ``(num_layers, B, H)``, is
      zeroed for row ``b`` before step ``t`` where ``episode_starts[t, b]`` is 1 (so a
      chunk that crosses an episode boundary does not leak memory across it).
    - ``forward(x)``: with ``window=W``, ``x (B, W * in_dim)`` holds the last ``W``
      observations, oldest first; runs them from a zero state and returns the last
      hidden output ``(B, H)`` (a feed-forward encoder for replay-based learners). Without
      ``window``, ``x (L, B, in_dim)`` is a sequence from a zero state -> ``(L, B, H)``.

    Init: every weight and bias uniform ``+-1/sqrt(H)`` (PyTorch's LSTM default), from
    ``generator``.
    """

    def __init__(self, in_dim: int, hidden_size: int = 64, num_layers: int = 1,
                 window: int | None = None, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.obs_dim = _check_dim("in_dim", in_dim)
        self.hidden_size = _check_dim("hidden_size", hidden_size)
        self.num_layers = _check_dim("num_layers", num_layers)
        self.window = None if window is None else _check_dim("window", window)
        self.in_dim = self.obs_dim * (self.window or 1)
        self.out_dim = self.hidden_size
        # built on the meta device (no draw from the global RNG), then given real storage
        self.lstm = nn.LSTM(self.obs_dim, self.hidden_size, self.num_layers,
                            device="meta").to_empty(device="cpu")
        for p in self.lstm.parameters():
            _uniform_(p, self.hidden_size, generator)

    def initial_state(self, batch: int, device: torch.device | str = "cpu") -> LSTMState:
        z = torch.zeros(self.num_layers, batch, self.hidden_size, device=device)
        return z, z.clone()

    def _check_state(self, state: LSTMState | None, batch: int, device) -> LSTMState:
        if state is None:
            return self.initial_state(batch, device)
        h, c = state
        shape = (self.num_layers, batch, self.hidden_size)
        if tuple(h.shape) != shape or tuple(c.shape) != shape:
            raise ValueError(f"state: expected (h, c) of shape {shape}, got "
                             f"{tuple(h.shape)}, {tuple(c.shape)}")
        return h, c

    def forward_sequence(self, x: torch.Tensor, state: LSTMState | None = None,
                         episode_starts: torch.Tensor | None = None
                         ) -> tuple[torch.Tensor, LSTMState]:
        if x.dim() != 3 or x.shape[-1] != self.obs_dim:
            raise ValueError(f"x: expected (L, B, {self.obs_dim}), got {tuple(x.shape)}")
        L, B = x.shape[0], x.shape[1]
        h, c = self._check_state(state, B, x.device)
        if episode_starts is None:
            out, (h, c) = self.lstm(x, (h, c))
            return out, (h, c)
        if tuple(episode_starts.shape) != (L, B):
            raise ValueError(f"episode_starts: expected shape {(L, B)}, got "
                             f"{tuple(episode_starts.shape)}")
        keep = (1.0 - episode_starts.to(x.dtype)).reshape(L, 1, B, 1)
        if L == 1 or not bool(episode_starts[1:].any()):  # resets only before the first step
            out, (h, c) = self.lstm(x, (h * keep[0], c * keep[0]))
            return out, (h, c)
        outs = []
        for t in range(L):
            h, c = h * keep[t], c * keep[t]
            o, (h, c) = self.lstm(x[t:t + 1], (h, c))
            outs.append(o)
        return torch.cat(outs, 0), (h, c)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.window is None:
            out, _ = self.forward_sequence(x)
            return out
        if x.shape[-1] != self.in_dim:
            raise ValueError(f"x: expected width {self.in_dim} ({self.window} x "
                             f"{self.obs_dim}), got {x.shape[-1]}")
        lead = x.shape[:-1]
        seq = x.reshape(-1, self.window, self.obs_dim).transpose(0, 1)  # (W, B, in)
        out, _ = self.forward_sequence(seq)
        return out[-1].reshape(*lead, self.hidden_size)


class _SelfAttentionBlock(nn.Module):
    """Pre-LN transformer block: ``h + MHA(LN(h))``, then ``h + FF(LN(h))``."""

    def __init__(self, d_model: int, n_heads: int, ff_dim: int,
                 generator: torch.Generator | None) -> None:
        super().__init__()
        self.n_heads = n_heads
        self.norm1 = nn.LayerNorm(d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self.qkv = _linear(d_model, 3 * d_model)
        self.proj = _linear(d_model, d_model)
        self.ff1 = _linear(d_model, ff_dim)
        self.ff2 = _linear(ff_dim, d_model)
        for lin in (self.qkv, self.proj, self.ff1, self.ff2):
            _init_linear(lin, None, generator)

    def attention(self, x: torch.Tensor) -> torch.Tensor:
        """Multi-head self-attention of ``x (B, S, d)`` -> ``(B, S, d)``."""
        B, S, d = x.shape
        q, k, v = self.qkv(x).reshape(B, S, 3, self.n_heads, d // self.n_heads).permute(
            2, 0, 3, 1, 4)
        att = F.scaled_dot_product_attention(q, k, v)  # (B, heads, S, d_head)
        return self.proj(att.transpose(1, 2).reshape(B, S, d))

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        h = h + self.attention(self.norm1(h))
        return h + self.ff2(F.relu(self.ff1(self.norm2(h))))


class SectorAttention(nn.Module):
    """Self-attention over ``n_sectors`` sector tokens.

    ``x (B, n_sectors * features)`` -> tokens ``e_i = W x_i + b + p_i`` (``x_i`` the
    ``features`` values of sector ``i``, ``p_i`` a learned position embedding, init
    ``N(0, 0.02^2)``) -> ``n_layers`` pre-LN blocks (``n_heads`` heads, feed-forward
    ``ff_dim``) -> final LayerNorm -> mean (or max) over the sectors -> ``(B, d_model)``,
    or ``(B, out_dim)`` through a last ``Linear`` + ReLU when ``out_dim`` is given.
    Without the position embedding (``positional=False``) and with mean pooling the output
    does not depend on the order of the sectors.
    """

    def __init__(self, n_sectors: int, features: int = 1, d_model: int = 32, n_heads: int = 4,
                 ff_dim: int = 64, n_layers: int = 1, pool: str = "mean",
                 out_dim: int | None = None, positional: bool = True,
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.n_sectors = _check_dim("n_sectors", n_sectors)
        self.features = _check_dim("features", features)
        self.d_model = _check_dim("d_model", d_model)
        n_heads = _check_dim("n_heads", n_heads)
        if self.d_model % n_heads:
            raise ValueError(f"n_heads: {n_heads} does not divide d_model {d_model}")
        if pool not in ("mean", "max"):
            raise ValueError(f"pool: expected 'mean' or 'max', got {pool!r}")
        self.pool = pool
        self.in_dim = self.n_sectors * self.features
        self.embed = _linear(self.features, self.d_model)
        _init_linear(self.embed, None, generator)
        pos = torch.empty(self.n_sectors, self.d_model)
        with torch.no_grad():
            pos.normal_(0.0, 0.02, generator=generator)
        self.pos = nn.Parameter(pos, requires_grad=positional)
        if not positional:
            with torch.no_grad():
                self.pos.zero_()
        self.blocks = nn.ModuleList(
            _SelfAttentionBlock(self.d_model, n_heads, _check_dim("ff_dim", ff_dim), generator)
            for _ in range(_check_dim("n_layers", n_layers)))
        self.norm = nn.LayerNorm(self.d_model)
        self.head: nn.Module | None = None
        self.out_dim = self.d_model
        if out_dim is not None:
            lin = _linear(self.d_model, _check_dim("out_dim", out_dim))
            _init_linear(lin, None, generator)
            self.head = nn.Sequential(lin, nn.ReLU())
            self.out_dim = int(out_dim)

    def tokens(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, S * F)`` -> embedded tokens with positions ``(B, S, d_model)``."""
        if x.shape[-1] != self.in_dim:
            raise ValueError(f"x: expected width {self.in_dim}, got {x.shape[-1]}")
        return self.embed(x.reshape(-1, self.n_sectors, self.features)) + self.pos

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        lead = x.shape[:-1]
        h = self.tokens(x)
        for blk in self.blocks:
            h = blk(h)
        h = self.norm(h)
        h = h.mean(1) if self.pool == "mean" else h.amax(1)
        if self.head is not None:
            h = self.head(h)
        return h.reshape(*lead, self.out_dim)


class SplitEncoder(nn.Module):
    """``encoder`` on ``obs[..., start:stop]`` (the lidar), the other entries passed through.

    ``obs (..., obs_dim)`` -> ``cat([encoder(obs[..., start:stop]), obs[..., :start],
    obs[..., stop:]], -1)`` of width ``out_dim = encoder.out_dim + obs_dim - (stop - start)``.
    """

    def __init__(self, obs_dim: int, lidar: tuple[int, int], encoder: nn.Module) -> None:
        super().__init__()
        self.in_dim = self.obs_dim = _check_dim("obs_dim", obs_dim)
        try:
            start, stop = (int(v) for v in lidar)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"lidar: expected (start, stop), got {lidar!r}") from exc
        if not 0 <= start < stop <= obs_dim:
            raise ValueError(f"lidar: expected 0 <= start < stop <= obs_dim={obs_dim}, "
                             f"got {lidar!r}")
        enc_in = getattr(encoder, "in_dim", None)
        if enc_in is not None and enc_in != stop - start:
            raise ValueError(f"lidar: the range has {stop - start} entries, the encoder reads "
                             f"{enc_in}")
        self.start, self.stop = start, stop
        self.encoder = encoder
        self.out_dim = _check_dim("encoder.out_dim", getattr(encoder, "out_dim", 0)) + \
            obs_dim - (stop - start)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"obs: expected width {self.obs_dim}, got {obs.shape[-1]}")
        a, b = self.start, self.stop
        return torch.cat([self.encoder(obs[..., a:b]), obs[..., :a], obs[..., b:]], -1)


class Encoded(nn.Module):
    """``head`` (an actor or critic built with ``obs_dim = encoder.out_dim``) behind
    ``encoder``: ``forward``, ``sample``, ``log_prob_entropy`` and ``all_q`` encode their
    first argument (the observation) and pass everything else through."""

    def __init__(self, encoder: nn.Module, head: nn.Module) -> None:
        super().__init__()
        self.encoder = encoder
        self.head = head

    def forward(self, obs: torch.Tensor, *args, **kwargs):
        return self.head(self.encoder(obs), *args, **kwargs)

    def sample(self, obs: torch.Tensor, *args, **kwargs):
        return self.head.sample(self.encoder(obs), *args, **kwargs)

    def log_prob_entropy(self, obs: torch.Tensor, *args, **kwargs):
        return self.head.log_prob_entropy(self.encoder(obs), *args, **kwargs)

    def all_q(self, obs: torch.Tensor, *args, **kwargs):
        return self.head.all_q(self.encoder(obs), *args, **kwargs)
