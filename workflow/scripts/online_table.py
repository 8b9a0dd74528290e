# Snakemake -> adaptloc.stages.online_table; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import online_table

p, o = snakemake.params, snakemake.output
with log_to_file(snakemake.log[0]):
    online_table(runs=p.runs, pairs=p.pairs, rounds=list(snakemake.input.rounds), made=list(snakemake.input.made),
                 thresholds=p.thresholds, table=o.table, comparisons=o.comparisons, markdown=o.markdown)
