# The keep rule on the hard development benchmark (docs/results.md,
# "Headroom per condition and the hard benchmark"; adaptloc.keep): each stream beside the same stream
# judged by how its updates localize the validation images instead of by their matches,
# differing in `keep` alone. Merged over config.yaml:
#
#   .venv/bin/snakemake --cores 2 results/hard/online.csv --configfile config.yaml experiments/hard_keep.yaml
#
# `online-zero` validates on a seeded share of its accepted images (pseudo-validation), so
# its keep rule judges against pseudo-labels; `online` on ours's validation images.
online:
  seeds: [0]
  streams:
    online: {start: ours, method: ours, labels: estimated, accept: rule}
    online-keep: {start: ours, method: ours, labels: estimated, accept: rule, keep: localization}
    online-zero: {start: pretrained, method: ours, labels: estimated, accept: rule}
    online-zero-keep: {start: pretrained, method: ours, labels: estimated, accept: rule, keep: localization}
