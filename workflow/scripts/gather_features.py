# Snakemake -> adaptloc.stages.gather_features; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import gather_features

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    gather_features(parts=list(i), output=o[0])
