# Snakemake -> adaptloc.stages.online_adapt; the rule names the files (workflow/rules/).
from adaptloc.logs import log_to_file
from adaptloc.reproducibility import job_threads
from adaptloc.stages import online_adapt

p, i, o = snakemake.params, snakemake.input, snakemake.output
with log_to_file(snakemake.log[0]):
    online_adapt(dataset=p.dataset, backbone=p.backbone, backbone_options=p.backbone_options, method=p.method, stream=p.stream,
                 device=p.device, previous=i.previous[0] if i.previous else None, rounds=list(i.rounds),
                 fewshot=i.fewshot[0] if i.fewshot else None, fewshot_shots=p.fewshot_shots,
                 split=i.split[0] if i.split else None, statistics=i.statistics[0] if i.statistics else None,
                 features=i.features, followed=i.followed[0] if i.followed else None, threads=job_threads(snakemake),
                 model=o.model, log=o.log,
                 judge=dict(p.judge, model=i.judge_model, pairs=i.judge_pairs, db=i.features) if p.judge else None)
