# Snakemake -> adaptloc.stages.evaluate; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import evaluate

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    evaluate(dataset=p.dataset, method=p.method, split=i.split, splits=p.splits, conditions=p.conditions, poses=i.poses,
             thresholds=p.thresholds, recall=o.recall, errors=o.errors)
