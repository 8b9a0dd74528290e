# Snakemake -> adaptloc.stages.query_features; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import query_features

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    query_features(dataset=p.dataset, split=i.split, backbone=p.backbone, options=p.options, device=p.device,
                   threads=job_threads(snakemake), shard=snakemake.wildcards.get("shard"), output=o[0])
