# The stream and its control over three training seeds (docs/results.md, "Online
# adaptation ... three seeds"): `online` (the acceptance rule's pseudo-labels) and
# `online-steps` (the same updates with no query accepted), each from `ours` at seeds 0-2.
# Merged over config.yaml:
#
#   .venv/bin/snakemake --cores 2 results/demo/online.csv --configfile config.yaml experiments/online_control.yaml
#
# A `streams` given here replaces the default ones: online-zero and the oracle are left out
# (the first replays no few-shot image, so the replay share does not change it).
online:
  seeds: [0, 1, 2]
  streams:
    online: {start: ours, method: ours, labels: estimated, accept: rule}
    online-steps: {start: ours, method: ours, labels: estimated, accept: none, follows: online}
