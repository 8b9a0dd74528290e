# Snakemake -> adaptloc.stages.registration_matches; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import registration_matches

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    registration_matches(queries=i.queries, db=i.db, model=i.model, pairs=i.pairs, num_pairs=p.num_pairs,
                         map_keypoints_only=p.map_keypoints_only, threads=job_threads(snakemake),
                         shard=snakemake.wildcards.get("shard"), output=o[0])
