# paper: the paper's training budget, 2M environment steps per run.
total_steps: 2000000
eval_every: 50000
eval_episodes: 100
checkpoint_every: 50000
log_every: 5000
agent:
  num_envs: 8
  gamma: 0.99
  lr: 3.0e-4
  batch_size: 256
  hidden_sizes: [256, 256]
