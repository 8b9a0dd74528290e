# Snakemake -> adaptloc.stages.report_inliers; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.stages import report_inliers

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    report_inliers(dataset=p.dataset, logs=dict(zip(p.labels, i.logs)), split=i.split, min_inliers=p.min_inliers,
                   table=o.table, markdown=o.markdown, figure=o.figure)
