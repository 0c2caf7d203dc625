"""The project's shared RL core (pure PyTorch/numpy, no native extension needed).

Pieces:

- ``networks``: ``mlp`` builder (orthogonal init option), ``SquashedGaussianActor`` (SAC),
  ``GaussianActor`` (PPO, Box), ``CategoricalActor`` (action masks), ``ValueCritic``,
  ``TwinQCritic`` (both Q heads in one batched module); ``cond_dim`` conditions any of them
  on a vector concatenated to the observation (``one_hot`` of an option index).
- ``buffers``: ``ReplayBuffer`` (uniform, extras, n-step) and ``PrioritizedReplayBuffer``
  (proportional PER over the vectorised ``SumTree``).
- ``rollout``: ``RolloutBuffer`` and ``gae`` (GAE(lambda) with per-step discounts for
  SMDP/option transitions, time-limit bootstrapping).
- ``ppo``: ``ppo_update`` (clipped PPO with an ``extra_loss`` hook) and the ``PPO`` trainer.
- ``sac``: ``SACLearner`` (the update, ``act``, ``state_dict``) and the ``SAC`` trainer.
- ``evaluate``: ``evaluate_policy``.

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
    "HindsightRelabeler", "her_relabel",
    "RecurrentActorCritic", "RecurrentBatch", "RecurrentPPO", "RecurrentRolloutBuffer",
    "recurrent_ppo_update",
    "Encoded", "LidarCNN1d", "LSTMEncoder", "SectorAttention", "SplitEncoder",
    "DDPG", "TD3", "DDPGLearner", "DeterministicActor", "action_change_penalty",
    "DQN", "DQNLearner", "QNetwork", "linear_schedule", "masked_argmax", "ppo_loss",
    "CategoricalActor", "GaussianActor", "PPO", "PrioritizedReplayBuffer", "ReplayBatch",
    "ReplayBuffer", "RolloutBatch", "RolloutBuffer", "SAC", "SACLearner",
    "SquashedGaussianActor", "SumTree", "TwinQCritic", "ValueCritic", "evaluate_policy",
    "gae", "make_generator", "make_vector_env", "mlp", "one_hot", "ppo_update",
    "resolve_device",
]
