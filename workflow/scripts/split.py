# Snakemake -> adaptloc.stages.split; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import split

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    split(dataset=p.dataset, options=p.split, output=o[0])
