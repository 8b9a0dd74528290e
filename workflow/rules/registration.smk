# Registration of the few-shot target images against the SIFT model (kept with enough
# inliers, and where the learned features support the pose), and the training
# correspondences they give.


rule registration_features:
    input:
        dataset=manifest("queries"),
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/features/sift-registration.h5",
    params:
        dataset=dataset_params,
        options=canonical(config["backbones"]["sift"] | {"peak_threshold": config["registration"]["sift_peak_threshold"]}),
    log:
        "results/{dataset}/logs/features-sift-registration.log",
    threads: 2
    resources:
        mem_mb=2000,
        runtime=30,
    script:
        "../scripts/registration_features.py"


rule registration_matches:
    input:
        queries="results/{dataset}/features/sift-registration.h5",
        db="results/{dataset}/features/sift-db.h5",
        model="results/{dataset}/sfm/sift",
        pairs="results/{dataset}/pairs/queries.txt",
    output:
        "results/{dataset}/matches/sift-registration.h5",
    params:
        num_pairs=config["registration"]["num_pairs"],
        map_keypoints_only=config["registration"]["map_keypoints_only"],
    log:
        "results/{dataset}/logs/matches-sift-registration.log",
    threads: 2
    resources:
        mem_mb=2000,
        runtime=30,
    script:
        "../scripts/registration_matches.py"


# The second registration check: the few-shot images' pretrained learned features
# matched to their retrieved reference images, as test queries are.
rule registration_learned_matches:
    input:
        queries="results/{dataset}/features/pretrained-queries.h5",
        db=learned_db_features,
        model=learned_map,
        pairs="results/{dataset}/pairs/queries.txt",
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/matches/pretrained-registration.h5",
    params:
        num_pairs=config["localization"]["num_pairs"],
        min_similarity=config["matching"]["min_similarity"],
        # Every keypoint, whatever matching.map_keypoints_only and query_max_keypoints say: the
        # learned check's support threshold is counted that way, and its decisions fix the training set.
        map_keypoints_only=False,
        max_keypoints=None,
        matcher=config["matching"]["method"],
        device=config["device"],
        splits=["train", "val"],
        method="pretrained",
    log:
        "results/{dataset}/logs/matches-pretrained-registration.log",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/query_matches.py"


rule registration:
    input:
        dataset=manifest("queries"),
        split="results/{dataset}/splits.csv",
        features="results/{dataset}/features/sift-registration.h5",
        matches="results/{dataset}/matches/sift-registration.h5",
        pairs="results/{dataset}/pairs/queries.txt",
        model="results/{dataset}/sfm/sift",
        learned_features="results/{dataset}/features/pretrained-queries.h5",
        learned_matches="results/{dataset}/matches/pretrained-registration.h5",
        learned_model=learned_map,
    output:
        "results/{dataset}/registration/{condition}.h5",
    params:
        dataset=dataset_params,
        options=canonical(config["registration"]),
        learned_pairs=config["localization"]["num_pairs"],
    log:
        "results/{dataset}/logs/registration-{condition}.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/registration.py"


rule correspondences:
    input:
        dataset=manifest("reference", "queries"),
        registration="results/{dataset}/registration/{condition}.h5",
        model=learned_map,
        features=learned_db_features,
        vocabulary=vocabulary_file,
    output:
        "results/{dataset}/correspondences/{condition}.h5",
    params:
        dataset=dataset_params,
        options=canonical(config["correspondences"]),
        min_train_images=config["registration"]["min_train_images"],
    log:
        "results/{dataset}/logs/correspondences-{condition}.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/correspondences.py"
