# Snakemake -> adaptloc.stages.conditions_table; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import conditions_table

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    conditions_table(seeds=i.seeds, comparisons=i.comparisons, models=p.models, conditions=p.conditions, made=list(i.made),
                     table=o.table, markdown=o.markdown, figure=o.figure)
