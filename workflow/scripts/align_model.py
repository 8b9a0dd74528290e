# Snakemake -> adaptloc.stages.align_model; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import align_model

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    align_model(dataset=p.dataset, model=i.model, positions=p.positions, origin=p.origin, max_error=p.max_error,
                output=o.model, report=o.report)
