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
  # CD-HSSRL (cdhssrl and ablations; docs/agents.md): the paper's settings.
  buffer_size: 1000000
  learning_starts: 1000
  tau: 0.005
  risk_coef: 1.0
  correction_coef: 0.01
  termination_threshold: 0.5
  lambda_sw: 0.05
  hssp_batch: 128
  hssp_epochs: 10
  hssp_minibatch: 64
  hssp_ent_coef: 0.01
