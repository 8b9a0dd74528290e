# Report figures under results/{dataset}/report/ (snakemake --report report.html gathers them).


rule report_recall:
    input:
        recall="results/{dataset}/recall.csv",
        comparisons="results/{dataset}/comparisons.csv",
        made=report_made,
        models=lambda w: list(main_models(w)),
    output:
        table=report("results/{dataset}/report/recall.md", caption="../report/recall_table.rst", category="Recall"),
        bars=report("results/{dataset}/report/recall.png", caption="../report/recall_bars.rst", category="Recall"),
    params:
        models=lambda w: canonical(main_models(w)),
    log:
        "results/{dataset}/logs/report-recall.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/report_recall.py"


rule report_training:
    input:
        logs=lambda w: list(training_logs(w)),
        dataset=manifest("reference", "queries"),
        split="results/{dataset}/splits.csv",
        before="results/{dataset}/pretrained/localization.h5",
        after=f"results/{{dataset}}/{SHOWN}/localization.h5",
        features_before="results/{dataset}/features/pretrained-queries.h5",
        features_after=f"results/{{dataset}}/features/{SHOWN}-queries.h5",
        db=learned_db_features,
        model=learned_map,
    output:
        curves=report("results/{dataset}/report/training_curves.png", caption="../report/training_curves.rst", category="Training"),
        matches=report("results/{dataset}/report/matches.png", caption="../report/matches.rst", category="Qualitative"),
    params:
        dataset=dataset_params,
        labels=lambda w: canonical(training_logs(w)),
        shown=SHOWN,
    log:
        "results/{dataset}/logs/report-training.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/report_training.py"


# Without ground truth: each method's PnP inliers per test query and how many pass the
# registration's check, so a user sees whether adaptation helped (a place of one's own).
rule report_inliers:
    input:
        logs=lambda w: [f"results/{w.dataset}/{m}/localization.h5" for m in MAIN_METHODS],
        dataset=manifest("reference", "queries"),
        split="results/{dataset}/splits.csv",
    output:
        table="results/{dataset}/report/inliers.csv",
        markdown=report("results/{dataset}/report/inliers.md", caption="../report/inliers.rst", category="Inliers"),
        figure=report("results/{dataset}/report/inliers.png", caption="../report/inliers.rst", category="Inliers"),
    params:
        dataset=dataset_params,
        labels=list(MAIN_METHODS),
        min_inliers=config["registration"]["min_inliers"],
    log:
        "results/{dataset}/logs/report-inliers.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/report_inliers.py"
