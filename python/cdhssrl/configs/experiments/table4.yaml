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
  # smoke: a pipeline check (CI): one seed, 2 test episodes of at most 300 steps, planar dynamics
  smoke: {seeds: [0], test_episodes: 2, dynamics: planar, train: {env: {max_steps: 300}}}
  # quick: sized for the 2-core machine (the full quick sweep is sized in a later session)
  quick: {seeds: [0, 1, 2], test_episodes: 20}
  # paper: 5 seeds, 100 test episodes (the whole test split where it is smaller), a GPU when there is one
  paper: {seeds: [0, 1, 2, 3, 4], test_episodes: 100, device: auto}
