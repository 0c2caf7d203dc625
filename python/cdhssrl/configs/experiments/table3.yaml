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
  # smoke: a pipeline check (CI): one seed, 2 test episodes of at most 300 steps, planar dynamics
  smoke: {seeds: [0], test_episodes: 2, dynamics: planar, train: {env: {max_steps: 300}}}
  # quick: sized for the 2-core machine (the full quick sweep is sized in a later session)
  quick: {seeds: [0, 1, 2], test_episodes: 20}
  # paper: 5 seeds, 100 test episodes (the whole test split where it is smaller), a GPU when there is one
  paper: {seeds: [0, 1, 2, 3, 4], test_episodes: 100, device: auto}
