name: probe_noclone
kind: table
title: "Probe: CD-HSSRL without the warm-up clone, lambda_sw 0 and 0.5"
caption: "warmup_clone false; one training per value, 300k env steps; evaluated at nominal conditions."
methods: [cdhssrl]
benchmarks: [crossdomain]
tasks: [mixed]
seeds: [0]
preset: quick
test_episodes: 20
metrics: [SR, CR, SSI, CTS, EC]
conditions:
  - {name: lambda_sw, kind: agent, label: "lambda_sw", values: [0.0, 0.5]}
train: {total_steps: 300000, agent: {warmup_clone: false}}
