# Snakemake -> adaptloc.stages.reference_pairs; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import reference_pairs

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    reference_pairs(dataset=p.dataset, options=p.options, output=o[0])
