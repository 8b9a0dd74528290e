# Snakemake -> adaptloc.stages.online_features; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import online_features

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    online_features(dataset=p.dataset, split=i.split, stream=p.stream, batch=snakemake.wildcards.batch, backbone=p.backbone,
                    options=p.options, device=p.device, models=list(i.models), threads=job_threads(snakemake), output=o[0])
