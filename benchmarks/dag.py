"""Wall time of the whole demo DAG from nothing, and of the rerun after one loss-weight change.

Runs the project's Snakefile with config.yaml in a fresh working directory (the synthetic
dataset is generated there too, as on a fresh clone; your results/ is not touched), then
changes `methods.finetune.losses.corres` and runs again: only finetune's chain and the
tables after it should rerun (goal: under 15 % of the full run; the full run: under
10 minutes on 2 cores). Writes benchmarks/dag.csv and rewrites benchmarks/results.md.

    python benchmarks/dag.py [--cores 2] [--keep DIR]
"""
import argparse
import datetime
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parent
SNAKEMAKE = Path(sys.executable).with_name("snakemake")


def run(workdir: Path, config: Path, cores: int) -> tuple[float, int]:
    cmd = [str(SNAKEMAKE), "--snakefile", str(PROJECT / "Snakefile"), "--directory", str(workdir), "--configfile", str(config),
           "--replace-workflow-config", "--cores", str(cores), "all"]
    start = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    (workdir / f"{config.stem}.snakemake.log").write_text(r.stdout + r.stderr)
    if r.returncode:
        sys.exit(f"snakemake failed ({config}):\n{r.stderr[-3000:]}")
    jobs = re.search(r"^total\s+(\d+)", r.stdout + r.stderr, re.M)
    return seconds, int(jobs.group(1)) if jobs else 0


def rule_seconds(log: str) -> dict[str, tuple[int, float]]:
    """(jobs, summed wall seconds) per rule from a snakemake log: each job runs from the
    timestamp before its `rule …:` line to the one before its `Finished jobid`. Jobs with
    fewer threads than cores can overlap, so the sums may exceed the run's wall time."""
    stamp, started, out = None, {}, {}
    lines = log.splitlines()
    for i, line in enumerate(lines):
        if m := re.match(r"\[(\w{3} \w{3} +\d+ \d\d:\d\d:\d\d \d{4})\]", line):
            stamp = datetime.datetime.strptime(m.group(1), "%a %b %d %H:%M:%S %Y")
        elif m := re.match(r"(?:local)?rule (\w+):", line):
            job = next((x.split()[-1] for x in lines[i : i + 12] if x.strip().startswith("jobid:")), None)
            started[job] = m.group(1), stamp
        elif (m := re.match(r"Finished jobid: (\d+)", line)) and m.group(1) in started:
            rule, t0 = started.pop(m.group(1))
            jobs, seconds = out.get(rule, (0, 0.0))
            out[rule] = jobs + 1, seconds + (stamp - t0).total_seconds()
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument("--keep", type=Path, help="work here and keep it (default: a temporary directory)")
    args = parser.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="adaptloc-dag-"))
    work.mkdir(parents=True, exist_ok=True)
    config = yaml.safe_load((PROJECT / "config.yaml").read_text())
    base = work / "config.yaml"
    base.write_text(yaml.safe_dump(config, sort_keys=False))  # the config's own order: the methods' rows
    rows = []
    try:
        seconds, jobs = run(work, base, args.cores)
        rows.append(dict(run="full demo (dataset generation included)", jobs=jobs, seconds=seconds))
        print(f"full run: {seconds:.0f} s, {jobs} jobs", flush=True)
        rules = rule_seconds((work / "config.snakemake.log").read_text())
        seconds, jobs = run(work, base, args.cores)
        rows.append(dict(run="again, nothing changed", jobs=jobs, seconds=seconds))
        old = config["methods"]["finetune"]["losses"]["corres"]
        config["methods"]["finetune"]["losses"]["corres"] = old / 2
        changed = work / "changed.yaml"
        changed.write_text(yaml.safe_dump(config, sort_keys=False))
        seconds, jobs = run(work, changed, args.cores)
        rows.append(dict(run=f"after methods.finetune.losses.corres {old} → {old / 2}", jobs=jobs, seconds=seconds))
        print(f"rerun after one weight change: {seconds:.0f} s, {jobs} jobs ({seconds / rows[0]['seconds']:.1%})", flush=True)
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    from table import write_dag_rows  # benchmarks/table.py

    write_dag_rows(rows, HERE / "dag.csv", [dict(rule=r, jobs=j, seconds=t) for r, (j, t) in sorted(rules.items(), key=lambda x: -x[1][1])])


if __name__ == "__main__":
    main()
