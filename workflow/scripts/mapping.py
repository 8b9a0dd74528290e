# Snakemake -> adaptloc.stages.mapping; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import mapping

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    mapping(dataset=p.dataset, features=i.features, matches=i.matches, pairs=i.pairs, options=p.options, output=o[0])
