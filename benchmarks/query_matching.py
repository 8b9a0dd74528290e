"""What matching the queries only to the reference keypoints that observe a map point
changes (`matching.map_keypoints_only`): matching time, 2D–2D matches, 2D–3D
correspondences, inliers and pose recall, each method on the demo's existing features.

Only a reference keypoint with a 3D point can give a 2D–3D correspondence, but mutual
nearest neighbours over fewer candidates is not the same relation: a query keypoint
whose nearest reference keypoint has no 3D point may now match one that has. So this
is measured, not assumed. Runs the pipeline's own stages (`adaptloc.stages`) on
results/demo's files (run `make demo` first) into a temporary folder; decide on the
validation images (`--split val`), confirm on the test queries (`--split test`).

    python benchmarks/map_keypoints.py --split val [--methods pretrained finetune ours paper]
"""
import numpy as np  # noqa: I001  (before pycolmap: docs/design.md, "Dependencies")

import argparse
import tempfile
import time
from pathlib import Path

import h5py
import pandas as pd
import torch

from adaptloc import stages
from adaptloc.config import load_config

HERE = Path(__file__).resolve().parent
RESULTS = HERE.parent / "results" / "demo"
THREADS = 2


def localization_counts(log: Path) -> dict:
    rows = []
    with h5py.File(log, "r") as f:  # one group per query, nested by its path
        f.visititems(lambda _, g: rows.append({k: g[k][()] for k in ("num_matches", "num_correspondences", "num_inliers", "seconds")})
                     if isinstance(g, h5py.Group) and "num_inliers" in g else None)
    out = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    out["localization_s"] = out.pop("seconds") * len(rows)
    return out


def measure(config: dict, method: str, split: str, restrict: bool, tmp: Path) -> dict:
    backbone = config["datasets"]["demo"].get("backbone", "xfeat")
    c = config["datasets"]["demo"]
    dataset = dict(name="demo", type=c["type"], root=str(HERE.parent / c["root"]), target_conditions=c["target_conditions"])
    role, queries = ("val", "validation") if split == "val" else ("test", "queries")
    features = RESULTS / "features" / f"{method}-{queries}.h5"
    if method == "pretrained" and split == "val":
        features = RESULTS / "features" / "pretrained-queries.h5"  # holds every query's pretrained features
    db, model = RESULTS / "features" / f"{backbone}-db.h5", RESULTS / "sfm" / backbone
    pairs, split_file = RESULTS / "pairs" / "queries.txt", RESULTS / "splits.csv"
    tag = f"{method}-{split}-{'map' if restrict else 'all'}"
    start = time.perf_counter()
    stages.query_matches(queries=features, db=db, model=model, pairs=pairs, split=split_file, splits=[role],
                         num_pairs=config["localization"]["num_pairs"], min_similarity=config["matching"]["min_similarity"],
                         map_keypoints_only=restrict, device="cpu", method=method, matcher="mnn", threads=THREADS,
                         shard=None, output=tmp / f"{tag}.h5")
    seconds = time.perf_counter() - start
    stages.localize(dataset=dataset, method=method, split=split_file, splits=[role], features=features,
                    matches=tmp / f"{tag}.h5", pairs=pairs, db=db, model=model, options=config["localization"], shard=None,
                    poses=tmp / f"{tag}.txt", log=tmp / f"{tag}-log.h5")
    stages.evaluate(dataset=dataset, method=method, split=split_file, splits=[role], poses=tmp / f"{tag}.txt",
                    thresholds=config["evaluation"]["thresholds"], recall=tmp / f"{tag}.csv", errors=tmp / f"{tag}-errors.csv")
    recall = pd.read_csv(tmp / f"{tag}.csv")
    night = recall[recall.condition != "day"].sort_values("threshold_m")
    return dict(method=method, split=split, map_keypoints_only=restrict, matching_s=round(seconds, 1),
                **{k: round(v, 1) for k, v in localization_counts(tmp / f"{tag}-log.h5").items()},
                **{f"night_{r.threshold_m:g}m": r.recall for r in night.itertuples()})


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--split", choices=["val", "test"], required=True)
    parser.add_argument("--methods", nargs="*", default=["pretrained", "finetune", "ours", "paper"])
    parser.add_argument("--settings", nargs="*", choices=["all", "map"], default=["all", "map"],
                        help="all: every reference keypoint (hloc); map: those that observe a map point")
    args = parser.parse_args()
    torch.set_num_threads(THREADS)
    config = load_config()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for method in args.methods:
            for restrict in [s == "map" for s in args.settings]:
                rows.append(measure(config, method, args.split, restrict, Path(tmp)))
                print(rows[-1], flush=True)
    table = pd.DataFrame(rows)
    out = HERE / f"map_keypoints_{args.split}.md"
    if out.with_suffix(".csv").exists():  # a later call adds its rows (e.g. more methods or seeds)
        old = pd.read_csv(out.with_suffix(".csv"))
        table = pd.concat([old, table]).drop_duplicates(["method", "split", "map_keypoints_only"], keep="last")
    table.to_csv(out.with_suffix(".csv"), index=False)
    out.write_text(f"# Query matching onto map keypoints only ({args.split} queries of the demo)\n\n"
                   "Written by `benchmarks/map_keypoints.py`; means per query; recall in % (night).\n\n"
                   + table.to_markdown(index=False) + "\n")
    print(table.to_string(index=False))


if __name__ == "__main__":
    main()
