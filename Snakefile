# adaptloc: few-shot domain adaptation of learned local features for visual localization.
# Rules only name files; each rule's script calls its entry in lib/adaptloc/stages.py,
# where the logic lives.
from snakemake.utils import min_version, validate

min_version("9.0")


configfile: "config.yaml"


validate(config, "workflow/schemas/config.schema.yaml")


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/dataset.smk"
include: "workflow/rules/reference.smk"
include: "workflow/rules/query.smk"
include: "workflow/rules/registration.smk"
include: "workflow/rules/adaptation.smk"
include: "workflow/rules/evaluation.smk"
include: "workflow/rules/report.smk"
include: "workflow/rules/online.smk"
include: "workflow/rules/shards.smk"


# Rules that take seconds (the manifests, whose fingerprints the Snakemake process computes
# anyway, the split, the pose-based reference pairs, scoring, tables, reports) run in the
# Snakemake process itself when jobs go to a cluster: a batch job would wait in the queue
# longer than it runs.
localrules:
    manifest,
    split,
    reference_pairs,
    evaluate,
    evaluate_validation,
    evaluate_online,
    evaluate_online_after,
    recall_table,
    validation_table,
    comparisons,
    comparisons_seeds,
    sweep_table,
    online_poses,
    online_rounds,
    online_table,
    report_recall,
    report_training,
    report_inliers,


# A bare `snakemake` builds this: the embedded demo, which needs no download.
rule all:
    default_target: True
    input:
        report_targets(DEMO_DATASETS),
