# Query side. Shared by registration and every method: the starting network's features of
# every query and retrieval. Per method: features (pretrained shares the starting
# network's), matching to the retrieved reference images, localization against the fixed
# map; then the validation images through the same stages.


rule pretrained_query_features:
    input:
        dataset=manifest("queries"),
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/features/pretrained-queries.h5",
    params:
        dataset=dataset_params,
        backbone=learned_backbone,
        options=learned_backbone_options,
        device=config["device"],
    log:
        "results/{dataset}/logs/features-pretrained-queries.log",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/query_features.py"


rule retrieval_pairs:
    input:
        db=learned_db_features,
        queries="results/{dataset}/features/pretrained-queries.h5",
        vocabulary=vocabulary_file,
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/pairs/queries.txt",
    params:
        dataset=dataset_params,
        options=canonical(config["retrieval"]),
    log:
        "results/{dataset}/logs/pairs-queries.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/retrieval_pairs.py"


rule adapted_query_features:
    input:
        dataset=manifest("queries"),
        split="results/{dataset}/splits.csv",
        models=lambda w: [f"results/{w.dataset}/adaptation/{w.trained}/{c}/model.pt" for c in DATASETS[w.dataset]["target_conditions"]],
    output:
        "results/{dataset}/features/{trained}-queries.h5",
    params:
        dataset=dataset_params,
        backbone=learned_backbone,
        options=learned_backbone_options,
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
        db=learned_db_features,
        model=learned_map,
        pairs="results/{dataset}/pairs/queries.txt",
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/matches/{method}-queries.h5",
    params:
        num_pairs=config["localization"]["num_pairs"],
        min_similarity=config["matching"]["min_similarity"],
        map_keypoints_only=config["matching"]["map_keypoints_only"],
        max_keypoints=config["matching"]["query_max_keypoints"],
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
        dataset=manifest("reference", "queries"),
        split="results/{dataset}/splits.csv",
        features=query_features,
        matches="results/{dataset}/matches/{method}-queries.h5",
        pairs="results/{dataset}/pairs/queries.txt",
        db=learned_db_features,
        model=learned_map,
    output:
        poses="results/{dataset}/{method}/poses.txt",
        log="results/{dataset}/{method}/localization.h5",
    params:
        dataset=dataset_params,
        options=canonical(config["localization"]),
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
        backbone=learned_backbone,
        options=learned_backbone_options,
        device=config["device"],
        splits=["val"],
    log:
        "results/{dataset}/logs/features-{trained}-validation.log",


use rule query_matches as validation_matches with:
    input:
        queries=validation_features,
        db=learned_db_features,
        model=learned_map,
        pairs="results/{dataset}/pairs/queries.txt",
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/matches/{method}-validation.h5",
    params:
        num_pairs=config["localization"]["num_pairs"],
        min_similarity=config["matching"]["min_similarity"],
        map_keypoints_only=config["matching"]["map_keypoints_only"],
        max_keypoints=config["matching"]["query_max_keypoints"],
        matcher=config["matching"]["method"],
        device=config["device"],
        splits=["val"],
        method=lambda w: w.method,
    log:
        "results/{dataset}/logs/matches-{method}-validation.log",


use rule localize as localize_validation with:
    input:
        dataset=manifest("reference", "queries"),
        split="results/{dataset}/splits.csv",
        features=validation_features,
        matches="results/{dataset}/matches/{method}-validation.h5",
        pairs="results/{dataset}/pairs/queries.txt",
        db=learned_db_features,
        model=learned_map,
    output:
        poses="results/{dataset}/{method}/validation/poses.txt",
        log="results/{dataset}/{method}/validation/localization.h5",
    params:
        dataset=dataset_params,
        options=canonical(config["localization"]),
        splits=["val"],
    log:
        "results/{dataset}/logs/localize-validation-{method}.log",
