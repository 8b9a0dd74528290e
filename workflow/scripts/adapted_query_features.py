# Snakemake -> adaptloc.stages.adapted_query_features; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import adapted_query_features

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    adapted_query_features(dataset=p.dataset, split=i.split, splits=p.splits, backbone=p.backbone, options=p.options,
                           device=p.device, models=list(i.models), method=snakemake.wildcards.trained, threads=job_threads(snakemake),
                           shard=snakemake.wildcards.get("shard"), output=o[0])
