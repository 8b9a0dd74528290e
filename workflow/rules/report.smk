# Report figures under results/{dataset}/report/ (snakemake --report report.html gathers them).


rule report_recall:
    input:
        recall="results/{dataset}/recall.csv",
        comparisons="results/{dataset}/comparisons.csv",
    output:
        table=report("results/{dataset}/report/recall.md", caption="../report/recall_table.rst", category="Recall"),
        bars=report("results/{dataset}/report/recall.png", caption="../report/recall_bars.rst", category="Recall"),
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
