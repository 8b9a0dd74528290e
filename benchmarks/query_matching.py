"""Variants of the query matching on a dataset's existing features, each measured by the
pipeline's own stages (`adaptloc.stages`: query matches, localization, evaluation) into a
temporary folder: the matcher (`mnn` | `lightglue`, DISK only), matching only the reference
keypoints that observe a map point (`map_keypoints_only`), the query's keypoint budget
(`query_max_keypoints`) and the number of retrieved pairs per query. Reports matching
time, 2D–2D matches, 2D–3D correspondences, inliers, localization time and night recall
per method.

Only a reference keypoint with a 3D point can give a 2D–3D correspondence, but mutual
nearest neighbours over fewer candidates is not the same relation: a query keypoint
whose nearest reference keypoint has no 3D point may now match one that has. So this is
measured, not assumed. Decide on the validation images (`--split val`); the test queries
are for the end.

    python benchmarks/query_matching.py --split val                       # results/demo, map keypoints or not
    python benchmarks/query_matching.py --dataset demo_disk --split test --matchers mnn lightglue \\
        --settings all --num-pairs 5 --configfile experiments/disk.yaml
    python benchmarks/query_matching.py --dataset dev --split test --settings all --query-max-keypoints all 2048

Rows accumulate in benchmarks/query_matching_{dataset}_{split}.{csv,md} (a row measured
again replaces the old one).
"""
from adaptloc.config import load_config  # noqa: I001
from adaptloc.reproducibility import run_under

run_under(load_config()["cpu_isa"])  # the pipeline's CPU controls (restarts the process), before numpy and torch load

import numpy as np  # noqa: I001  (before pycolmap: docs/design.md, "Dependencies")

import argparse
import tempfile
import time
from pathlib import Path

import h5py
import pandas as pd
import torch

from adaptloc import stages
from adaptloc.config import CONFIG
from adaptloc.sweeps import normalize_methods, sweep_methods

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parent
THREADS = 2
KEY = ["method", "split", "matcher", "map_keypoints_only", "query_max_keypoints", "num_pairs"]


def localization_counts(log: Path) -> dict:
    rows = []
    with h5py.File(log, "r") as f:  # one group per query, nested by its path
        f.visititems(lambda _, g: rows.append({k: g[k][()] for k in ("num_matches", "num_correspondences", "num_inliers", "seconds")})
                     if isinstance(g, h5py.Group) and "num_inliers" in g else None)
    out = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    out["localization_s"] = out.pop("seconds") * len(rows)
    return out


def measure(config: dict, name: str, method: str, split: str, matcher: str, restrict: bool, budget: int | None, num_pairs: int,
            tmp: Path) -> dict:
    c = config["datasets"][name]
    results = PROJECT / "results" / name
    backbone = c.get("backbone", "xfeat")
    dataset = dict(name=name, type=c["type"], root=str(PROJECT / c["root"]), target_conditions=c["target_conditions"])
    role, queries = ("val", "validation") if split == "val" else ("test", "queries")
    methods = normalize_methods(config["methods"])
    methods |= sweep_methods(methods, config["sweeps"])  # e.g. ours-seed1, as the Snakefile names them
    trained = bool(methods[method]["losses"])
    features = results / "features" / (f"{method}-{queries}.h5" if trained else "pretrained-queries.h5")  # pretrained: every query
    db, model = results / "features" / f"{backbone}-db.h5", results / "sfm" / backbone
    pairs, split_file = results / "pairs" / "queries.txt", results / "splits.csv"
    tag = f"{method}-{split}-{matcher}-{'map' if restrict else 'all'}-{budget or 'all'}-{num_pairs}"
    localization = dict(config["localization"], num_pairs=num_pairs)
    start = time.perf_counter()
    stages.query_matches(queries=features, db=db, model=model, pairs=pairs, split=split_file, splits=[role],
                         num_pairs=num_pairs, min_similarity=config["matching"]["min_similarity"],
                         map_keypoints_only=restrict, max_keypoints=budget, device="cpu", method=method, matcher=matcher,
                         threads=THREADS, shard=None, output=tmp / f"{tag}.h5")
    seconds = time.perf_counter() - start
    stages.localize(dataset=dataset, method=method, split=split_file, splits=[role], features=features,
                    matches=tmp / f"{tag}.h5", pairs=pairs, db=db, model=model, options=localization, shard=None,
                    poses=tmp / f"{tag}.txt", log=tmp / f"{tag}-log.h5")
    stages.evaluate(dataset=dataset, method=method, split=split_file, splits=[role], conditions=None, poses=tmp / f"{tag}.txt",
                    thresholds=config["evaluation"]["thresholds"], recall=tmp / f"{tag}.csv", errors=tmp / f"{tag}-errors.csv")
    recall = pd.read_csv(tmp / f"{tag}.csv")
    night = recall[recall.condition != "day"].sort_values("threshold_m")
    day = recall[recall.condition == "day"].sort_values("threshold_m")  # the test split's day queries (none in val)
    return dict(method=method, split=split, matcher=matcher, map_keypoints_only=restrict, query_max_keypoints=budget or "all",
                num_pairs=num_pairs,
                matching_s=round(seconds, 1), **{k: round(v, 1) for k, v in localization_counts(tmp / f"{tag}-log.h5").items()},
                **{f"night_{r.threshold_m:g}m": r.recall for r in night.itertuples()},
                **{f"day_{r.threshold_m:g}m": r.recall for r in day.itertuples()})


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", default="demo")
    parser.add_argument("--configfile", nargs="*", default=[], help="config files after config.yaml (e.g. experiments/disk.yaml)")
    parser.add_argument("--split", choices=["val", "test"], required=True)
    parser.add_argument("--methods", nargs="*", default=["pretrained", "finetune", "ours", "paper"])
    parser.add_argument("--matchers", nargs="*", choices=["mnn", "lightglue"], default=["mnn"])
    parser.add_argument("--settings", nargs="*", choices=["all", "map"], default=["all", "map"],
                        help="all: every reference keypoint (hloc); map: those that observe a map point")
    parser.add_argument("--query-max-keypoints", nargs="*", default=None,
                        help="query keypoint budgets, 'all' or a number (default: matching.query_max_keypoints)")
    parser.add_argument("--num-pairs", type=int, help="retrieved pairs per query (default: localization.num_pairs)")
    args = parser.parse_args()
    torch.set_num_threads(THREADS)
    config = load_config(CONFIG, *args.configfile)
    num_pairs = args.num_pairs or config["localization"]["num_pairs"]
    budgets = ([None if b == "all" else int(b) for b in args.query_max_keypoints] if args.query_max_keypoints
               else [config["matching"]["query_max_keypoints"]])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for method in args.methods:
            for matcher in args.matchers:
                for restrict in [s == "map" for s in args.settings]:
                    for budget in budgets:
                        rows.append(measure(config, args.dataset, method, args.split, matcher, restrict, budget, num_pairs,
                                            Path(tmp)))
                        print(rows[-1], flush=True)
    table = pd.DataFrame(rows)
    out = HERE / f"query_matching_{args.dataset}_{args.split}.md"
    if out.with_suffix(".csv").exists():  # a later call adds its rows (e.g. more methods or seeds)
        old = pd.read_csv(out.with_suffix(".csv"))
        if "query_max_keypoints" not in old:  # rows measured before the budget existed: every keypoint
            old.insert(KEY.index("query_max_keypoints"), "query_max_keypoints", "all")
        old["query_max_keypoints"] = old["query_max_keypoints"].astype(str)
        table = table.astype({"query_max_keypoints": str})
        table = pd.concat([old, table]).drop_duplicates(KEY, keep="last")
    table.to_csv(out.with_suffix(".csv"), index=False)
    out.write_text(f"# Query matching variants ({args.split} queries of {args.dataset})\n\n"
                   "Written by `benchmarks/query_matching.py`; means per query, times in seconds for all the split's "
                   "queries (2 cores); recall in % (night; day where the split has day queries).\n\n" + table.to_markdown(index=False) + "\n")
    print(table.to_string(index=False))


if __name__ == "__main__":
    main()
