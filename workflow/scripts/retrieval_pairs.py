# Snakemake -> adaptloc.stages.retrieval_pairs; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import retrieval_pairs

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    retrieval_pairs(dataset=p.dataset, split=i.split, queries=i.queries, db=i.db, vocabulary=i.vocabulary,
                    options=p.options, output=o[0])
