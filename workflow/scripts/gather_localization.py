# Snakemake -> adaptloc.stages.gather_localization; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import gather_localization

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    gather_localization(poses_parts=list(i.poses), log_parts=list(i.logs), poses=o.poses, log=o.log)
