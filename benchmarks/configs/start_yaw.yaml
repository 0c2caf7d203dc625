# Random starts at any heading over the quick preset (docs/benchmarks.md, issue #9): half of
# the training episodes start at a random point of the plan (the preset's random_start 0.5),
# these now facing anywhere (uniform in [-pi, pi] about the plan's heading).
agent:
  random_start_yaw: 3.141592653589793
