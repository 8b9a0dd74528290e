# Snakemake -> adaptloc.stages.report_training; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import report_training

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    report_training(dataset=p.dataset, logs={p.labels[str(f)]: f for f in i.logs}, shown=p.shown, split=i.split, before=i.before,
                    after=i.after, features_before=i.features_before, features_after=i.features_after, db=i.db,
                    model=i.model, curves=o.curves, matches=o.matches)
