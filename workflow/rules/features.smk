# Reference-side features: the learned backbone (localization map) and SIFT (registration map).


rule reference_features:
    input:
        manifest("reference"),
    output:
        "results/{dataset}/features/{backbone}-db.h5",
    params:
        dataset=dataset_params,
        options=lambda w: config["backbones"][w.backbone],
        device=config["device"],
    log:
        "results/{dataset}/logs/features-{backbone}-db.log",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=120,
    script:
        "../scripts/reference_features.py"
