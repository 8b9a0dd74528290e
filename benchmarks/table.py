"""benchmarks/results.md from the CSVs the benchmark scripts write (stages.csv, dag.csv):
one table, with the machine and the date, so a rerun of either script rewrites it."""
from __future__ import annotations

import datetime
import os
import platform
from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent


def machine() -> str:
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")), platform.processor())
    import torch

    return f"{cpu}, {os.cpu_count()} cores, torch {torch.__version__} ({torch.get_num_threads()} threads), {platform.python_version()}"


def _atomic_csv(df: pd.DataFrame, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    df.to_csv(tmp, index=False)
    tmp.replace(path)


def write_stage_rows(rows: list[dict], path: Path) -> None:
    """Replace the rows of the stages measured now (keep the others), then the table."""
    new = pd.DataFrame(rows)
    new["date"] = datetime.date.today().isoformat()
    new["machine"] = machine()
    if path.exists():
        old = pd.read_csv(path)
        old = old[~old.stage.isin(set(new.stage))]
        new = pd.concat([old, new], ignore_index=True)
    _atomic_csv(new, path)
    write_results()


def write_dag_rows(rows: list[dict], path: Path, rules: list[dict]) -> None:
    df = pd.DataFrame(rows)
    df["date"] = datetime.date.today().isoformat()
    df["machine"] = machine()
    _atomic_csv(df, path)
    _atomic_csv(pd.DataFrame(rules), path.with_name("dag_rules.csv"))
    write_results()


def _fmt(v, digits=2) -> str:
    if v is None or (isinstance(v, float) and pd.isna(v)):
        return ""
    return f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def write_results() -> Path:
    lines = ["# Benchmarks", "",
             "Written by `benchmarks/stages.py` and `benchmarks/dag.py` (see their docstrings); do not edit by hand.", ""]
    stages, dag = HERE / "stages.csv", HERE / "dag.csv"
    if dag.exists():
        d = pd.read_csv(dag)
        lines += [f"## Whole demo DAG ({d.date.iloc[0]}; {d.machine.iloc[0]})", "",
                  "| run | jobs | wall time (s) | share of the full run |", "| --- | --- | --- | --- |"]
        full = float(d.seconds.iloc[0])
        for r in d.itertuples():
            lines.append(f"| {r.run} | {r.jobs} | {r.seconds:.0f} | {r.seconds / full:.1%} |")
        lines.append("")
        if (HERE / "dag_rules.csv").exists():
            rules = pd.read_csv(HERE / "dag_rules.csv")
            lines += ["Where the full run's time goes (job wall times summed per rule; jobs with fewer threads than cores may overlap):", "",
                      "| rule | jobs | seconds | share |", "| --- | --- | --- | --- |"]
            lines += [f"| {r.rule} | {r.jobs} | {r.seconds:.0f} | {r.seconds / full:.1%} |" for r in rules.itertuples()]
            lines.append("")
    if stages.exists():
        s = pd.read_csv(stages)
        lines += [f"## Stages ({s.date.iloc[0]}; {s.machine.iloc[0]})", "",
                  "Floor: the stage's FLOPs over the measured rate (sgemm for products, 3×3 conv for networks), "
                  "or the pycolmap call it wraps, timed on the same inputs. Peak memory: the process's maximum RSS.", "",
                  "| stage | case | rate | vs reference | floor (s) | time / floor | peak MB | note |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in s.to_dict("records"):
            ref = f"{r['speed_vs_reference']:.2f}× {r['reference']}" if pd.notna(r.get("speed_vs_reference")) else ""
            lines.append(f"| {r['stage']} | {r['case']} | {r['value']:.2f} {r['unit']} | {ref} | {_fmt(r.get('floor_s'), 3)} | "
                         f"{_fmt(r.get('ratio_to_floor'))} | {_fmt(r.get('peak_mb'), 0)} | {_fmt(r.get('note'))} |")
        lines.append("")
    out = HERE / "results.md"
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text("\n".join(lines))
    tmp.replace(out)
    return out
