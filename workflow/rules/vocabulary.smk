# Coarse visual words of the learned reference descriptors (VW-CORAL, CD-SOS).


rule vocabulary:
    input:
        features="results/{dataset}/features/{backbone}-db.h5",
    output:
        "results/{dataset}/vocabulary/{backbone}.h5",
    params:
        options=config["vocabulary"],
    log:
        "results/{dataset}/logs/vocabulary-{backbone}.log",
    threads: 2
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/vocabulary.py"
