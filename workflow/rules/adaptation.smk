# Loss statistics under the starting network (for 'auto' weights; one file per set of
# options they depend on, named after the first method using it) and adaptation per
# method and target condition. A method's weights are its rule's params: changing one
# reruns only that method's chain.


rule loss_statistics:
    input:
        unpack(statistics_inputs),
    output:
        "results/{dataset}/adaptation/loss_statistics/{statistics}/{condition}.csv",
    params:
        dataset=dataset_params,
        backbone=learned_backbone,
        backbone_options=learned_backbone_options,
        options=lambda w: canonical(STATISTICS[w.dataset][w.statistics]),
        device=config["device"],
    log:
        "results/{dataset}/logs/loss_statistics-{statistics}-{condition}.log",
    # One thread: on two, the gradient sums of a step come out in a different order from
    # run to run (≤ 1e-7, amplified by training); on one the same inputs give the same
    # network, and Snakemake runs two trainings side by side instead.
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/loss_statistics.py"


rule adapt:
    input:
        unpack(adaptation_inputs),
    output:
        model="results/{dataset}/adaptation/{trained}/{condition}/model.pt",
        log=report("results/{dataset}/adaptation/{trained}/{condition}/training_log.csv", caption="../report/training_log.rst", category="Training"),
    params:
        dataset=dataset_params,
        backbone=learned_backbone,
        backbone_options=learned_backbone_options,
        method=lambda w: canonical(SPECS[w.dataset][w.trained].param()),
        device=config["device"],
    log:
        "results/{dataset}/logs/adapt-{trained}-{condition}.log",
    threads: 1  # bitwise reproducible training (see loss_statistics)
    resources:
        mem_mb=8000,
        runtime=240,
    script:
        "../scripts/adapt.py"
