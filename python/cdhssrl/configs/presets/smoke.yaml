# smoke: a few hundred environment steps, to check that a method and the pipeline run.
total_steps: 400
eval_every: 200
eval_episodes: 2
checkpoint_every: 200
log_every: 50
agent:
  # CD-HSSRL family (CDHSSRLConfig; docs/agents.md): tiny networks, buffers and batches so
  # that SAC and PPO updates both run within the smoke budget.
  num_envs: 4
  train_max_steps: 100
  gamma: 0.995
  n_step: 3
  lr: 3.0e-4
  batch_size: 64
  hidden_sizes: [64, 64]
  buffer_size: 10000
  learning_starts: 100
  env_steps_per_update: 4
  # 1.0: an option ends whenever it is not the most probable, so that option
  # transitions (and PPO updates) happen within a few hundred steps.
  termination_threshold: 1.0
  hssp_batch: 4
  hssp_epochs: 2
  hssp_minibatch: 4
