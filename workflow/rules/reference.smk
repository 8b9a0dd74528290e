# Reference side: features of the reference images (the learned backbone for the
# localization map, SIFT for the registration map), pairs from the known poses, matching,
# triangulation into fixed-pose models, and the coarse visual words (VW-CORAL, CD-SOS).
# A place of one's own without a COLMAP model (dataset type colmap) is first mapped: SIFT
# features of its reference images, pairs, matches, incremental mapping (sfm/mapped),
# whose poses the stages above then read through the dataset (common.smk: mapped_model).


rule reference_features:
    input:
        reference_features_manifest,
    output:
        "results/{dataset}/features/{backbone}-db.h5",
    params:
        dataset=reference_features_dataset,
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


# Mapping reads the reference manifest by path: manifest() adds the mapped model itself.
# Its SIFT features are features/sift-db.h5 (reference_features_manifest, common.smk).
rule mapping_pairs:
    input:
        dataset="results/{dataset}/manifest/reference.csv",
        features="results/{dataset}/features/sift-db.h5",
    output:
        "results/{dataset}/pairs/mapping.txt",
    params:
        dataset=unposed_dataset_params,
        options=mapping_options("exhaustive_max_images", "num_pairs", "num_words", "seed"),
    log:
        "results/{dataset}/logs/pairs-mapping.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    script:
        "../scripts/mapping_pairs.py"


rule mapping_matches:
    input:
        features="results/{dataset}/features/sift-db.h5",
        pairs="results/{dataset}/pairs/mapping.txt",
    output:
        "results/{dataset}/matches/sift-mapping.h5",
    params:
        max_keypoints=config["mapping"]["max_keypoints"],
        device=config["device"],
    log:
        "results/{dataset}/logs/matches-sift-mapping.log",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/mapping_matches.py"


rule mapping:
    input:
        dataset="results/{dataset}/manifest/reference.csv",
        features="results/{dataset}/features/sift-db.h5",
        matches="results/{dataset}/matches/sift-mapping.h5",
        pairs="results/{dataset}/pairs/mapping.txt",
    output:
        directory("results/{dataset}/sfm/mapped"),
    params:
        dataset=unposed_dataset_params,
        options=mapping_options("min_inliers", "min_num_matches", "init_min_num_inliers", "init_min_tri_angle",
                                "ignore_redundant_points", "seed", "shared_cameras", "refine_given_cameras"),
    log:
        "results/{dataset}/logs/mapping.log",
    threads: 1  # deterministic: see map_images
    resources:
        mem_mb=8000,
        runtime=240,
    script:
        "../scripts/mapping.py"


# A mapped place in the world's frame and metres, where the dataset gives its references'
# positions (datasets.*.positions: a file, or exif): every later stage reads this model.
rule align_model:
    input:
        dataset="results/{dataset}/manifest/reference.csv",
        model=lambda w: unaligned_model(w.dataset),
        positions=positions_file,
    output:
        model=directory("results/{dataset}/sfm/aligned"),
        report="results/{dataset}/report/alignment.csv",
    params:
        dataset=unposed_dataset_params,
        positions=lambda w: DATASETS[w.dataset]["positions"],
        origin=lambda w: DATASETS[w.dataset]["enu_origin"],
        max_error=config["mapping"]["alignment_max_error"],
    log:
        "results/{dataset}/logs/alignment.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/align_model.py"
