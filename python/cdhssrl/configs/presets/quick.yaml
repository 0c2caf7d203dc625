# quick: a run of at most 20 minutes on one core of the 2-core CPU machine (two seeds in
# parallel), measured in docs/benchmarks.md. The paper's learning rates; 2x128 networks
# and batch 128 (the SAC update is the cost on a CPU: docs/benchmarks.md); 16
# environments stepped in one native call with batched inference, projection and risk;
# one SAC update per 16 env steps; a 0.995 per-step discount (a 10 s horizon at 20 Hz)
# with 3-step returns; 75 s training episodes of which half start at a random point of
# the plan; options from the rule-based switch for the first 100k env steps (warm-up).
total_steps: 600000
eval_every: 100000
eval_episodes: 10
checkpoint_every: 50000
log_every: 2000
agent:
  num_envs: 16
  train_max_steps: 1500
  random_start: 0.5
  gamma: 0.995
  n_step: 3
  lr: 3.0e-4
  batch_size: 128
  hidden_sizes: [128, 128]
  buffer_size: 300000
  learning_starts: 5000
  env_steps_per_update: 16
  rows_kept: 4
  # rewards x 20 (1 per step at the nominal speed) and a smaller starting alpha: the
  # reward audit (docs/benchmarks.md) wants the reference's lead over standing still far
  # above the entropy bonus init_alpha * 2 / (1 - gamma)
  reward_scale: 20.0
  init_alpha: 0.05
  risk_coef: 1.0
  correction_coef: 1.0
  termination_threshold: 0.5
  lambda_sw: 0.05
  warmup_steps: 100000
  # a randomised back-up after a deadlock (no progress for 2 s): one random reverse command
  # held for 2 s, in training and at evaluation (docs/benchmarks.md, issue #9)
  deadlock_random: true
  hssp_batch: 256
  hssp_epochs: 4
  hssp_minibatch: 64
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
