# Snakemake -> adaptloc.stages.recall_table; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import recall_table

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    recall_table(inputs=list(i), output=o[0])
