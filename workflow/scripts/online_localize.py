# Snakemake -> adaptloc.stages.online_localize; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import online_localize

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    online_localize(dataset=p.dataset, split=i.split, stream=p.stream, batch=snakemake.wildcards.batch, features=i.features,
                    matches=i.matches, pairs=i.pairs, db=i.db, model=i.model, options=p.options, poses=o.poses, log=o.log)
