# The ceiling ladder of online adaptation (docs/results.md, issue of the online control):
# every rung at training seed 0, on arrival and after the stream, each against the rung
# below it. Merged over config.yaml:
#
#   .venv/bin/snakemake --cores 2 results/demo/online.csv --configfile experiments/ladder.yaml
#
# ours (the start); online-steps (the same updates, no query accepted: what the extra steps
# do); online (the acceptance rule's pseudo-labels); online-oracle (the same accepted images
# with their true poses: what the labels cost); online-ceiling (every test query with its
# true pose, "after the stream": the transductive ceiling of last-layer adaptation, never a
# method). online-zero, a default stream, runs beside them.
online:
  seeds: [0]
  streams:
    online-ceiling: {start: ours, labels: ground_truth, accept: all}
