# SLURM cluster: every job is a batch job (snakemake-executor-plugin-slurm, pinned in
# pyproject.toml). Run snakemake on the login node, e.g. inside tmux or screen:
#   .venv/bin/snakemake --profile profiles/slurm results/aachen/recall.csv
# Every key is a snakemake command-line option without its leading dashes; the command
# line overrides the profile (e.g. --jobs 20, or
# --default-resources slurm_account=myproject slurm_partition=cpu).
# Sizes below are for the full Aachen Day-Night v1.1 (6,697 reference images) and
# RobotCar Seasons (20,862 reference images, nine conditions) with XFeat on CPU nodes,
# with headroom; D2-Net needs a GPU for features and training (see the GPU lines).
executor: slurm
# At most this many SLURM jobs queued or running at once.
jobs: 50
# Resume after an interruption (login node lost, snakemake killed, jobs cancelled):
# rerun the same command; jobs whose output was left half-written are rerun.
rerun-incomplete: true
# Other independent jobs go on when one fails; rerun the command once it is fixed.
keep-going: true
# A shared file system may show a job's output on the login node some seconds late.
latency-wait: 60
printshellcmds: true
show-failed-logs: true
# Extraction, matching and localization as this many jobs each (config `shards`), joined
# by a gather job into the same files: the cluster's width is used (snakemake
# --config shards=N overrides it).
config:
  - shards=8

# SLURM's own logs go to .snakemake/slurm_logs/rule_<name>/ (kept for failed jobs).
# Status queries: sacct where the cluster has an accounting database (the default);
# without one, squeue (it sees finished jobs for MinJobAge seconds of slurm.conf).
# slurm-status-command: squeue
# slurm-init-seconds-before-status-checks: 40
# seconds-between-status-checks: 10

default-resources:
  # Your account and partition (sbatch -A / -p); without an account the plugin guesses
  # it from your recent jobs, without a partition it uses the cluster's default.
  # slurm_account: "myproject"
  # slurm_partition: "cpu"
  mem_mb: 4000
  runtime: 60   # minutes (sbatch -t)

# CPUs per job (sbatch --cpus-per-task): each rule's own `threads:` (1 or 2). No
# set-threads here on purpose: a stage's numbers depend on its thread count (a reduction
# over 8 threads rounds otherwise than over 2), so a batch job computes what a laptop does;
# the cluster's width comes from the shards above (docs/design.md, "The same bits on every
# machine").

# Memory (MB) and wall time (minutes) per rule.
# A GPU: set `device: auto` (the default) or `cuda` in config.yaml and uncomment a rule's
# `gres` line (sbatch --gres; this plugin version refuses --gres inside slurm_extra) and,
# where GPUs have their own partition, its `slurm_partition`. Other sbatch flags go in
# slurm_extra, quoted twice, e.g. slurm_extra: "'--constraint=a100 --exclusive'".
set-resources:
  generate_demo:
    mem_mb: 8000
    runtime: 60
  reference_features:          # every reference image through the network
    mem_mb: 16000
    runtime: 720
    # gres: "gpu:1"
    # slurm_partition: "gpu"
  reference_matches:           # num_pairs x reference images pairs
    mem_mb: 16000
    runtime: 720
    # gres: "gpu:1"
    # slurm_partition: "gpu"
  sfm:                         # triangulation of the whole map (pycolmap)
    mem_mb: 64000
    runtime: 720
  vocabulary:                  # k-means on 1k images x 3k descriptors
    mem_mb: 32000
    runtime: 120
  pretrained_query_features:
    mem_mb: 16000
    runtime: 240
    # gres: "gpu:1"
    # slurm_partition: "gpu"
  retrieval_pairs:
    mem_mb: 32000
    runtime: 120
  registration_features:       # SIFT of the few-shot images
    mem_mb: 8000
    runtime: 60
  registration_matches:
    mem_mb: 8000
    runtime: 120
  registration:                # loads the SIFT model of the whole map
    mem_mb: 32000
    runtime: 120
  correspondences:
    mem_mb: 32000
    runtime: 120
  loss_statistics:
    mem_mb: 16000
    runtime: 120
    # gres: "gpu:1"
    # slurm_partition: "gpu"
  adapt:                       # training, one job per method and target condition
    mem_mb: 32000
    runtime: 720
    # gres: "gpu:1"
    # slurm_partition: "gpu"
  adapted_query_features:
    mem_mb: 16000
    runtime: 240
    # gres: "gpu:1"
    # slurm_partition: "gpu"
  query_matches:
    mem_mb: 16000
    runtime: 480
    # gres: "gpu:1"
    # slurm_partition: "gpu"
  localize:                    # PnP + RANSAC per query against the map
    mem_mb: 32000
    runtime: 480
  reference_features_shard:    # one shard of the reference images: 1/shards of the time above
    mem_mb: 16000
    runtime: 240
  pretrained_query_features_shard:
    mem_mb: 16000
    runtime: 60
  adapted_query_features_shard:
    mem_mb: 16000
    runtime: 60
  reference_matches_shard:
    mem_mb: 16000
    runtime: 240
  registration_matches_shard:
    mem_mb: 8000
    runtime: 60
  query_matches_shard:
    mem_mb: 16000
    runtime: 120
  localize_shard:              # loads the map: its memory does not shrink with the shard
    mem_mb: 32000
    runtime: 120
