name: table7
kind: table
title: "Table 7: sensitivity to kappa and the termination threshold"
caption: "One training per value, the other hyperparameters at the preset's; evaluated at nominal conditions. kappa is risk_coef (Eq. 19)."
methods: [cdhssrl]
benchmarks: [crossdomain]
tasks: [mixed]
seeds: [0, 1, 2, 3, 4]
preset: quick
test_episodes: 100
metrics: [SR, CR, SSI, CTS, EC]
conditions:
  - {name: risk_coef, kind: agent, label: "kappa (risk shaping, Eq. 19)", values: [0.0, 0.5, 1.0, 2.0, 4.0]}
  - {name: termination_threshold, kind: agent, label: "termination threshold (Eq. 14)", values: [0.3, 0.5, 0.7, 0.9]}
presets:
  # smoke: a pipeline check (CI): one seed, 2 test episodes of at most 300 steps, planar dynamics
  smoke: {seeds: [0], test_episodes: 2, dynamics: planar, train: {env: {max_steps: 300}}}
  # quick: sized for the 2-core machine (the full quick sweep is sized in a later session)
  quick: {seeds: [0, 1, 2], test_episodes: 20}
  # paper: 5 seeds, 100 test episodes (the whole test split where it is smaller), a GPU when there is one
  paper: {seeds: [0, 1, 2, 3, 4], test_episodes: 100, device: auto}
