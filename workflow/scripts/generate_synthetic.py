# Snakemake -> adaptloc.stages.generate_dataset; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import generate_dataset

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    generate_dataset(options=p.options, threads=job_threads(snakemake), output=o[0])
