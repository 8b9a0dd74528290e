# Snakemake -> adaptloc.stages.sweep_table; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import sweep_table

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    sweep_table(inputs=list(i.recall), columns=[p.columns[str(f)] for f in i.recall], made=list(i.made),
                sweep=snakemake.wildcards.sweep, table=o.table, markdown=o.markdown)
