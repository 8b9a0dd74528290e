# Snakemake -> adaptloc.stages.reference_features; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import reference_features

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    reference_features(dataset=p.dataset, backbone=snakemake.wildcards.backbone, options=p.options, device=p.device,
                       threads=job_threads(snakemake), shard=snakemake.wildcards.get("shard"), output=o[0])
