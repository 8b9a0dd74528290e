# Snakemake -> adaptloc.stages.registration; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import registration

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    registration(dataset=p.dataset, condition=snakemake.wildcards.condition, split=i.split, features=i.features,
                 matches=i.matches, pairs=i.pairs, model=i.model, learned_features=i.learned_features,
                 learned_matches=i.learned_matches, learned_model=i.learned_model, learned_pairs=p.learned_pairs,
                 options=p.options, output=o[0])
