# adaptloc: few-shot domain adaptation of learned local features for visual localization.
# Rules only name files; each rule's script calls its entry in lib/adaptloc/stages.py,
# where the logic lives.
from snakemake.utils import min_version, validate

import adaptloc.reproducibility

min_version("9.0")


configfile: "config.yaml"


validate(config, "workflow/schemas/config.schema.yaml")

# Every job computes the same bits on every x86-64 machine: the CPU libraries' vector-unit
# cap and one thread by default, in the environment each job inherits
# (adaptloc.reproducibility; the stages set their own thread counts).
adaptloc.reproducibility.apply(config["cpu_isa"])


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


# Each rule's own threads, which its jobs compute with whatever share of --cores they are
# granted: the same bits at --cores 1 as at 8 (adaptloc.reproducibility.job_threads).
adaptloc.reproducibility.declare_threads({r.name: r.resources["_cores"] for r in workflow.rules})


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
    conditions_table,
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


# The development benchmark (config.yaml's `dev`) on which the pipeline's choices are made:
# its report, every method at the training seeds and the online streams.
rule dev:
    input:
        benchmark_targets("dev"),


# The hard benchmark (config.yaml's `hard`, fixed from benchmarks/headroom.md): the
# photon-limited night, where the transductive ceiling leaves the most room. `hard` is its
# development scene, `hard_test` its test scene, measured once at the end of a change.
rule hard:
    input:
        benchmark_targets("hard"),


rule hard_test:
    input:
        benchmark_targets("hard_test"),
