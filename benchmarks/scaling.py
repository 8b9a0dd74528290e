"""How each stage's time and memory grow with the map, and what that projects to at
Aachen and RobotCar size.

The synthetic generator at growing numbers of reference images (default 120, 480, 1,920;
the same 20 day and 100 night queries at every size, since the query side costs the same
per query whatever the map's size, but for retrieval), run through the project's
Snakefile one stage at a time in a fresh working directory: each call's wall time (less a
call with nothing to do: Snakemake's own start-up and DAG) and the peak resident memory of
its largest process (Snakemake itself, ~the "nothing to do" call's peak, is a floor under
small stages). The adaptation stages do not depend on the map's size (few-shot: 20 images)
and are not run here (benchmarks/dag.py and stages.py time them).

Each stage's growth is fitted as t = a·n^b on the sizes run (b ≈ 1 linear, ≈ 2 quadratic),
and projected to Aachen Day-Night v1.1 (6,697 reference images, 1,015 queries) and
RobotCar Seasons v2 (26,121 reference images; queries per 1,000) on this machine, and on a
cluster of N nodes like it, where the sharded stages (`shards: N`) divide by N and the
others (SfM, vocabulary, retrieval) do not. Writes benchmarks/scaling.{csv,md,png}.

    python benchmarks/scaling.py [--sizes 120 480 1920] [--sift-up-to 480] [--keep DIR]
"""
import argparse
import datetime
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from adaptloc.config import load_config

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parent
SNAKEMAKE = Path(sys.executable).with_name("snakemake")
DAY, NIGHT = 20, 100  # queries at every size
TARGETS = {"aachen": (6697, 1015), "robotcar": (26121, 1000)}
NODES = 8  # the SLURM profile's shards
# Stages whose work stops growing at a number of reference images: the vocabulary samples
# vocabulary.num_images of them (the pipeline's config).
CAPPED = {"vocabulary": load_config()["vocabulary"]["num_images"]}

# (stage, target path under results/{ds}/, what its size is: "refs" or "queries", sharded?)
STAGES = [
    ("generate", None, "refs", False),
    ("reference features (xfeat)", "features/xfeat-db.h5", "refs", True),
    ("reference pairs", "pairs/db.txt", "refs", False),
    ("reference matches (xfeat)", "matches/xfeat-db.h5", "refs", True),
    ("sfm (xfeat)", "sfm/xfeat", "refs", False),
    ("vocabulary", "vocabulary/xfeat.h5", "refs", False),
    ("reference features (sift)", "features/sift-db.h5", "refs", True),
    ("reference matches (sift)", "matches/sift-db.h5", "refs", True),
    ("sfm (sift)", "sfm/sift", "refs", False),
    ("query features", "features/pretrained-queries.h5", "queries", True),
    ("retrieval", "pairs/queries.txt", "queries", False),
    ("query matches", "matches/pretrained-queries.h5", "queries", True),
    ("localization", "pretrained/poses.txt", "queries", True),
]

# Run by a fresh interpreter around each Snakemake call: the peak RSS of the largest
# process below it (Linux passes a reaped child's peak up to its parent).
MEASURE = ("import json, resource, subprocess, sys, time; t = time.perf_counter(); "
           "r = subprocess.run(sys.argv[1:], capture_output=True, text=True); "
           "print(json.dumps(dict(rc=r.returncode, seconds=time.perf_counter() - t, "
           "peak_mb=resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, tail=(r.stdout + r.stderr)[-3000:])))")


def snakemake(work: Path, config: Path, target: str, cores: int) -> dict:
    cmd = [str(SNAKEMAKE), "--snakefile", str(PROJECT / "Snakefile"), "--directory", str(work), "--configfile", str(config),
           "--replace-workflow-config", "--cores", str(cores), target]
    out = json.loads(subprocess.run([sys.executable, "-c", MEASURE, *cmd], capture_output=True, text=True, check=True).stdout)
    if out["rc"]:
        sys.exit(f"snakemake failed on {target}:\n{out['tail']}")
    return out


def write_config(work: Path, sizes: list[int]) -> Path:
    config = yaml.safe_load((PROJECT / "config.yaml").read_text())
    config["datasets"] = {f"scale{n}": dict(type="synthetic", root=f"datasets/scale{n}", target_conditions=["night"],
                                             split=dict(n_train=20, n_val=16, seed=0),
                                             synthetic=dict(preset="default", seed=0, num_reference=n,
                                                            num_day_queries=DAY, num_night_queries=NIGHT))
                          for n in sizes}
    path = work / "config.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def measure(work: Path, config: Path, sizes: list[int], sift_up_to: int, cores: int, only: list[str] | None) -> pd.DataFrame:
    """One row per stage and size. `only`: measure these stages again in a kept working
    directory (their outputs are removed first; the stages before them must be there)."""
    rows = []
    for n in sizes:
        ds = f"scale{n}"
        for stage, path, unit, sharded in STAGES:
            if ("sift" in stage and n > sift_up_to) or (only and stage not in only):
                continue
            target = f"datasets/{ds}" if path is None else f"results/{ds}/{path}"
            if only and (work / target).is_dir():
                shutil.rmtree(work / target)
            elif only:
                (work / target).unlink(missing_ok=True)
            out = snakemake(work, config, target, cores)
            rows.append(dict(stage=stage, references=n, queries=DAY + NIGHT, size_unit=unit, sharded=sharded,
                             call_seconds=out["seconds"], peak_mb=round(out["peak_mb"])))
            print(f"{ds:10s} {stage:28s} {out['seconds']:8.1f} s {out['peak_mb']:8.0f} MB", flush=True)
        idle = snakemake(work, config, target, cores)  # nothing to do: Snakemake's start-up and DAG only
        for r in rows:
            if r["references"] == n:
                r["seconds"] = round(max(r.pop("call_seconds") - idle["seconds"], 0.0), 1)
                r["snakemake_s"], r["snakemake_mb"] = round(idle["seconds"], 1), round(idle["peak_mb"])
    return pd.DataFrame(rows)


def fit(rows: pd.DataFrame) -> pd.DataFrame:
    """t = a·n^b per stage over the sizes run (n: reference images; query-side stages are
    per query and grow with the map only through retrieval), and the projections."""
    out = []
    for stage, g in rows[rows.stage != "generate"].groupby("stage", sort=False):  # a placed dataset is not generated
        cap = CAPPED.get(stage, np.inf)
        n, t, mem = np.minimum(g.references.to_numpy(float), cap), g.seconds.to_numpy(float), g.peak_mb.to_numpy(float)
        per_query = g.size_unit.iloc[0] == "queries"
        ok = t > 0.5  # below that the timing is Snakemake's noise
        b, log_a = np.polyfit(np.log(n[ok]), np.log(t[ok]), 1) if ok.sum() >= 2 else (1.0, np.log(max(t.max(), 0.1) / n.max()))
        b_mem = np.polyfit(np.log(n), np.log(mem), 1)[0] if len(n) >= 2 else 0.0
        row = dict(stage=stage, sizes=" ".join(str(int(x)) for x in g.references), seconds=" ".join(f"{x:.0f}" for x in t),
                   exponent=round(float(b), 2), peak_mb=" ".join(f"{x:.0f}" for x in mem), memory_exponent=round(float(b_mem), 2),
                   sharded=bool(g.sharded.iloc[0]))
        for name, (refs, queries) in TARGETS.items():
            refs = min(refs, cap)
            seconds = float(np.exp(log_a) * refs**b)
            if per_query:  # measured on DAY + NIGHT queries
                seconds *= queries / (DAY + NIGHT)
            row[f"{name}_h"] = round(seconds / 3600, 2)
            row[f"{name}_{NODES}_nodes_h"] = round(seconds / 3600 / (NODES if row["sharded"] else 1), 2)
            row[f"{name}_peak_gb"] = round(float(mem[-1] * (refs / n[-1]) ** max(b_mem, 0)) / 1024, 1)
        out.append(row)
    return pd.DataFrame(out)


def plot(rows: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_m) = plt.subplots(1, 2, figsize=(12, 4.5))
    colours = plt.get_cmap("tab20").colors
    for k, (stage, g) in enumerate(rows.groupby("stage", sort=False)):
        style = dict(color=colours[k % len(colours)], marker="o", linestyle="--" if "sift" in stage else "-", label=stage)
        ax_t.loglog(g.references, g.seconds.clip(lower=0.1), **style)
        ax_m.semilogx(g.references, g.peak_mb, **style)
    sizes = sorted(rows.references.unique())
    for ax in (ax_t, ax_m):
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.minorticks_off()
    ax_t.set(xlabel="reference images", ylabel="seconds (2 cores)", title="stage time")
    ax_m.set(xlabel="reference images", ylabel="peak RSS (MB)", title="stage peak memory")
    ax_m.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def write_markdown(rows: pd.DataFrame, fits: pd.DataFrame, path: Path, note: str) -> None:
    cols = ["stage", "sizes", "seconds", "exponent", "peak_mb", "aachen_h", f"aachen_{NODES}_nodes_h", "aachen_peak_gb",
            "robotcar_h", f"robotcar_{NODES}_nodes_h", "robotcar_peak_gb"]
    total = {c: fits[c].sum() for c in cols if c.endswith("_h")}
    lines = ["# Scaling", "", f"Written by `benchmarks/scaling.py` ({note}); do not edit by hand.", "",
             f"Seconds and peak MB at each size (reference images; {DAY} day + {NIGHT} night queries at every size), "
             "the fitted exponent b of t = a·n^b, and the projection in hours on this machine and on "
             f"{NODES} such nodes (sharded stages / {NODES}), with the peak memory extrapolated by the memory's own "
             "growth. Query-side rows are for Aachen's 1,015 queries and per 1,000 RobotCar queries.", "",
             fits[cols].to_markdown(index=False), "",
             "Total (hours): " + ", ".join(f"{k} {v:.1f}" for k, v in total.items()), "", "![scaling](scaling.png)", ""]
    path.write_text("\n".join(lines))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[120, 480, 1920])
    parser.add_argument("--sift-up-to", type=int, default=480, help="largest size that also builds the SIFT model")
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument("--keep", type=Path, help="work here and keep it (default: a temporary directory)")
    parser.add_argument("--only", nargs="+", choices=[s for s, *_ in STAGES], help="measure these stages again (with --keep)")
    args = parser.parse_args()
    if args.only and not args.keep:
        parser.error("--only measures again in the working directory of an earlier --keep run")
    work = args.keep or Path(tempfile.mkdtemp(prefix="adaptloc-scaling-"))
    work.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    try:
        rows = measure(work, write_config(work, args.sizes), args.sizes, args.sift_up_to, args.cores, args.only)
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    from table import machine  # benchmarks/table.py

    if args.only:  # the other stages' rows stay
        old = pd.read_csv(HERE / "scaling.csv")
        rows = pd.concat([old[~old.stage.isin(args.only)], rows]).set_index("stage").loc[
            [s for s, *_ in STAGES if s in set(old.stage) | set(rows.stage)]].reset_index()
    rows.to_csv(HERE / "scaling.csv", index=False)
    fits = fit(rows)
    plot(rows, HERE / "scaling.png")
    note = f"{datetime.date.today().isoformat()}; {machine()}; {args.cores} cores; this call {time.perf_counter() - start:.0f} s"
    if args.only:
        note += f", measuring again: {', '.join(args.only)}"
    write_markdown(rows, fits, HERE / "scaling.md", note)
    print(fits.to_string(index=False))


if __name__ == "__main__":
    main()
