# Reference pairs from the known poses, matching, and triangulation into fixed-pose models.


rule reference_pairs:
    input:
        manifest("reference"),
    output:
        "results/{dataset}/pairs/db.txt",
    params:
        dataset=dataset_params,
        options=config["pairs"],
    log:
        "results/{dataset}/logs/pairs-db.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    script:
        "../scripts/reference_pairs.py"


rule reference_matches:
    input:
        features="results/{dataset}/features/{backbone}-db.h5",
        pairs="results/{dataset}/pairs/db.txt",
    output:
        "results/{dataset}/matches/{backbone}-db.h5",
    params:
        method=lambda w: "sift" if w.backbone == "sift" else "mnn",
        min_similarity=config["matching"]["min_similarity"],
        device=config["device"],
    log:
        "results/{dataset}/logs/matches-{backbone}-db.log",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=120,
    script:
        "../scripts/reference_matches.py"


rule sfm:
    input:
        dataset=manifest("reference"),
        features="results/{dataset}/features/{backbone}-db.h5",
        matches="results/{dataset}/matches/{backbone}-db.h5",
        pairs="results/{dataset}/pairs/db.txt",
    output:
        directory("results/{dataset}/sfm/{backbone}"),
    params:
        dataset=dataset_params,
        options=config["sfm"],
    log:
        "results/{dataset}/logs/sfm-{backbone}.log",
    threads: 1  # deterministic: see triangulate_model
    resources:
        mem_mb=8000,
        runtime=120,
    script:
        "../scripts/sfm.py"
