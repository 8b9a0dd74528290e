# Sharding (config `shards` > 1, for a cluster): extraction, matching and localization run
# as `shards` jobs, each on a contiguous chunk of its images, pairs or queries, into
# temporary shard files; a gather job joins them into the file one job would write, byte
# for byte (adaptloc.shards). With `shards: 1` none of this exists and each stage is one job.


if SHARDS > 1:

    use rule reference_features as reference_features_shard with:
        output:
            temp("results/{dataset}/shards/{backbone}-db/{shard}.h5"),
        log:
            "results/{dataset}/logs/shards/features-{backbone}-db-{shard}.log",

    use rule pretrained_query_features as pretrained_query_features_shard with:
        output:
            temp("results/{dataset}/shards/pretrained-queries/{shard}.h5"),
        log:
            "results/{dataset}/logs/shards/features-pretrained-queries-{shard}.log",

    use rule adapted_query_features as adapted_query_features_shard with:
        output:
            temp("results/{dataset}/shards/{trained}-queries/{shard}.h5"),
        log:
            "results/{dataset}/logs/shards/features-{trained}-queries-{shard}.log",

    use rule reference_matches as reference_matches_shard with:
        output:
            temp("results/{dataset}/shards/matches-{backbone}-db/{shard}.h5"),
        log:
            "results/{dataset}/logs/shards/matches-{backbone}-db-{shard}.log",

    use rule registration_matches as registration_matches_shard with:
        output:
            temp("results/{dataset}/shards/matches-sift-registration/{shard}.h5"),
        log:
            "results/{dataset}/logs/shards/matches-sift-registration-{shard}.log",

    use rule query_matches as query_matches_shard with:
        output:
            temp("results/{dataset}/shards/matches-{method}-queries/{shard}.h5"),
        log:
            "results/{dataset}/logs/shards/matches-{method}-queries-{shard}.log",

    use rule localize as localize_shard with:
        output:
            poses=temp("results/{dataset}/shards/{method}-localization/{shard}.txt"),
            log=temp("results/{dataset}/shards/{method}-localization/{shard}.h5"),
        log:
            "results/{dataset}/logs/shards/localize-{method}-{shard}.log",

    # The gathers. Each writes the unsharded rule's output, so it takes precedence.
    ruleorder: gather_reference_features > reference_features
    ruleorder: gather_pretrained_query_features > pretrained_query_features
    ruleorder: gather_adapted_query_features > adapted_query_features
    ruleorder: gather_reference_matches > reference_matches
    ruleorder: gather_registration_matches > registration_matches
    ruleorder: gather_query_matches > query_matches
    ruleorder: gather_localize > localize
    # A gather copies its shards into one file: on a cluster it runs in the Snakemake
    # process (the shared file system is there) instead of waiting in the queue.
    localrules:
        gather_reference_features,
        gather_pretrained_query_features,
        gather_adapted_query_features,
        gather_reference_matches,
        gather_registration_matches,
        gather_query_matches,
        gather_localize,

    _FEATURES = {
        "reference_features": ("results/{dataset}/features/{backbone}-db.h5", "results/{dataset}/shards/{backbone}-db/{shard}.h5"),
        "pretrained_query_features": ("results/{dataset}/features/pretrained-queries.h5", "results/{dataset}/shards/pretrained-queries/{shard}.h5"),
        "adapted_query_features": ("results/{dataset}/features/{trained}-queries.h5", "results/{dataset}/shards/{trained}-queries/{shard}.h5"),
    }
    _MATCHES = {
        "reference_matches": ("results/{dataset}/matches/{backbone}-db.h5", "results/{dataset}/shards/matches-{backbone}-db/{shard}.h5"),
        "registration_matches": ("results/{dataset}/matches/sift-registration.h5", "results/{dataset}/shards/matches-sift-registration/{shard}.h5"),
        "query_matches": ("results/{dataset}/matches/{method}-queries.h5", "results/{dataset}/shards/matches-{method}-queries/{shard}.h5"),
    }
    # `script:` is read when a job runs, after the loop: one loop per script.
    for _name, (_output, _parts) in _FEATURES.items():

        rule:
            name:
                f"gather_{_name}"
            input:
                shard_files(_parts),
            output:
                _output,
            log:
                _output.replace("results/{dataset}/", "results/{dataset}/logs/gather/").replace(".h5", ".log"),
            threads: 1
            resources:
                mem_mb=2000,
                runtime=30,
            script:
                "../scripts/gather_features.py"

    for _name, (_output, _parts) in _MATCHES.items():

        rule:
            name:
                f"gather_{_name}"
            input:
                shard_files(_parts),
            output:
                _output,
            log:
                _output.replace("results/{dataset}/", "results/{dataset}/logs/gather/").replace(".h5", ".log"),
            threads: 1
            resources:
                mem_mb=2000,
                runtime=30,
            script:
                "../scripts/gather_matches.py"

    rule gather_localize:
        input:
            poses=shard_files("results/{dataset}/shards/{method}-localization/{shard}.txt"),
            logs=shard_files("results/{dataset}/shards/{method}-localization/{shard}.h5"),
        output:
            poses="results/{dataset}/{method}/poses.txt",
            log="results/{dataset}/{method}/localization.h5",
        log:
            "results/{dataset}/logs/gather/localize-{method}.log",
        threads: 1
        resources:
            mem_mb=2000,
            runtime=30,
        script:
            "../scripts/gather_localization.py"
