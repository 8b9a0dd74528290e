# Dataset stages: generation of the embedded synthetic datasets, the dataset manifest, and
# the few-shot split.

for _name in SYNTHETIC_DATASETS:

    rule:
        name:
            f"generate_{_name}"
        output:
            directory(DATASETS[_name]["root"]),
        params:
            options=canonical(DATASETS[_name]["synthetic"]),
        log:
            f"results/{_name}/logs/generate.log",
        threads: 2
        resources:
            mem_mb=4000,
            runtime=30,
        script:
            "../scripts/generate_synthetic.py"


# The files of one part of a dataset (reference | queries), which the stages take as input
# instead of its folders. The fingerprint param changes when a file of the part is
# repaired, replaced, added or removed, and Snakemake's params trigger reruns this job.
rule manifest:
    input:
        dataset_files,
    output:
        "results/{dataset}/manifest/{part}.csv",
    params:
        dataset=dataset_params,
        mode=config["manifest"],
        fingerprint=manifest_fingerprint,
    log:
        "results/{dataset}/logs/manifest-{part}.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=30,
    script:
        "../scripts/manifest.py"


rule split:
    input:
        manifest("queries"),
        listed=split_list,
    output:
        "results/{dataset}/splits.csv",
    params:
        dataset=dataset_params,
        split=lambda w: canonical(DATASETS[w.dataset]["split"]),
    log:
        "results/{dataset}/logs/split.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/split.py"
