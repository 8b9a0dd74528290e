# Snakemake -> adaptloc.stages.query_matches; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import query_matches

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    query_matches(queries=i.queries, db=i.db, model=i.model, pairs=i.pairs, split=i.split, splits=p.splits,
                  num_pairs=p.num_pairs, min_similarity=p.min_similarity, map_keypoints_only=p.map_keypoints_only,
                  max_keypoints=p.max_keypoints, device=p.device, method=p.method, matcher=p.matcher, threads=job_threads(snakemake),
                  shard=snakemake.wildcards.get("shard"), output=o[0])
