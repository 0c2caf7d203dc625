name: table6
kind: table
title: "Table 6: sensitivity to lambda_sw and lambda_safe"
caption: "One training per value, the other hyperparameters at the preset's; evaluated at nominal conditions."
methods: [cdhssrl]
benchmarks: [crossdomain]
tasks: [mixed]
seeds: [0, 1, 2, 3, 4]
preset: quick
test_episodes: 100
metrics: [SR, CR, SSI, CTS, EC]
conditions:
  - {name: lambda_sw, kind: agent, label: "lambda_sw (switching regulariser, Eq. 15)", values: [0.0, 0.01, 0.05, 0.1, 0.5]}
  - {name: lambda_safe, kind: agent, label: "lambda_safe (projection slack penalty)", values: [0.1, 0.5, 1.0, 2.0, 5.0]}
presets:
  # smoke: a pipeline check (CI): one seed, 2 test episodes of at most 300 steps, planar dynamics
  smoke: {seeds: [0], test_episodes: 2, dynamics: planar, train: {env: {max_steps: 300}}}
  # quick: sized for the 2-core machine (the full quick sweep is sized in a later session)
  quick: {seeds: [0, 1, 2], test_episodes: 20}
  # paper: 5 seeds, 100 test episodes (the whole test split where it is smaller), a GPU when there is one
  paper: {seeds: [0, 1, 2, 3, 4], test_episodes: 100, device: auto}
