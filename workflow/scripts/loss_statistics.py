# Snakemake -> adaptloc.stages.loss_statistics; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import loss_statistics

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    loss_statistics(dataset=p.dataset, backbone=p.backbone, backbone_options=p.backbone_options, options=p.options,
                    device=p.device, correspondences=i.correspondences, features=i.features, split=i.get("split"),
                    threads=job_threads(snakemake), output=o[0])
