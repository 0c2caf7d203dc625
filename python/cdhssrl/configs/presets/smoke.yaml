# smoke: a few hundred environment steps, to check that a method and the pipeline run.
total_steps: 400
eval_every: 200
eval_episodes: 2
checkpoint_every: 200
log_every: 50
agent:
  num_envs: 1
  gamma: 0.99
  lr: 3.0e-4
  batch_size: 64
  hidden_sizes: [64, 64]
