# Snakemake -> adaptloc.stages.online_rounds; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import online_rounds

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    online_rounds(stream=p.stream, acceptance=list(i.acceptance), logs=list(i.logs), models=list(i.models), errors=i.errors,
                  thresholds=p.thresholds, output=o[0])
