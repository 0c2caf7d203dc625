name: figure10
kind: figure
title: "Figure 10: hyperparameter sensitivity"
caption: "The runs of Tables 6 and 7 (the same values, so the same run folders)."
figure: {type: lines, metrics: [SR, CR, SSI]}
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
  - {name: risk_coef, kind: agent, label: "kappa (risk shaping, Eq. 19)", values: [0.0, 0.5, 1.0, 2.0, 4.0]}
  - {name: termination_threshold, kind: agent, label: "termination threshold (Eq. 14)", values: [0.3, 0.5, 0.7, 0.9]}
presets:
  # smoke: a pipeline check (CI, tests/python/test_reproduce.py): one seed, 200 training steps, one
  # test episode of at most 150 steps, planar dynamics, the two extreme values of each axis; the values are not results
  smoke: {seeds: [0], test_episodes: 1, dynamics: planar, train: {total_steps: 200, eval_every: 200, eval_episodes: 1, env: {max_steps: 150}},
          condition_values: {lambda_sw: [0.0, 0.5], lambda_safe: [0.1, 5.0],
                             risk_coef: [0.0, 4.0], termination_threshold: [0.3, 0.9]}}
  # quick: sized with the other specs to about 8 hours on the 2-core machine (docs/experiments.md):
  # one seed per value here (15 trainings; 3 seeds would be 45, two thirds of the sweep)
  quick: {seeds: [0], test_episodes: 20, train: {total_steps: 300000}}
  # paper: 5 seeds, 100 test episodes (the whole test split where it is smaller), a GPU when there is one
  paper: {seeds: [0, 1, 2, 3, 4], test_episodes: 100, device: auto}
