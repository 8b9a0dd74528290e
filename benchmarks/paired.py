"""Paired comparison of runs that no single Snakemake target holds side by side (two
settings of one option, each run in its own working directory): recall of each run and
each pair's difference over the same queries, computed from the runs' per-query
`errors.csv` by the pipeline's own statistics (adaptloc.comparison), written as Markdown.

    python benchmarks/paired.py --run share-0.5=/tmp/a/results/dev/online/online/errors.csv \\
        --run uniform=/tmp/b/results/dev/online/online/errors.csv --pair share-0.5:uniform \\
        --title "dev, seed 0, on arrival" --out benchmarks/online_replay_dev.md

A run given several times (`--run name=a.csv --run name=b.csv`) is one frame per training
seed, in the order given. The file gets the command line that wrote it.
"""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import pandas as pd

from adaptloc.comparison import compare, comparison_markdown, correctness
from adaptloc.config import load_config


def parse_runs(items: list[str], conditions: list[str] | None = None) -> dict[str, list[pd.DataFrame]]:
    """Each run's frames; with `conditions`, only those conditions' queries (runs that
    scored other conditions beside them compare on the ones they share)."""
    runs: dict[str, list[pd.DataFrame]] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not Path(path).is_file():
            sys.exit(f"--run {item}: give name=path of an errors.csv that exists")
        frame = pd.read_csv(path)
        if conditions:
            frame = frame[frame.condition.isin(conditions)].reset_index(drop=True)
            if frame.empty:
                sys.exit(f"--run {item}: no query of {', '.join(conditions)} in it")
        runs.setdefault(name, []).append(frame)
    return runs


def recall_markdown(runs: dict[str, list[pd.DataFrame]], thresholds: list[tuple[float, float]]) -> str:
    lines = ["| run | seeds | condition (n) | " + " | ".join(f"{m:g} m, {d:g}°" for m, d in thresholds) + " |",
             "| --- | --- | --- |" + " --- |" * len(thresholds)]
    for name, frames in runs.items():
        for condition in dict.fromkeys(frames[0].condition):
            mine = [f[f.condition == condition] for f in frames]
            if mine[0].position_error_m.isna().all():
                continue  # no ground truth
            cells = [f"{sum(100.0 * correctness(f, m, d).mean() for f in mine) / len(mine):.1f}" for m, d in thresholds]
            lines.append(f"| {name} | {len(frames)} | {condition} ({len(mine[0])}) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", action="append", required=True, help="name=path/to/errors.csv (repeat per seed)")
    parser.add_argument("--pair", action="append", required=True, help="method:baseline, two run names")
    parser.add_argument("--title", required=True, help="what the runs are (dataset, seeds, how scored)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--condition", action="append", help="compare only this condition's queries (repeatable)")
    args = parser.parse_args(argv)
    runs = parse_runs(args.run, args.condition)
    pairs = [tuple(p.split(":", 1)) for p in args.pair]
    unknown = {n for p in pairs for n in p} - set(runs)
    if unknown or any(len(p) != 2 for p in pairs):
        sys.exit(f"--pair: give method:baseline among the runs ({', '.join(runs)}); unknown: {', '.join(sorted(unknown))}")
    thresholds = [tuple(t) for t in load_config()["evaluation"]["thresholds"]]
    text = (f"# {args.title}\n\n`python benchmarks/paired.py {shlex.join(sys.argv[1:] if argv is None else argv)}`\n\n"
            f"Recall (%), the mean over seeds:\n\n{recall_markdown(runs, thresholds)}\n"
            f"{comparison_markdown(compare(runs, pairs, thresholds))}")
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
