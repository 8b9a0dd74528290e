# Online adaptation from the query stream (adaptloc.online; docs/design.md, "Online
# adaptation"). Per stream, round r: the round's queries localized with the networks kept
# after round r − 1 (features, matches, localization: the query chain), the acceptance rule
# and the accepted images' pseudo-label correspondences, then one update per target
# condition on every round so far. 'after': every test query with the final networks.
# Its own target, results/{dataset}/online.csv.


rule online_features:
    input:
        dataset=manifest("queries"),
        split="results/{dataset}/splits.csv",
        models=batch_models,
    output:
        "results/{dataset}/online/{stream}/{batch}/features.h5",
    params:
        dataset=dataset_params,
        stream=stream_param(*NAMES),
        backbone=learned_backbone,
        options=learned_backbone_options,
        device=config["device"],
    log:
        "results/{dataset}/logs/online-{stream}-{batch}-features.log",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/online_features.py"


rule online_matches:
    input:
        queries="results/{dataset}/online/{stream}/{batch}/features.h5",
        db=learned_db_features,
        model=learned_map,
        pairs="results/{dataset}/pairs/queries.txt",
        split="results/{dataset}/splits.csv",
    output:
        "results/{dataset}/online/{stream}/{batch}/matches.h5",
    params:
        dataset=dataset_params,
        stream=stream_param(*NAMES),
        num_pairs=config["localization"]["num_pairs"],
        min_similarity=config["matching"]["min_similarity"],
        map_keypoints_only=config["matching"]["map_keypoints_only"],
        max_keypoints=config["matching"]["query_max_keypoints"],
        matcher=config["matching"]["method"],
        device=config["device"],
    log:
        "results/{dataset}/logs/online-{stream}-{batch}-matches.log",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/online_matches.py"


rule online_localize:
    input:
        dataset=manifest("reference", "queries"),
        split="results/{dataset}/splits.csv",
        features="results/{dataset}/online/{stream}/{batch}/features.h5",
        matches="results/{dataset}/online/{stream}/{batch}/matches.h5",
        pairs="results/{dataset}/pairs/queries.txt",
        db=learned_db_features,
        model=learned_map,
    output:
        poses="results/{dataset}/online/{stream}/{batch}/poses.txt",
        log="results/{dataset}/online/{stream}/{batch}/localization.h5",
    params:
        dataset=dataset_params,
        stream=stream_param(*NAMES),
        options=canonical(config["localization"]),
    log:
        "results/{dataset}/logs/online-{stream}-{batch}-localize.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/online_localize.py"


rule online_labels:
    input:
        dataset=manifest("reference", "queries"),
        split="results/{dataset}/splits.csv",
        features="results/{dataset}/online/{stream}/round{round}/features.h5",
        matches="results/{dataset}/online/{stream}/round{round}/matches.h5",
        poses="results/{dataset}/online/{stream}/round{round}/poses.txt",
        localization="results/{dataset}/online/{stream}/round{round}/localization.h5",
        pairs="results/{dataset}/pairs/queries.txt",
        model=learned_map,
        db=learned_db_features,
        vocabulary=vocabulary_file,
        followed=lambda w: followed_acceptance(w) if STREAMS[w.dataset][w.stream].accept == "rule" else [],
        fewshot=fewshot_labels,
    output:
        acceptance="results/{dataset}/online/{stream}/round{round}/{condition}/acceptance.csv",
        correspondences="results/{dataset}/online/{stream}/round{round}/{condition}/correspondences.h5",
    params:
        dataset=dataset_params,
        stream=stream_param(*NAMES, "min_inliers", "half_min_inliers", "agreement", "pseudo_validation", "labels",
                            "validation", "accept", "follows"),
        num_pairs=config["localization"]["num_pairs"],
        ransac_max_error=config["localization"]["ransac_max_error"],
        options=canonical(config["correspondences"]),
    log:
        "results/{dataset}/logs/online-{stream}-round{round}-{condition}-labels.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/online_labels.py"


rule online_adapt:
    input:
        unpack(keep_files),  # the map and the pairs a keep rule that localizes reads
        dataset=manifest("queries"),
        previous=previous_model,
        rounds=replayed_labels,
        fewshot=fewshot_labels,
        split=fewshot_split,
        statistics=stream_statistics,
        features=learned_db_features,
        followed=lambda w: followed_update(w) if STREAMS[w.dataset][w.stream].accept == "none" else [],
    output:
        model="results/{dataset}/online/{stream}/round{round}/{condition}/model.pt",
        log="results/{dataset}/online/{stream}/round{round}/{condition}/training_log.csv",
    params:
        dataset=dataset_params,
        stream=stream_param("seed", "steps", "accept", "fewshot_share", "follows", "keep"),
        judge=keep_judge,
        backbone=learned_backbone,
        backbone_options=learned_backbone_options,
        method=lambda w: canonical(SPECS[w.dataset][STREAMS[w.dataset][w.stream].method].param()),
        fewshot_shots=fewshot_shots,
        device=config["device"],
    log:
        "results/{dataset}/logs/online-{stream}-round{round}-{condition}-adapt.log",
    threads: 1  # bitwise reproducible training (see loss_statistics)
    resources:
        mem_mb=8000,
        runtime=120,
    script:
        "../scripts/online_adapt.py"


rule online_poses:
    input:
        lambda w: [f"results/{w.dataset}/online/{w.stream}/round{r}/poses.txt" for r in range(1, ONLINE["rounds"] + 1)],
    output:
        "results/{dataset}/online/{stream}/poses.txt",
    log:
        "results/{dataset}/logs/online-{stream}-poses.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/online_poses.py"


# Scored on arrival (the target conditions' test queries, each with the pose it got when
# it arrived) and, labelled as such, after the stream (every test query, final networks).
use rule evaluate as evaluate_online with:
    input:
        dataset=manifest("queries"),
        split="results/{dataset}/splits.csv",
        poses="results/{dataset}/online/{stream}/poses.txt",
    output:
        recall="results/{dataset}/online/{stream}/recall.csv",
        errors="results/{dataset}/online/{stream}/errors.csv",
    params:
        dataset=dataset_params,
        thresholds=config["evaluation"]["thresholds"],
        splits=["test"],
        conditions=lambda w: DATASETS[w.dataset]["target_conditions"],
        method=lambda w: w.stream,
    log:
        "results/{dataset}/logs/evaluate-online-{stream}.log",


use rule evaluate as evaluate_online_after with:
    input:
        dataset=manifest("queries"),
        split="results/{dataset}/splits.csv",
        poses="results/{dataset}/online/{stream}/after/poses.txt",
    output:
        recall="results/{dataset}/online/{stream}/after/recall.csv",
        errors="results/{dataset}/online/{stream}/after/errors.csv",
    params:
        dataset=dataset_params,
        thresholds=config["evaluation"]["thresholds"],
        splits=["test"],
        conditions=None,
        method=lambda w: f"{w.stream} after",
    log:
        "results/{dataset}/logs/evaluate-online-{stream}-after.log",


rule online_rounds:
    input:
        acceptance=lambda w: stream_rounds(w, "acceptance.csv"),
        logs=lambda w: stream_rounds(w, "training_log.csv"),
        models=lambda w: stream_rounds(w, "model.pt"),
        errors="results/{dataset}/online/{stream}/errors.csv",
    output:
        report("results/{dataset}/online/{stream}/rounds.csv", caption="../report/online_rounds.rst", category="Online"),
    params:
        stream=stream_param(),
        thresholds=config["evaluation"]["thresholds"],
    log:
        "results/{dataset}/logs/online-{stream}-rounds.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/online_rounds.py"


rule online_table:
    input:
        runs=lambda w: [r[k] for r in online_runs(w) for k in ("recall", "errors")],
        rounds=lambda w: [f"results/{w.dataset}/online/{s}/rounds.csv" for s in STREAMS[w.dataset]],
        made=online_made,
    output:
        table=report("results/{dataset}/online.csv", caption="../report/online.rst", category="Online"),
        comparisons="results/{dataset}/online_comparisons.csv",
        markdown=report("results/{dataset}/report/online.md", caption="../report/online.rst", category="Online"),
    params:
        runs=online_runs,
        pairs=online_pairs,
        thresholds=config["evaluation"]["thresholds"],
    log:
        "results/{dataset}/logs/online.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/online_table.py"
