# Held random commands after a training deadlock over the quick preset, with the
# projection's feedback (docs/benchmarks.md, issue #9): a member that deadlocked executes
# one uniform random command for deadlock_explore steps, so the critic sees what backing
# off a bank does; the policy can see the projection cancelling its command.
agent:
  feedback_obs: true
  deadlock_random: true
