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
        conditions=None,
        method=lambda w: w.method,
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
        conditions=None,
        method=lambda w: w.method,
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


# Paired comparisons over the same test queries: each method against the starting network,
# ours against finetune (adaptloc.comparison); comparisons_seeds pairs by query and seed.
rule comparisons:
    input:
        flat(comparison_errors),
        made=lambda w: errors_made(w, comparison_errors),
    output:
        table=report("results/{dataset}/comparisons.csv", caption="../report/comparisons.rst", category="Recall"),
        markdown="results/{dataset}/report/comparisons.md",
    params:
        errors=lambda w: canonical(comparison_errors(w)),
        pairs=COMPARED,
        thresholds=config["evaluation"]["thresholds"],
    log:
        "results/{dataset}/logs/comparisons.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/comparisons.py"


use rule comparisons as comparisons_seeds with:
    input:
        flat(seeds_comparison_errors),
        made=lambda w: errors_made(w, seeds_comparison_errors),
    output:
        table=report("results/{dataset}/seeds_comparisons.csv", caption="../report/comparisons.rst", category="Sweeps"),
        markdown="results/{dataset}/report/seeds_comparisons.md",
    params:
        errors=lambda w: canonical(seeds_comparison_errors(w)),
        pairs=COMPARED,
        thresholds=config["evaluation"]["thresholds"],
    log:
        "results/{dataset}/logs/comparisons-seeds.log",


rule sweep_table:
    input:
        recall=lambda w: [path for path, _ in sweep_inputs(w)],
        made=sweep_made,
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


# The paper's per-condition table: every main method per target condition, each condition
# its own adapted models, over the seeds sweep's training seeds (adaptloc.per_condition).
rule conditions_table:
    input:
        seeds="results/{dataset}/seeds.csv",
        comparisons="results/{dataset}/seeds_comparisons.csv",
        models=lambda w: list(seed_models(w)),
        made=lambda w: errors_made(w, seeds_comparison_errors),
    output:
        table=report("results/{dataset}/conditions.csv", caption="../report/conditions.rst", category="Conditions"),
        markdown=report("results/{dataset}/report/conditions.md", caption="../report/conditions.rst", category="Conditions"),
        figure=report("results/{dataset}/report/conditions.png", caption="../report/conditions.rst", category="Conditions"),
    params:
        models=lambda w: canonical(seed_models(w)),
        conditions=lambda w: DATASETS[w.dataset]["target_conditions"],
    log:
        "results/{dataset}/logs/conditions.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/conditions_table.py"
