# Snakemake -> adaptloc.stages.reference_matches; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import reference_matches

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    reference_matches(features=i.features, pairs=i.pairs, backbone=snakemake.wildcards.backbone,
                      min_similarity=p.min_similarity, device=p.device, threads=job_threads(snakemake),
                      shard=snakemake.wildcards.get("shard"), output=o[0])
