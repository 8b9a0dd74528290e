# Snakemake -> adaptloc.stages.comparisons; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import comparisons

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    comparisons(errors=p.errors, pairs=p.pairs, thresholds=p.thresholds, made=list(i.made), table=o.table,
                markdown=o.markdown)
