# Snakemake -> adaptloc.stages.online_labels; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import online_labels

p, i, o, w = snakemake.params, snakemake.input, snakemake.output, snakemake.wildcards
with log_to_file(snakemake.log[0]):
    online_labels(dataset=p.dataset, condition=w.condition, split=i.split, stream=p.stream, round=int(w.round),
                  features=i.features, matches=i.matches, pairs=i.pairs, poses=i.poses, localization=i.localization,
                  model=i.model, db=i.db, vocabulary=i.vocabulary, num_pairs=p.num_pairs,
                  ransac_max_error=p.ransac_max_error, options=p.options,
                  followed=i.followed[0] if i.followed else None, fewshot=i.fewshot[0] if i.fewshot else None,
                  acceptance=o.acceptance,
                  correspondences=o.correspondences)
