# Snakemake -> adaptloc.stages.gather_matches; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import gather_matches

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    gather_matches(parts=list(i), output=o[0])
