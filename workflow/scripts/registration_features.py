# Snakemake -> adaptloc.stages.registration_features; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import registration_features

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    registration_features(dataset=p.dataset, split=i.split, options=p.options, threads=job_threads(snakemake), output=o[0])
