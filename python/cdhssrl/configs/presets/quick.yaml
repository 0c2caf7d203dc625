# quick: 100k environment steps, aimed at under 10 minutes per run on one core
# (docs/agents.md, "Budgets"; measured in docs/benchmarks.md): the paper's networks and
# learning rates, with budget concessions, each a documented knob: one SAC update every
# 4 env steps (train_freq), a low-level decision held for 4 env steps (action_repeat),
# options that end after at most 2 s (max_option_steps 40) so pi_H sees enough decisions
# for PPO, 75 s training episodes (train_max_steps), and a smaller starting entropy
# coefficient (the env's per-step rewards are ~0.01-0.05, so SB3's alpha 1.0 would drown
# them for the whole run).
total_steps: 100000
eval_every: 25000
eval_episodes: 6
checkpoint_every: 10000
log_every: 1000
agent:
  num_envs: 4
  gamma: 0.99
  lr: 3.0e-4
  batch_size: 256
  hidden_sizes: [256, 256]
  # CD-HSSRL (cdhssrl and ablations; docs/agents.md). One environment (num_envs is
  # ignored: off-policy SAC); the buffer holds the whole run.
  buffer_size: 100000
  learning_starts: 1000
  train_freq: 4
  action_repeat: 4
  train_max_steps: 1500
  init_alpha: 0.05
  tau: 0.005
  risk_coef: 1.0
  correction_coef: 0.01
  termination_threshold: 0.5
  max_option_steps: 40
  lambda_sw: 0.05
  hssp_batch: 64
  hssp_epochs: 10
  hssp_minibatch: 32
  hssp_ent_coef: 0.01
