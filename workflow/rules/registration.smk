# Query-side inputs shared by every method (retrieval from the starting network), and the
# registration of the few-shot target images against the SIFT model.


rule pretrained_query_features:
    input:
        dataset=dataset_files,
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/features/pretrained-queries.h5",
    params:
        dataset=dataset_params,
        backbone=lambda w: DATASETS[w.dataset]["backbone"],
        options=lambda w: config["backbones"][DATASETS[w.dataset]["backbone"]],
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
        db=lambda w: f"results/{w.dataset}/features/{DATASETS[w.dataset]['backbone']}-db.h5",
        queries="results/{dataset}/features/pretrained-queries.h5",
        vocabulary=lambda w: f"results/{w.dataset}/vocabulary/{DATASETS[w.dataset]['backbone']}.h5",
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/pairs/queries.txt",
    params:
        dataset=dataset_params,
        options=config["retrieval"],
    log:
        "results/{dataset}/logs/pairs-queries.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/retrieval_pairs.py"


rule registration_features:
    input:
        dataset=dataset_files,
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/features/sift-registration.h5",
    params:
        dataset=dataset_params,
        options=config["backbones"]["sift"] | {"peak_threshold": config["registration"]["sift_peak_threshold"]},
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
        pairs="results/{dataset}/pairs/queries.txt",
    output:
        "results/{dataset}/matches/sift-registration.h5",
    params:
        num_pairs=config["registration"]["num_pairs"],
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
        db=lambda w: f"results/{w.dataset}/features/{DATASETS[w.dataset]['backbone']}-db.h5",
        pairs="results/{dataset}/pairs/queries.txt",
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/matches/pretrained-registration.h5",
    params:
        num_pairs=config["localization"]["num_pairs"],
        min_similarity=config["matching"]["min_similarity"],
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
        dataset=dataset_files,
        split="results/{dataset}/splits.csv",
        features="results/{dataset}/features/sift-registration.h5",
        matches="results/{dataset}/matches/sift-registration.h5",
        pairs="results/{dataset}/pairs/queries.txt",
        model="results/{dataset}/sfm/sift",
        learned_features="results/{dataset}/features/pretrained-queries.h5",
        learned_matches="results/{dataset}/matches/pretrained-registration.h5",
        learned_model=lambda w: f"results/{w.dataset}/sfm/{DATASETS[w.dataset]['backbone']}",
    output:
        "results/{dataset}/registration/{condition}.h5",
    params:
        dataset=dataset_params,
        options=config["registration"],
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
        dataset=dataset_files,
        registration="results/{dataset}/registration/{condition}.h5",
        model=lambda w: f"results/{w.dataset}/sfm/{DATASETS[w.dataset]['backbone']}",
        features=lambda w: f"results/{w.dataset}/features/{DATASETS[w.dataset]['backbone']}-db.h5",
        vocabulary=lambda w: f"results/{w.dataset}/vocabulary/{DATASETS[w.dataset]['backbone']}.h5",
    output:
        "results/{dataset}/correspondences/{condition}.h5",
    params:
        dataset=dataset_params,
        options=config["correspondences"],
        min_train_images=config["registration"]["min_train_images"],
    log:
        "results/{dataset}/logs/correspondences-{condition}.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/correspondences.py"
