# The final measurement's streams (docs/results.md, "The final measurement"): the default
# streams without the oracle, at the default training seeds 0, 1, 2. Merged over config.yaml,
# for the hard test scene and the demo:
#
#   .venv/bin/snakemake --cores 2 results/hard_test/seeds_comparisons.csv results/hard_test/online.csv --configfile config.yaml experiments/final.yaml
#
# The ceiling is its own run (experiments/ceiling.yaml): one round, not four.
online:
  streams:
    online: {start: ours, method: ours, labels: estimated, accept: rule}
    online-steps: {start: ours, method: ours, labels: estimated, accept: none, follows: online}
    online-zero: {start: pretrained, method: ours, labels: estimated, accept: rule}
