# paper: the paper's training budget, 2M environment steps per run.
total_steps: 2000000
eval_every: 50000
eval_episodes: 100
checkpoint_every: 50000
log_every: 5000
agent:
  # CD-HSSRL (CDHSSRLConfig; docs/agents.md): the paper's learning settings (lr, 2x256,
  # buffer 1e6, batch 256, lambda_sw 0.05, kappa 1.0, lambda_safe 1.0), with the
  # horizon fitted to 20 Hz control (gamma 0.995 per step, 3-step returns) and
  # vectorised collection; one SAC update per 2 env steps (a GPU affords it).
  num_envs: 32
  gamma: 0.995
  n_step: 3
  lr: 3.0e-4
  batch_size: 256
  hidden_sizes: [256, 256]
  buffer_size: 1000000
  learning_starts: 10000
  env_steps_per_update: 2
  tau: 0.005
  reward_scale: 20.0
  init_alpha: 0.05
  risk_coef: 1.0
  correction_coef: 1.0
  termination_threshold: 0.5
  lambda_sw: 0.05
  warmup_steps: 200000
  # a randomised back-up after a deadlock (no progress for 2 s): one random reverse command
  # held for 2 s, in training and at evaluation (docs/benchmarks.md, issue #9)
  deadlock_random: true
  hssp_batch: 512
  hssp_epochs: 10
  hssp_minibatch: 128
  hssp_ent_coef: 0.01
env:
  # plans made on a cost map whose lethal-slope cells are inflated like obstacles and whose
  # inflation reaches 1.5 m (decay 3 /m): plans keep off the banks' lethal cells, where a
  # hull that cannot turn on the slope is pinned (docs/benchmarks.md, issue #9: CD-HSSRL
  # 0.63 -> 0.68 SR over 5 seeds; the reference controller, which has its own clearance
  # smoother, 0.88 -> 0.89). The world, its lethal cells and domains are unchanged.
  plan_costmap: {slope_inflation_radius: 1.5, inflation_radius: 1.5, cost_scaling_factor: 3.0}
  # plans keep 1.5 m from every lethal cell (marked as obstacles on the plan's map only; no
  # margin if that closes every way): the one-cell gaps between lethal bank cells that a plan
  # threads and a hull a few degrees off the line gets pinned in are closed (docs/benchmarks.md,
  # issue #9: the shipped checkpoint 0.80 -> 0.95 SR without retraining, the reference
  # controller 0.89 -> 0.95, 100 test episodes)
  plan_margin: 1.5
