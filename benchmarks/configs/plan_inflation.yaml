# Plans that keep off lethal cells, over the quick preset (docs/benchmarks.md, issue #9): the
# plan is made on a cost map whose lethal-slope cells are inflated like obstacles and whose
# obstacle inflation reaches 1.5 m (decay 3 /m instead of Nav2's 0.55 m and 10 /m).
env:
  plan_costmap: {slope_inflation_radius: 1.5, inflation_radius: 1.5, cost_scaling_factor: 3.0}
