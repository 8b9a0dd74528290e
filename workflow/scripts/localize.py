# Snakemake -> adaptloc.stages.localize; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import localize

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    localize(dataset=p.dataset, method=snakemake.wildcards.method, split=i.split, splits=p.splits, features=i.features,
             matches=i.matches, pairs=i.pairs, db=i.db, model=i.model, options=p.options, shard=snakemake.wildcards.get("shard"),
             poses=o.poses, log=o.log)
