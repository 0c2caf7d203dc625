name: table1
kind: table
title: "Table 1: comparison on the four benchmarks"
caption: "Test split of each benchmark; SSI and CTS on crossdomain only (the other benchmarks have no medium transition)."
# The baselines of issue #11 join as they are registered: add their registry names to
# methods (and to pending until they exist); a pending method is a missing cell.
methods: [cdhssrl, reference, ippo, ddqn, hea_ppo, imtcmo, apf_dqn, i_ddpg, morl, rlca, apf_d3qnper, clppo_gic,
          barriernet, ph_drl, mp_dql]
# the baselines of issue #11 (names from the issue) not registered yet (hea_ppo, imtcmo,
# barriernet, ph_drl, ippo, clppo_gic and the value-based ones are: docs/baselines.md)
pending: []
benchmarks: [crossdomain, water, dynamic_water, land]
tasks: [mixed]
seeds: [0, 1, 2, 3, 4]
preset: quick
test_episodes: 100
dynamics: ode
metrics: [SR, CR, APL, EC]
benchmark_metrics: {crossdomain: [SSI, CTS]}
presets:
  # smoke: a pipeline check (CI, tests/python/test_reproduce.py): one seed, 200 training steps, one
  # test episode of at most 150 steps, planar dynamics; the values are not results
  smoke: {seeds: [0], test_episodes: 1, dynamics: planar, train: {total_steps: 200, eval_every: 200, eval_episodes: 1, env: {max_steps: 150}}}
  # quick: sized with the other specs to about 8 hours on the 2-core machine (docs/experiments.md):
  # 14 learned methods x 4 benchmarks is 56 trainings, so here one seed and 150k env steps for
  # every method alike (a quarter of the quick preset; the other tables train 300k), 20 test
  # episodes; the 3-seed, 100-episode crossdomain comparison is docs/benchmarks.md's
  quick: {seeds: [0], test_episodes: 20, train: {total_steps: 150000, eval_every: 50000}}
  # paper: 5 seeds, 100 test episodes (the whole test split where it is smaller), a GPU when there is one
  paper: {seeds: [0, 1, 2, 3, 4], test_episodes: 100, device: auto}
