# Snakemake -> adaptloc.stages.report_recall; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import report_recall

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    report_recall(recall=i.recall, comparisons=i.comparisons, made=list(i.made), models=p.models, table=o.table,
                  bars=o.bars)
