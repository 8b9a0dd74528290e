"""What the AVX2 cap costs (config `cpu_isa`, adaptloc.reproducibility): the stages'
cases of benchmarks/stages.py, each in a fresh process under the cap and under this CPU's
own vector unit, alternated `--repeat` times so that both see the same machine state; the
ratio of their medians is the cost (on a CPU without AVX-512 it is 1 by construction).
Rows go to benchmarks/cpu_isa.csv and a table to benchmarks/cpu_isa.md. Needs the demo's
results (`make demo`).

    python benchmarks/cpu_isa.py
    python benchmarks/cpu_isa.py --cases xfeat matching --repeat 5
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from adaptloc.reproducibility import DEFAULT_THREADS, VARIABLES, environment

HERE = Path(__file__).resolve().parent
CASES = ("xfeat", "sift", "matching", "localization", "training-reuse")


def run_case(case: str, isa: str, rate: dict) -> list[dict]:
    env = ({k: v for k, v in os.environ.items() if k not in VARIABLES} | environment(isa) | DEFAULT_THREADS
           | {"ADAPTLOC_CPU_ISA": isa})
    r = subprocess.run([sys.executable, HERE / "stages.py", "--one", case, "--rate", json.dumps(rate)],
                       capture_output=True, text=True, env=env)
    if r.returncode:
        sys.exit(f"case {case} ({isa}) failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    sys.path.insert(0, str(HERE))
    from table import machine  # benchmarks/table.py

    rate = {"sgemm_gflops": 1.0, "conv_gflops": 1.0}  # floors are not compared here
    rows = []
    for case in args.cases:
        seconds: dict[tuple[str, str], dict[str, list[float]]] = {}
        for _ in range(args.repeat):
            for isa in ("avx2", "native"):
                for row in run_case(case, isa, rate):
                    seconds.setdefault((row["stage"], row["case"]), {"avx2": [], "native": []})[isa].append(row["seconds"])
        for (stage, name), by_isa in seconds.items():
            avx2, native = float(np.median(by_isa["avx2"])), float(np.median(by_isa["native"]))
            rows.append(dict(stage=stage, case=name, avx2_s=avx2, native_s=native, cost=avx2 / native, repeats=args.repeat))
            print(f"{stage:12s} {name:48s} avx2 {avx2:8.4f} s  native {native:8.4f} s  ×{avx2 / native:.2f}", flush=True)
    df = pd.DataFrame(rows)
    df["machine"] = machine()
    df["date"] = pd.Timestamp.today().date().isoformat()
    df.to_csv(HERE / "cpu_isa.csv", index=False)
    lines = [f"# The AVX2 cap's cost ({df.machine.iloc[0]}, {df.date.iloc[0]})", "",
             "Written by `benchmarks/cpu_isa.py`; each case of `benchmarks/stages.py` in a fresh process under "
             "`cpu_isa: avx2` and under this CPU's own vector unit, alternated, median of "
             f"{args.repeat}; cost = avx2 / native.", "",
             "| stage | case | avx2 (s) | native (s) | cost |", "| --- | --- | --- | --- | --- |"]
    lines += [f"| {r.stage} | {r.case} | {r.avx2_s:.4f} | {r.native_s:.4f} | ×{r.cost:.2f} |" for r in df.itertuples()]
    (HERE / "cpu_isa.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
