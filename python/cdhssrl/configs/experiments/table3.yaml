name: table3
kind: table
title: "Table 3: ablations A1-A5 beside the full method"
caption: "A1 no planner (greedy local goals), A2 flat (no HSSP), A3 no safety projection, A4 no risk shaping, A5 no switching regulariser (docs/agents.md)."
methods: [cdhssrl, a1_no_planner, a2_flat, a3_no_projection, a4_no_risk, a5_no_switch_reg]
benchmarks: [crossdomain]
tasks: [mixed]
seeds: [0, 1, 2, 3, 4]
preset: quick
test_episodes: 100
metrics: [SR, CR, SVR, SSI, CTS, EC]
presets:
  # smoke: a pipeline check (CI, tests/python/test_reproduce.py): one seed, 200 training steps, one
  # test episode of at most 150 steps, planar dynamics; the values are not results
  smoke: {seeds: [0], test_episodes: 1, dynamics: planar, train: {total_steps: 200, eval_every: 200, eval_episodes: 1, env: {max_steps: 150}}}
  # quick: sized with the other specs to about 8 hours on the 2-core machine (docs/experiments.md):
  # 3 seeds, 20 test episodes per run and condition
  quick: {seeds: [0, 1, 2], test_episodes: 20, train: {total_steps: 300000}}
  # paper: 5 seeds, 100 test episodes (the whole test split where it is smaller), a GPU when there is one
  paper: {seeds: [0, 1, 2, 3, 4], test_episodes: 100, device: auto}
