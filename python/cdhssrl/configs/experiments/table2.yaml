name: table2
kind: table
title: "Table 2: the cross-domain transition tasks"
caption: "Trained on the three tasks mixed, evaluated on the test episodes of each task."
methods: [cdhssrl, a2_flat, reference]
benchmarks: [crossdomain]
tasks: [mixed]
seeds: [0, 1, 2, 3, 4]
preset: quick
test_episodes: 100
metrics: [CTS, SSI, CR, SVR, EC]
conditions:
  - {name: task, kind: task, values: [water_to_land, land_to_water, multi_transition]}
presets:
  # smoke: a pipeline check (CI): one seed, 2 test episodes of at most 300 steps, planar dynamics
  smoke: {seeds: [0], test_episodes: 2, dynamics: planar, train: {env: {max_steps: 300}}}
  # quick: sized for the 2-core machine (the full quick sweep is sized in a later session)
  quick: {seeds: [0, 1, 2], test_episodes: 20}
  # paper: 5 seeds, 100 test episodes (the whole test split where it is smaller), a GPU when there is one
  paper: {seeds: [0, 1, 2, 3, 4], test_episodes: 100, device: auto}
