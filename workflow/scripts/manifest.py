# Snakemake -> adaptloc.stages.manifest; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import manifest

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    manifest(dataset=p.dataset, part=snakemake.wildcards.part, mode=p.mode, output=o[0])
