from adaptloc.datasets.manifest import write_manifest
from adaptloc.logs import log_to_file

with log_to_file(snakemake.log[0]):
    p = snakemake.params
    write_manifest(p.dataset["type"], p.dataset["root"], snakemake.wildcards.part, p.mode, snakemake.output[0])
