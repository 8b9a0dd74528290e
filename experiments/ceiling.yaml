# The transductive ceiling of the final measurement (docs/results.md, "The final
# measurement"): one round in which the network, from `pretrained`, trains on every test
# query with its true pose, a seeded fifth of them held out to choose the checkpoint
# (online.pseudo_validation), then every test query relocalized with it. The start has no
# few-shot images, so the judge is those held-out labelled queries, not a few-shot
# validation set (experiments/headroom.yaml starts from `ours` and its 4 images on the hard
# benchmark; docs/results.md). Merged over config.yaml, a run of its own (its online.csv and
# report/online.md replace those of experiments/final.yaml's run: copy them aside):
#
#   .venv/bin/snakemake --cores 2 results/hard_test/online.csv --configfile config.yaml experiments/ceiling.yaml
#
# 300 steps, as the headroom run's ceiling; training seeds 0, 1, 2 (the default).
online:
  rounds: 1
  steps: 300
  streams:
    online-ceiling: {start: pretrained, method: ours, labels: ground_truth, accept: all}
