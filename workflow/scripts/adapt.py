# Snakemake -> adaptloc.stages.adapt; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import adapt

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    adapt(dataset=p.dataset, backbone=p.backbone, backbone_options=p.backbone_options, method=p.method, device=p.device,
          correspondences=i.correspondences, features=i.features, statistics=i.get("statistics"), split=i.get("split"),
          threads=job_threads(snakemake), model=o.model, log=o.log)
