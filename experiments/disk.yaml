# DISK on the demo's images (the paper's describe-and-detect setting, docs/results.md,
# "DISK on the demo"). The choices were made on the validation images:
#
#   .venv/bin/snakemake --cores 2 --configfile config.yaml experiments/disk.yaml -- \
#       results/demo_disk/{pretrained,finetune,ours}/validation/recall.csv
#
# then the test queries measured once, over training seeds 0, 1, 2 (26 min on 2 cores
# after the validation run):
#
#   .venv/bin/snakemake --cores 2 --configfile config.yaml experiments/disk.yaml -- \
#       results/demo_disk/{pretrained,finetune,ours,finetune-seed1,ours-seed1,finetune-seed2,ours-seed2}/recall.csv
#
# `make demo` first: the images are the demo's, read here as a placed dataset in the
# Aachen layout. At 320 px (max_edge) DISK costs ~0.4 s an image and ~1 s a training step
# on 2 cores (benchmarks/disk.md).
datasets:
  demo_disk:
    type: aachen
    root: datasets/demo
    backbone: disk
    target_conditions: [night]
    split: {n_train: 20, n_val: 16, seed: 0}
backbones:
  disk: {max_edge: 320}
