# Snakemake -> adaptloc.stages.online_matches; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import online_matches

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    online_matches(queries=i.queries, db=i.db, model=i.model, pairs=i.pairs, split=i.split, dataset=p.dataset, stream=p.stream,
                   batch=snakemake.wildcards.batch, num_pairs=p.num_pairs, min_similarity=p.min_similarity,
                   map_keypoints_only=p.map_keypoints_only, max_keypoints=p.max_keypoints, matcher=p.matcher, device=p.device,
                   threads=job_threads(snakemake), output=o[0])
