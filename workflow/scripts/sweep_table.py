from adaptloc.evaluation import write_csv
from adaptloc.logs import log_to_file
from adaptloc.sweeps import SWEEP_KEYS, sweep_markdown, sweep_table

with log_to_file(snakemake.log[0]):
    table = sweep_table(list(zip(snakemake.input, snakemake.params.columns)))
    write_csv(table, snakemake.output.table)
    with open(snakemake.output.markdown, "w") as f:
        f.write(sweep_markdown(table, SWEEP_KEYS[snakemake.wildcards.sweep]))
