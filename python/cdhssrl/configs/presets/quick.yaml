# quick: 100k environment steps, for development runs and sanity checks of learning.
total_steps: 100000
eval_every: 10000
eval_episodes: 20
checkpoint_every: 10000
log_every: 1000
agent:
  num_envs: 4
  gamma: 0.99
  lr: 3.0e-4
  batch_size: 256
  hidden_sizes: [256, 256]
  # CD-HSSRL (cdhssrl and ablations; docs/agents.md). One environment (num_envs is
  # ignored: off-policy SAC with one update per env step); the buffer holds the whole run.
  buffer_size: 100000
  learning_starts: 1000
  tau: 0.005
  risk_coef: 1.0
  correction_coef: 0.1
  termination_threshold: 0.5
  lambda_sw: 0.05
  hssp_batch: 128
  hssp_epochs: 10
  hssp_minibatch: 64
  hssp_ent_coef: 0.01
