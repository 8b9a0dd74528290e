# Snakemake -> adaptloc.stages.mapping_pairs; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import mapping_pairs

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    mapping_pairs(dataset=p.dataset, features=i.features, options=p.options, output=o[0])
