name: figure9
kind: figure
title: "Figure 9: obstacle density"
caption: "Trained once at nominal conditions, evaluated under each condition (obstacle density (fraction of the map))."
methods: [cdhssrl, a2_flat, reference]
benchmarks: [crossdomain]
tasks: [mixed]
seeds: [0, 1, 2, 3, 4]
preset: quick
test_episodes: 100
metrics: [SR, CR, CTS, EC]
conditions:
  - {name: obstacle_density, kind: env, label: "obstacle density (fraction of the map)", values: [0.0, 0.005, 0.01, 0.02, 0.04]}
figure: {type: lines, metrics: [SR, CR, CTS]}
presets:
  # smoke: a pipeline check (CI, tests/python/test_reproduce.py): one seed, 200 training steps, one
  # test episode of at most 150 steps, planar dynamics, the two extreme values of each axis; the values are not results
  smoke: {seeds: [0], test_episodes: 1, dynamics: planar, train: {total_steps: 200, eval_every: 200, eval_episodes: 1, env: {max_steps: 150}},
          condition_values: {obstacle_density: [0.0, 0.04]}}
  # quick: sized with the other specs to about 8 hours on the 2-core machine (docs/experiments.md):
  # 3 seeds, 20 test episodes per run and condition
  quick: {seeds: [0, 1, 2], test_episodes: 20, train: {total_steps: 300000}}
  # paper: 5 seeds, 100 test episodes (the whole test split where it is smaller), a GPU when there is one
  paper: {seeds: [0, 1, 2, 3, 4], test_episodes: 100, device: auto}
