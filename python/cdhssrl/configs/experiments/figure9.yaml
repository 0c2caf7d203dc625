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
  # smoke: a pipeline check (CI): one seed, 2 test episodes of at most 300 steps, planar dynamics
  smoke: {seeds: [0], test_episodes: 2, dynamics: planar, train: {env: {max_steps: 300}}}
  # quick: sized for the 2-core machine (the full quick sweep is sized in a later session)
  quick: {seeds: [0, 1, 2], test_episodes: 20}
  # paper: 5 seeds, 100 test episodes (the whole test split where it is smaller), a GPU when there is one
  paper: {seeds: [0, 1, 2, 3, 4], test_episodes: 100, device: auto}
