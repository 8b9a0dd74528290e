# The tiny synthetic configuration the tests run (tests/test_end_to_end.py,
# tests/test_slurm.py): the whole DAG in a few minutes on 2 cores, for the plumbing, not
# for results. Keys not given here take the schema's defaults
# (workflow/schemas/config.schema.yaml). To run it yourself:
#
#   .venv/bin/snakemake --cores 2 all --configfile .test/config.yaml --replace-workflow-config
#
# (--replace-workflow-config: this file alone, not merged over config.yaml; results go to
# results/tiny/). Copy it as a starting point for a config of your own.
datasets:
  tiny:
    type: synthetic
    root: datasets/tiny
    target_conditions: [night]
    split: {n_train: 6, n_val: 3, seed: 0}
    # A brighter night than the benchmark's: at 320×240 the default night leaves SIFT too
    # few features to register any image with 15 inliers.
    synthetic: {preset: tiny, seed: 0, night_exposure: 0.2}
methods:
  pretrained: {losses: {}}
  finetune: {losses: {corres: 1.0}}
  ours: {losses: {corres: auto, vw_coral: auto, cd_sos: auto, softmatch: auto}}
# The tiny preset's 16 references at 320×240 give a SIFT map of a few hundred points:
# enough for the plumbing, not for the paper's 15-inlier filter.
backbones:
  sift: {peak_threshold: 0.002}
sfm: {min_points: 100}
registration: {min_inliers: 8, min_train_images: 2}
training:
  xfeat: {steps: 6}
  val_every: 3
  batch_size: 4
sweeps: {seeds: [0], ablation: {}, shots: [4], shots_method: ours}
# Two rounds over the 3 night test queries; the 320×240 images give few inliers. The
# zero-shot stream (estimated labels, pseudo-validation), the oracle (few-shot start,
# ground-truth labels) and the control (no query accepted) between them take every path of
# the online stages.
online:
  rounds: 2
  steps: 4
  seeds: [0]
  min_inliers: 8
  agreement: [1.0, 5.0]
  pseudo_validation: 0.5
  streams:
    online-zero: {start: pretrained}
    online-oracle: {start: ours, labels: ground_truth}
    online-steps: {start: ours, accept: none}
