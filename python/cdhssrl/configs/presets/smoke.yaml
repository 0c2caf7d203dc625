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
  # CD-HSSRL (cdhssrl and ablations; docs/agents.md): tiny buffers and batches so that
  # SAC and PPO updates both run within the smoke budget.
  buffer_size: 10000
  learning_starts: 100
  tau: 0.005
  risk_coef: 1.0
  correction_coef: 0.01
  # 1.0: an option ends whenever it is not the most probable, so that option
  # transitions (and PPO updates) happen within a few hundred steps.
  termination_threshold: 1.0
  lambda_sw: 0.05
  hssp_batch: 4
  hssp_epochs: 2
  hssp_minibatch: 4
  hssp_ent_coef: 0.01
