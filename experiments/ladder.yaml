# The ceiling ladder of online adaptation (docs/results.md, issue of the online control):
# every rung at training seed 0, on arrival and after the stream, each against the rung
# below it. Merged over config.yaml:
#
#   .venv/bin/snakemake --cores 2 results/demo/online.csv --configfile config.yaml experiments/ladder.yaml
#
# ours (the start); online-steps (the same updates, no query accepted: what the extra steps
# do); online (the acceptance rule's pseudo-labels); online-oracle (the same accepted images
# with their true poses: what the labels cost); online-ceiling (every test query with its
# true pose, "after the stream": the transductive ceiling of last-layer adaptation, never a
# method). A `streams` given here replaces the default ones, so every rung is named;
# online-zero (no labelled image) is not a rung of this ladder and is left out.
online:
  seeds: [0]
  streams:
    online: {start: ours, method: ours, labels: estimated, accept: rule}
    online-steps: {start: ours, method: ours, labels: estimated, accept: none, follows: online}
    online-oracle: {start: ours, method: ours, labels: ground_truth, accept: rule, follows: online}
    online-ceiling: {start: ours, method: ours, labels: ground_truth, accept: all}
