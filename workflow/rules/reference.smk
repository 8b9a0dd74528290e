# Reference side: features of the reference images (the learned backbone for the
# localization map, SIFT for the registration map), pairs from the known poses, matching,
# triangulation into fixed-pose models, and the coarse visual words (VW-CORAL, CD-SOS).


rule reference_features:
    input:
        manifest("reference"),
    output:
        "results/{dataset}/features/{backbone}-db.h5",
    params:
        dataset=dataset_params,
        options=lambda w: canonical(config["backbones"][w.backbone]),
        device=config["device"],
    log:
        "results/{dataset}/logs/features-{backbone}-db.log",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=120,
    script:
        "../scripts/reference_features.py"


rule reference_pairs:
    input:
        manifest("reference"),
    output:
        "results/{dataset}/pairs/db.txt",
    params:
        dataset=dataset_params,
        options=canonical(config["pairs"]),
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
        options=canonical(config["sfm"]),
    log:
        "results/{dataset}/logs/sfm-{backbone}.log",
    threads: 1  # deterministic: see triangulate_model
    resources:
        mem_mb=8000,
        runtime=120,
    script:
        "../scripts/sfm.py"


rule vocabulary:
    input:
        features="results/{dataset}/features/{backbone}-db.h5",
    output:
        "results/{dataset}/vocabulary/{backbone}.h5",
    params:
        options=canonical(config["vocabulary"]),
    log:
        "results/{dataset}/logs/vocabulary-{backbone}.log",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/vocabulary.py"
