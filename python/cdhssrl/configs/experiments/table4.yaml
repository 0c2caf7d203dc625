name: table4
kind: table
title: "Table 4: robustness to water currents"
caption: "Trained once at nominal conditions, evaluated under each condition (water current speed (m/s))."
methods: [cdhssrl, a2_flat, reference]
benchmarks: [crossdomain]
tasks: [mixed]
seeds: [0, 1, 2, 3, 4]
preset: quick
test_episodes: 100
metrics: [SR, CR, CTS, EC]
conditions:
  - {name: current_speed, kind: env, label: "water current speed (m/s)", values: [0.0, 0.5, 1.0, 1.5]}

presets:
  # smoke: a pipeline check (CI, tests/python/test_reproduce.py): one seed, 200 training steps, one
  # test episode of at most 150 steps, planar dynamics, the two extreme values of each axis; the values are not results
  smoke: {seeds: [0], test_episodes: 1, dynamics: planar, train: {total_steps: 200, eval_every: 200, eval_episodes: 1, env: {max_steps: 150}},
          condition_values: {current_speed: [0.0, 1.5]}}
  # quick: sized with the other specs to about 8 hours on the 2-core machine (docs/experiments.md):
  # 3 seeds, 20 test episodes per run and condition
  quick: {seeds: [0, 1, 2], test_episodes: 20, train: {total_steps: 300000}}
  # paper: 5 seeds, 100 test episodes (the whole test split where it is smaller), a GPU when there is one
  paper: {seeds: [0, 1, 2, 3, 4], test_episodes: 100, device: auto}
