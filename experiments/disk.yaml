# A DISK pilot on the demo's images, measured on the validation images only (the test
# queries are measured once, at the end, over three seeds, after the choices are made):
#
#   .venv/bin/snakemake --cores 2 --configfile config.yaml experiments/disk.yaml -- \
#       results/demo_disk/{pretrained,finetune,ours}/validation/recall.csv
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
