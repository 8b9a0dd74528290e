# Snakemake -> adaptloc.stages.mapping_matches; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import mapping_matches

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    mapping_matches(features=i.features, pairs=i.pairs, max_keypoints=p.max_keypoints, device=p.device,
                    threads=job_threads(snakemake), output=o[0])
