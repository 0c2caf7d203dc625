# The projection's feedback in pi_L's input over the quick preset (docs/benchmarks.md,
# issue #9): the previous step's raw and executed commands follow the observation, so the
# policy can see that the projection is cancelling its command against a bank or shore.
agent:
  feedback_obs: true
