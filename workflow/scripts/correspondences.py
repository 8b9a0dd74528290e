# Snakemake -> adaptloc.stages.correspondences; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import correspondences

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    correspondences(dataset=p.dataset, condition=snakemake.wildcards.condition, registration=i.registration, model=i.model,
                    features=i.features, vocabulary=i.vocabulary, options=p.options, min_train_images=p.min_train_images,
                    output=o[0])
