"""The project's shared RL core (pure PyTorch/numpy, no native extension needed).

Pieces:

- ``networks``: ``mlp`` builder (orthogonal init option), ``SquashedGaussianActor`` (SAC),
  ``GaussianActor`` (PPO, Box), ``CategoricalActor`` (action masks), ``ValueCritic``,
  ``TwinQCritic`` (``n`` Q heads in one batched module); ``cond_dim`` conditions any of them
  on a vector concatenated to the observation (``one_hot`` of an option index).
- ``encoders``: ``LidarCNN1d`` (circular 1-D CNN over lidar sectors), ``LSTMEncoder``
  (sequences with episode-start resets, or a window of recent observations),
  ``SectorAttention`` (self-attention over sector tokens with a position embedding,
  pooled), ``SplitEncoder`` (an encoder on an index range of the flat observation, the
  rest passed through) and ``Encoded`` (an encoder in front of any actor or critic).
- ``buffers``: ``ReplayBuffer`` (uniform, extras, n-step, ``next_extras``) and
  ``PrioritizedReplayBuffer`` (proportional PER over the vectorised ``SumTree``).
- ``rollout``: ``RolloutBuffer`` and ``gae`` (GAE(lambda) with per-step discounts for
  SMDP/option transitions, time-limit bootstrapping).
- ``ppo``: ``ppo_loss`` (the clipped loss of one minibatch), ``ppo_update`` (with an
  ``extra_loss`` hook) and the ``PPO`` trainer.
- ``recurrent_ppo``: ``RecurrentActorCritic``, ``RecurrentRolloutBuffer`` (LSTM states and
  episode starts, chunk minibatches), ``recurrent_ppo_update`` (chunked BPTT on
  ``ppo_loss``) and the ``RecurrentPPO`` trainer.
- ``sac``: ``SACLearner`` (the update, ``act``, ``state_dict``) and the ``SAC`` trainer.
- ``dqn``: ``QNetwork`` (dueling option), ``DQNLearner`` (double/vanilla target, n-step via
  the buffer, PER weights, Huber, hard or Polyak target, action masks) and ``DQN``.
- ``ddpg``: ``DeterministicActor``, ``DDPGLearner`` (DDPG, or TD3: twin critics, target
  smoothing, delayed actor), ``action_change_penalty`` (I-DDPG) and ``DDPG``/``TD3``.
- ``her``: ``her_relabel``, ``goal_indices`` and ``HindsightRelabeler`` (goal relabelling for
  goal-conditioned SAC/TD3).
- ``evaluate``: ``evaluate_policy``.

Learners (``SACLearner``, ``DQNLearner``, ``DDPGLearner``, ``ppo_update``,
``recurrent_ppo_update``) hold the update only and take ``ReplayBatch``/buffers; trainers
(``SAC``, ``DQN``, ``DDPG``, ``TD3``, ``PPO``, ``RecurrentPPO``) add a gymnasium loop.
Every class takes ``device`` ("cpu", "cuda", "auto") and a seed; learners have
``state_dict``/``load_state_dict`` holding only tensors, numbers, dicts and lists.
"""

from .buffers import PrioritizedReplayBuffer, ReplayBatch, ReplayBuffer, SumTree
from .ddpg import DDPG, TD3, DDPGLearner, DeterministicActor, action_change_penalty
from .dqn import DQN, DQNLearner, QNetwork, linear_schedule, masked_argmax
from .encoders import Encoded, LidarCNN1d, LSTMEncoder, SectorAttention, SplitEncoder
from .evaluate import evaluate_policy
from .her import HindsightRelabeler, her_relabel
from .networks import (CategoricalActor, GaussianActor, SquashedGaussianActor, TwinQCritic,
                       ValueCritic, make_generator, mlp, one_hot, resolve_device)
from .ppo import PPO, make_vector_env, ppo_loss, ppo_update
from .recurrent_ppo import (RecurrentActorCritic, RecurrentBatch, RecurrentPPO,
                            RecurrentRolloutBuffer, recurrent_ppo_update)
from .rollout import RolloutBatch, RolloutBuffer, gae
from .sac import SAC, SACLearner

__all__ = [
    "CategoricalActor", "DDPG", "DDPGLearner", "DQN", "DQNLearner", "DeterministicActor",
    "Encoded", "GaussianActor", "HindsightRelabeler", "LSTMEncoder", "LidarCNN1d", "PPO",
    "PrioritizedReplayBuffer", "QNetwork", "RecurrentActorCritic", "RecurrentBatch",
    "RecurrentPPO", "RecurrentRolloutBuffer", "ReplayBatch", "ReplayBuffer", "RolloutBatch",
    "RolloutBuffer", "SAC", "SACLearner", "SectorAttention", "SplitEncoder",
    "SquashedGaussianActor", "SumTree", "TD3", "TwinQCritic", "ValueCritic",
    "action_change_penalty", "evaluate_policy", "gae", "her_relabel", "linear_schedule",
    "make_generator", "make_vector_env", "masked_argmax", "mlp", "one_hot", "ppo_loss",
    "ppo_update", "recurrent_ppo_update", "resolve_device",
]
