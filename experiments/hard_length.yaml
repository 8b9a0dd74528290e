# Candidate for the losses on the hard benchmark (docs/results.md,
# "Headroom per condition and the hard benchmark"): a training length that follows validation instead of
# the fixed 150 steps, for both trained methods (each differs from its default in that
# alone). Merged over config.yaml:
#
#   .venv/bin/snakemake --cores 2 results/hard/seeds_comparisons.csv --configfile config.yaml experiments/hard_length.yaml
#
# Up to 1000 steps, stopping after 3 validations (150 steps) without more correct
# validation matches; the checkpoint is the best validation, as always.
methods:
  ours-length: {losses: {corres: auto, vw_coral: auto, cd_sos: auto, softmatch: auto}, steps: 1000, patience: 3}
  finetune-length: {losses: {corres: 1.0}, score_weights: detached, steps: 1000, patience: 3}
