# Query side per method: features (pretrained shares the starting network), matching to
# the retrieved reference images, and localization against the fixed map.


rule adapted_query_features:
    input:
        dataset=dataset_files,
        split="results/{dataset}/splits.csv",
        models=lambda w: [f"results/{w.dataset}/adaptation/{w.trained}/{c}/model.pt" for c in DATASETS[w.dataset]["target_conditions"]],
    output:
        "results/{dataset}/features/{trained}-queries.h5",
    params:
        dataset=dataset_params,
        backbone=lambda w: DATASETS[w.dataset]["backbone"],
        options=lambda w: config["backbones"][DATASETS[w.dataset]["backbone"]],
        device=config["device"],
        splits=["test"],
    log:
        "results/{dataset}/logs/features-{trained}-queries.log",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/adapted_query_features.py"


rule query_matches:
    input:
        queries=query_features,
        db=lambda w: f"results/{w.dataset}/features/{DATASETS[w.dataset]['backbone']}-db.h5",
        pairs="results/{dataset}/pairs/queries.txt",
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/matches/{method}-queries.h5",
    params:
        num_pairs=config["localization"]["num_pairs"],
        min_similarity=config["matching"]["min_similarity"],
        matcher=config["matching"]["method"],
        device=config["device"],
        splits=["test"],
        method=lambda w: w.method,
    log:
        "results/{dataset}/logs/matches-{method}-queries.log",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/query_matches.py"


rule localize:
    input:
        dataset=dataset_files,
        split="results/{dataset}/splits.csv",
        features=query_features,
        matches="results/{dataset}/matches/{method}-queries.h5",
        pairs="results/{dataset}/pairs/queries.txt",
        db=lambda w: f"results/{w.dataset}/features/{DATASETS[w.dataset]['backbone']}-db.h5",
        model=lambda w: f"results/{w.dataset}/sfm/{DATASETS[w.dataset]['backbone']}",
    output:
        poses="results/{dataset}/{method}/poses.txt",
        log="results/{dataset}/{method}/localization.h5",
    params:
        dataset=dataset_params,
        options=config["localization"],
        splits=["test"],
    log:
        "results/{dataset}/logs/localize-{method}.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/localize.py"


# The validation images through the same stages, in files of their own: the localization
# side of method choices (on datasets with ground truth; the test queries are measured
# once, at the end). The pretrained network's validation features are among its queries'.
use rule adapted_query_features as adapted_validation_features with:
    output:
        "results/{dataset}/features/{trained}-validation.h5",
    params:
        dataset=dataset_params,
        backbone=lambda w: DATASETS[w.dataset]["backbone"],
        options=lambda w: config["backbones"][DATASETS[w.dataset]["backbone"]],
        device=config["device"],
        splits=["val"],
    log:
        "results/{dataset}/logs/features-{trained}-validation.log",


use rule query_matches as validation_matches with:
    input:
        queries=validation_features,
        db=lambda w: f"results/{w.dataset}/features/{DATASETS[w.dataset]['backbone']}-db.h5",
        pairs="results/{dataset}/pairs/queries.txt",
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/matches/{method}-validation.h5",
    params:
        num_pairs=config["localization"]["num_pairs"],
        min_similarity=config["matching"]["min_similarity"],
        matcher=config["matching"]["method"],
        device=config["device"],
        splits=["val"],
        method=lambda w: w.method,
    log:
        "results/{dataset}/logs/matches-{method}-validation.log",


use rule localize as localize_validation with:
    input:
        dataset=dataset_files,
        split="results/{dataset}/splits.csv",
        features=validation_features,
        matches="results/{dataset}/matches/{method}-validation.h5",
        pairs="results/{dataset}/pairs/queries.txt",
        db=lambda w: f"results/{w.dataset}/features/{DATASETS[w.dataset]['backbone']}-db.h5",
        model=lambda w: f"results/{w.dataset}/sfm/{DATASETS[w.dataset]['backbone']}",
    output:
        poses="results/{dataset}/{method}/validation/poses.txt",
        log="results/{dataset}/{method}/validation/localization.h5",
    params:
        dataset=dataset_params,
        options=config["localization"],
        splits=["val"],
    log:
        "results/{dataset}/logs/localize-validation-{method}.log",
