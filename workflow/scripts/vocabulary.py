# Snakemake -> adaptloc.stages.vocabulary; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import vocabulary

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    vocabulary(features=i.features, backbone=snakemake.wildcards.backbone, options=p.options, threads=job_threads(snakemake),
               output=o[0])
