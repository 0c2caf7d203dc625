"""cdhssrl.rl.encoders: LSTM resets at episode starts, attention against torch's reference,
position embedding and order, circular CNN, split by index range, composition, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from cdhssrl.rl import (CategoricalActor, DQNLearner, Encoded, LidarCNN1d, LSTMEncoder,
                        SectorAttention, SplitEncoder, TwinQCritic)

torch.set_num_threads(1)


def _gen(seed=0):
    return torch.Generator().manual_seed(seed)


def test_lstm_sequence_resets_state_at_episode_starts():
    enc = LSTMEncoder(3, 8, generator=_gen())
    x = torch.randn(6, 2, 3, generator=_gen(1))
    h0 = (torch.randn(1, 2, 8, generator=_gen(2)), torch.randn(1, 2, 8, generator=_gen(3)))
    starts = torch.zeros(6, 2)
    starts[3, 0] = 1.0  # env 0: a new episode at step 3
    out, _ = enc.forward_sequence(x, h0, starts)
    # reference: torch's own LSTM with the same weights, run per segment
    ref = nn.LSTM(3, 8)
    ref.load_state_dict(enc.lstm.state_dict())
    seg1, s1 = ref(x[:3, :1], (h0[0][:, :1], h0[1][:, :1]))
    seg2, _ = ref(x[3:, :1])  # zero state at the episode start
    torch.testing.assert_close(out[:, 0], torch.cat([seg1, seg2])[:, 0])
    full, _ = ref(x[:, 1:], (h0[0][:, 1:], h0[1][:, 1:]))  # env 1: no reset
    torch.testing.assert_close(out[:, 1], full[:, 0])
    # outputs after the reset do not depend on the state before it
    other = (h0[0] * 5, h0[1] - 1)
    out2, _ = enc.forward_sequence(x, other, starts)
    torch.testing.assert_close(out2[3:, 0], out[3:, 0])
    assert not torch.allclose(out2[:3, 0], out[:3, 0])


def test_lstm_window_mode_reads_the_last_observations_oldest_first():
    enc = LSTMEncoder(2, 4, window=3, generator=_gen())
    frames = torch.randn(5, 3, 2, generator=_gen(1))  # (B, W, in)
    flat = frames.reshape(5, 6)
    seq_out, _ = enc.forward_sequence(frames.transpose(0, 1))
    torch.testing.assert_close(enc(flat), seq_out[-1])
    assert enc.in_dim == 6 and enc.out_dim == 4
    with pytest.raises(ValueError, match="x"):
        enc(torch.zeros(5, 4))


def test_attention_matches_torch_multihead_attention():
    att = SectorAttention(8, d_model=16, n_heads=4, generator=_gen())
    blk = att.blocks[0]
    ref = nn.MultiheadAttention(16, 4, batch_first=True)
    with torch.no_grad():
        ref.in_proj_weight.copy_(blk.qkv.weight)
        ref.in_proj_bias.copy_(blk.qkv.bias)
        ref.out_proj.weight.copy_(blk.proj.weight)
        ref.out_proj.bias.copy_(blk.proj.bias)
    x = torch.randn(3, 8, 16, generator=_gen(1))
    expect, _ = ref(x, x, x, need_weights=False)
    torch.testing.assert_close(blk.attention(x), expect, rtol=1e-5, atol=1e-6)


def test_sector_order_matters_only_through_the_position_embedding():
    x = torch.randn(4, 12, generator=_gen(1))
    perm = torch.randperm(12, generator=_gen(2))
    plain = SectorAttention(12, positional=False, generator=_gen())
    torch.testing.assert_close(plain(x[:, perm]), plain(x), rtol=1e-5, atol=1e-6)
    pos = SectorAttention(12, generator=_gen())
    assert not torch.allclose(pos(x[:, perm]), pos(x), atol=1e-4)
    torch.testing.assert_close(pos.tokens(x) - pos.embed(x.reshape(4, 12, 1)),
                               pos.pos.expand(4, 12, -1))


def test_circular_cnn_is_rotation_equivariant_before_the_head():
    cnn = LidarCNN1d(10, channels=(4,), kernel_size=3, generator=_gen())
    x = torch.randn(2, 10, generator=_gen(1))
    feat = cnn.conv(x.reshape(2, 1, 10))
    feat_rot = cnn.conv(torch.roll(x, 3, -1).reshape(2, 1, 10))
    # circular padding: rotating the sectors rotates the feature maps (wraps around)
    torch.testing.assert_close(feat_rot, torch.roll(feat, 3, -1))
    assert cnn(x).shape == (2, 64)
    strided = LidarCNN1d(16, features=2, channels=(8, 8), kernel_size=5, stride=2, out_dim=7,
                         generator=_gen())
    assert strided(torch.randn(3, 32)).shape == (3, 7)


def test_split_encoder_by_index_range_and_composition():
    obs = torch.arange(2 * 9, dtype=torch.float32).reshape(2, 9)
    cnn = LidarCNN1d(6, channels=(2,), kernel_size=3, out_dim=5, generator=_gen())
    split = SplitEncoder(9, (2, 8), cnn)
    out = split(obs)
    assert split.out_dim == 5 + 3 and out.shape == (2, 8)
    torch.testing.assert_close(out[:, :5], cnn(obs[:, 2:8]))
    torch.testing.assert_close(out[:, 5:], torch.cat([obs[:, :2], obs[:, 8:]], -1))
    actor = Encoded(split, CategoricalActor(split.out_dim, 3, generator=_gen()))
    a, logp = actor.sample(obs, generator=_gen(1))
    assert a.shape == (2,) and logp.shape == (2,)
    q = Encoded(split, TwinQCritic(split.out_dim, 2, hidden=(8,), generator=_gen()))
    assert q.all_q(obs, torch.zeros(2, 2)).shape == (2, 2)
    # a learner with an attention encoder in front: the gradient reaches the encoder
    att = SplitEncoder(9, (2, 8), SectorAttention(6, d_model=8, n_heads=2, generator=_gen()))
    learner = DQNLearner(9, 3, hidden=(16,), encoder=att, seed=0)
    from cdhssrl.rl import ReplayBuffer
    buf = ReplayBuffer(50, 9, (), seed=0)
    rng = np.random.default_rng(0)
    buf.add(rng.normal(size=(40, 9)), rng.integers(0, 3, 40).astype(np.float32),
            rng.normal(size=40), rng.normal(size=(40, 9)), np.zeros(40))
    before = learner.q.encoder.encoder.pos.detach().clone()
    learner.update(buf.sample(16))
    assert not torch.equal(before, learner.q.encoder.encoder.pos)
    # the target network holds its own copy of the encoder
    assert learner.q_target.encoder is not learner.q.encoder


def test_same_generator_same_weights():
    for make in (lambda g: LidarCNN1d(8, generator=g), lambda g: LSTMEncoder(4, 8, generator=g),
                 lambda g: SectorAttention(8, generator=g)):
        a, b, c = make(_gen(3)), make(_gen(3)), make(_gen(4))
        assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))
        assert not all(torch.equal(p, q) for p, q in zip(a.parameters(), c.parameters()))


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="lidar"):
        SplitEncoder(9, (4, 12), LidarCNN1d(8))
    with pytest.raises(ValueError, match="lidar"):
        SplitEncoder(9, (0, 4), LidarCNN1d(8))  # encoder reads 8, range has 4
    with pytest.raises(ValueError, match="n_heads"):
        SectorAttention(8, d_model=10, n_heads=4)
    with pytest.raises(ValueError, match="pool"):
        SectorAttention(8, pool="sum")
    with pytest.raises(ValueError, match="x"):
        LidarCNN1d(8)(torch.zeros(2, 7))
    enc = LSTMEncoder(3, 4)
    with pytest.raises(ValueError, match="state"):
        enc.forward_sequence(torch.zeros(2, 5, 3), (torch.zeros(1, 4, 4), torch.zeros(1, 4, 4)))
    with pytest.raises(ValueError, match="episode_starts"):
        enc.forward_sequence(torch.zeros(2, 5, 3), None, torch.zeros(5, 2))
