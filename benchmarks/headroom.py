"""Where adaptation has room to win: for every condition of the `headroom` dataset, day and
condition recall of `pretrained`, `ours` and the transductive ceiling, with paired
intervals. Headroom = ceiling − pretrained.

The ceiling (experiments/headroom.yaml) is one round of the online machinery with
`accept: all`: `ours` trains on every test query of its condition with its true pose
(beside its own few-shot images) and every test query is localized again with that
network ("after the stream"): the most that adapting the last block can win on these
queries, never a method. Each condition has its own models; day queries are localized
with the first condition's (night's).

    python benchmarks/headroom.py               # run the targets (cached) and write the table
    python benchmarks/headroom.py --no-run --directory /elsewhere   # a finished run's table

Writes benchmarks/headroom.md and benchmarks/headroom.csv from the run's errors.csv files.
"""
from __future__ import annotations

import argparse
import datetime
import subprocess
import sys
from pathlib import Path

import pandas as pd

from adaptloc.comparison import compare, describe
from adaptloc.config import load_config
from adaptloc.io.checkpoints import load_checkpoint
from adaptloc.provenance import summarize

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parent
DATASET = "headroom"
EXPERIMENT = PROJECT / "experiments" / "headroom.yaml"
CEILING = "online-ceiling"
TARGET = 10.0  # points at (0.5 m, 5°) a hard benchmark should leave (the target)


def targets(d: str) -> list[str]:
    return [f"results/{d}/pretrained/errors.csv", f"results/{d}/ours/errors.csv", f"results/{d}/online.csv"]


def run(work: Path, cores: int) -> None:
    cmd = [str(Path(sys.executable).with_name("snakemake")), "--snakefile", str(PROJECT / "Snakefile"), "--directory",
           str(work), "--cores", str(cores), "--keep-going", "--rerun-incomplete", "--configfile", str(PROJECT / "config.yaml"),
           str(EXPERIMENT), "--", *targets(DATASET)]
    if subprocess.run(cmd).returncode:
        print("some jobs failed; the table is written from what finished", file=sys.stderr)


def runs_of(work: Path) -> dict[str, list[pd.DataFrame]]:
    base = work / "results" / DATASET
    paths = {"pretrained": base / "pretrained" / "errors.csv", "ours": base / "ours" / "errors.csv",
             "ceiling": base / "online" / CEILING / "after" / "errors.csv"}
    missing = [str(p) for p in paths.values() if not p.exists()]
    if missing:
        sys.exit(f"not run yet: {', '.join(missing)}; run without --no-run")
    return {m: [pd.read_csv(p).assign(method=m)] for m, p in paths.items()}


def checkout(work: Path) -> str:
    """The commit of the run's working directory (where it is a checkout of the project)."""
    r = subprocess.run(["git", "-C", str(work), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return f"commit {r.stdout.strip()}" if r.returncode == 0 else "no git checkout"


def adaptation_notes(work: Path, conditions: list[str]) -> list[str]:
    """What each condition's `ours` and its ceiling update kept (trained or not, and why)."""
    notes = []
    for c in conditions:
        ours = load_checkpoint(work / "results" / DATASET / "adaptation" / "ours" / c / "model.pt")
        ceiling = load_checkpoint(work / "results" / DATASET / "online" / CEILING / "round1" / c / "model.pt")
        what = "not adapted: " + str(ours.get("reason")) if ours.get("trained") is False else f"kept step {ours.get('step')}"
        up = f"none: {ceiling.get('reason')}" if ceiling.get("trained") is False else \
            f"kept step {ceiling.get('step')} of {ceiling.get('train_images')} training images"
        notes.append(f"- {c}: `ours` {what}; the ceiling's update {up}.")
    return notes


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--directory", type=Path, default=PROJECT, help="the working directory of the run")
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--no-run", action="store_true", help="only write the table of a finished run")
    args = ap.parse_args()
    if not args.no_run:
        run(args.directory, args.cores)
    config = load_config(PROJECT / "config.yaml", EXPERIMENT)
    conditions = config["datasets"][DATASET]["target_conditions"]
    thresholds = [tuple(t) for t in config["evaluation"]["thresholds"]]
    middle = thresholds[len(thresholds) // 2]
    runs = runs_of(args.directory)
    paired = compare(runs, [("ours", "pretrained"), ("ceiling", "pretrained"), ("ceiling", "ours")], thresholds)
    paired.to_csv(HERE / "headroom.csv", index=False, float_format="%.4g")

    def cell(method, baseline, condition, t):
        row = paired[(paired.method == method) & (paired.baseline == baseline) & (paired.condition == condition)
                     & (paired.threshold_m == t[0]) & (paired.threshold_deg == t[1])]
        return row.iloc[0] if len(row) else None

    head = " / ".join(f"{m:g} m, {d:g}°" for m, d in thresholds)
    at = f"{middle[0]:g} m, {middle[1]:g}°"
    lines = ["| condition (n) | pretrained | ours | ceiling | ours − pretrained | headroom: ceiling − pretrained | "
             "ceiling − ours |", "| --- | --- | --- | --- | --- | --- | --- |"]
    headroom = {}
    for c in [*conditions, "day"]:
        rows = [cell("ceiling", "pretrained", c, t) for t in thresholds]
        if rows[0] is None:
            continue
        recall = {m: " / ".join(f"{r.recall if m == 'ceiling' else r.recall_baseline:.1f}" for r in rows)
                  for m in ("pretrained", "ceiling")}
        recall["ours"] = " / ".join(f"{cell('ours', 'pretrained', c, t).recall:.1f}" for t in thresholds)
        mid = {pair: cell(*pair, c, middle) for pair in (("ours", "pretrained"), ("ceiling", "pretrained"), ("ceiling", "ours"))}
        if c != "day":
            headroom[c] = mid[("ceiling", "pretrained")].difference
        lines.append(f"| {c} ({rows[0].n_queries}) | {recall['pretrained']} | {recall['ours']} | {recall['ceiling']} | "
                     + " | ".join(describe(r) for r in mid.values()) + " |")
    best = max(headroom, key=headroom.get)
    made, notes = summarize(sorted((args.directory / "results" / DATASET).glob("**/localization.h5")))
    verdict = (f"The largest headroom at ({at}) is {best}'s, {headroom[best]:+.1f} points: "
               + (f"at least the +{TARGET:g} a hard benchmark needs." if headroom[best] >= TARGET else
                  f"no condition reaches the +{TARGET:g} a hard benchmark needs; {best}, the largest, is taken."))
    text = "\n".join([
        "# Headroom per condition: what adapting the last block can win",
        "",
        f"Written by `benchmarks/headroom.py` on {datetime.date.today().isoformat()} from the run in "
        f"`{args.directory}` (its checkout at {checkout(args.directory)}); {made[0].lower() + made[1:]}",
        "",
        f"Dataset `{DATASET}` (config.yaml: the generator at scene seed {config['datasets'][DATASET]['synthetic']['seed']}, "
        f"every condition it renders, 236 queries each: 20 train, 16 val, 200 test), XFeat, training seed 0. "
        "`ceiling`: the transductive ceiling (experiments/headroom.yaml): `ours` trained on every test query of "
        f"its condition with its true pose, {config['online']['steps']} steps, the checkpoint chosen on the few-shot "
        "validation images; every test query localized again with it. Day queries (n = 50) are localized with night's "
        "models.",
        "",
        f"Recall (%) at {head}; differences at ({at}) in points, paired over the same queries: difference [paired "
        "bootstrap 95 % interval] (queries gained, lost; exact sign test).",
        "",
        *lines,
        "",
        verdict,
        "",
        "What each condition's models kept:",
        "",
        *adaptation_notes(args.directory, conditions),
        *([""] + [f"Note: {n}." for n in notes] if notes else []),
        "",
    ])
    (HERE / "headroom.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
