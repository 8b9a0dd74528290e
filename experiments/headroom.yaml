# The transductive ceiling of each condition (benchmarks/headroom.md): one round in which
# `ours` trains on every test query with its true pose (beside its own few-shot images, half
# of every update), then every test query relocalized with that network ("after the
# stream"): the most that adapting the last block can win on these queries. Merged over
# config.yaml by benchmarks/headroom.py:
#
#   .venv/bin/snakemake --cores 2 results/headroom/online.csv --configfile config.yaml experiments/headroom.yaml
#
# 300 steps: twice a few-shot training's budget for ten times its images; the checkpoint is
# still chosen on the few-shot validation images, never on the test queries.
online:
  rounds: 1
  steps: 300
  seeds: [0]
  streams:
    online-ceiling: {start: ours, method: ours, labels: ground_truth, accept: all}
