# Recall per method and condition, and the aggregate table over all methods.


rule evaluate:
    input:
        dataset=manifest("queries"),
        split="results/{dataset}/splits.csv",
        poses="results/{dataset}/{method}/poses.txt",
    output:
        recall="results/{dataset}/{method}/recall.csv",
        errors="results/{dataset}/{method}/errors.csv",
    params:
        dataset=dataset_params,
        thresholds=config["evaluation"]["thresholds"],
        splits=["test"],
    log:
        "results/{dataset}/logs/evaluate-{method}.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/evaluate.py"


use rule evaluate as evaluate_validation with:
    input:
        dataset=manifest("queries"),
        split="results/{dataset}/splits.csv",
        poses="results/{dataset}/{method}/validation/poses.txt",
    output:
        recall="results/{dataset}/{method}/validation/recall.csv",
        errors="results/{dataset}/{method}/validation/errors.csv",
    params:
        dataset=dataset_params,
        thresholds=config["evaluation"]["thresholds"],
        splits=["val"],
    log:
        "results/{dataset}/logs/evaluate-validation-{method}.log",


# Recall of every method's validation localization (method choices are made on it).
rule validation_table:
    input:
        lambda w: [f"results/{w.dataset}/{m}/validation/recall.csv" for m in MAIN_METHODS],
    output:
        "results/{dataset}/validation.csv",
    log:
        "results/{dataset}/logs/validation.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/recall_table.py"


rule recall_table:
    input:
        lambda w: [f"results/{w.dataset}/{m}/recall.csv" for m in MAIN_METHODS],
    output:
        report("results/{dataset}/recall.csv", caption="../report/recall_csv.rst", category="Recall"),
    log:
        "results/{dataset}/logs/recall.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/recall_table.py"


rule sweep_table:
    input:
        lambda w: [path for path, _ in sweep_inputs(w)],
    output:
        table=report("results/{dataset}/{sweep}.csv", caption="../report/sweep.rst", category="Sweeps"),
        markdown=report("results/{dataset}/report/{sweep}.md", caption="../report/sweep.rst", category="Sweeps"),
    params:
        columns=sweep_columns,
    log:
        "results/{dataset}/logs/sweep-{sweep}.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/sweep_table.py"
