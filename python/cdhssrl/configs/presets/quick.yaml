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
