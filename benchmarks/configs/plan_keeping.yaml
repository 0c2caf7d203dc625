# The plan-keeping term over the quick preset (docs/benchmarks.md, issue #9): minus 0.02 per
# step (raw reward units; 40 % of the nominal-pace progress reward) at 2 m or more off the
# plan, linear below.
agent:
  cross_track_coef: 0.02
