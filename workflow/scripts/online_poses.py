# Snakemake -> adaptloc.stages.online_poses; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import online_poses

with log_to_file(snakemake.log[0]):
    online_poses(parts=list(snakemake.input), output=snakemake.output[0])
