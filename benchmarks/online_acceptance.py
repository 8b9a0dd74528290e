"""The online acceptance rule on the few-shot images, which are no test queries: how many
it accepts and how many of those are right, for several agreement thresholds of the
split-half check. The pretrained network localizes the train and validation images of
each target condition through the pipeline's own files (pretrained query features, their
matches to the retrieved references, the learned map), as round 1 of the zero-shot
stream localizes its queries; the ground truth is read only to count right and wrong.
Each agreement is measured twice from the same halves: the whole rule (each half with
`online.half_min_inliers` inliers, the halves and the accepted pose agreeing) and the
halves' agreement alone (the rule before the half minimum and the pose check).

    python benchmarks/online_acceptance.py --results results/demo --dataset demo
"""
from adaptloc.config import load_config  # noqa: I001
from adaptloc.reproducibility import run_under

run_under(load_config()["cpu_isa"])  # the pipeline's CPU controls (restarts the process), before numpy and torch load

import numpy as np  # noqa: I001  (before pycolmap: pycolmap must not load its own libraries first)

import argparse
import tempfile
from pathlib import Path

import pandas as pd

from adaptloc.datasets import load_dataset
from adaptloc.io.pairs import read_pairs
from adaptloc.localization import run_localization
from adaptloc.online import RIGHT, accept_round
from adaptloc.pairs import pairs_by_query
from adaptloc.splits import read_split

HERE = Path(__file__).resolve().parent
AGREEMENTS = [(0.1, 1.0), (0.25, 2.0), (0.5, 5.0), (1.0, 10.0), (1e9, 180.0)]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=Path("results/demo"))
    parser.add_argument("--dataset", default="demo")
    parser.add_argument("--config", type=Path, nargs="*", default=[])
    parser.add_argument("--out", type=Path, default=HERE / "online_acceptance")
    args = parser.parse_args()
    config = load_config(*args.config)
    d = config["datasets"][args.dataset]
    dataset = load_dataset(name=args.dataset, type=d["type"], root=d["root"], target_conditions=d["target_conditions"])
    backbone = d["backbone"]
    r = args.results
    split = read_split(r / "splits.csv")
    pairs = pairs_by_query(read_pairs(r / "pairs" / "queries.txt"), config["localization"]["num_pairs"])
    online = config["online"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for condition in d["target_conditions"]:
            names = split[(split.condition == condition) & (split.split != "test")].name.tolist()
            poses, log = Path(tmp) / f"{condition}.txt", Path(tmp) / f"{condition}.h5"
            run_localization(dataset, names, pairs, r / "features" / "pretrained-queries.h5",
                             r / "matches" / "pretrained-registration.h5", r / "features" / f"{backbone}-db.h5",
                             r / "sfm" / backbone, config["localization"], poses, log, attrs={})
            for agreement in AGREEMENTS:
                accepted = accept_round(dataset, names, condition, 0, pairs, r / "features" / "pretrained-queries.h5",
                                        r / "matches" / "pretrained-registration.h5", poses, log, r / "sfm" / backbone,
                                        min_inliers=online["min_inliers"], half_min_inliers=online["half_min_inliers"],
                                        agreement=agreement, ransac_max_error=config["localization"]["ransac_max_error"],
                                        pseudo_validation=0.0, seed=online["order_seed"])
                halves_only = [a.localized and a.num_inliers >= online["min_inliers"] and a.half_dt_m <= agreement[0]
                               and a.half_dr_deg <= agreement[1] for a in accepted]
                for rule, kept in (("whole rule", [a.accepted for a in accepted]), ("halves agree", halves_only)):
                    ok = [a for a, k in zip(accepted, kept) if k]
                    right = sum(a.error_m <= RIGHT[0] and a.error_deg <= RIGHT[1] for a in ok)
                    correct_all = sum(a.localized and a.error_m <= RIGHT[0] and a.error_deg <= RIGHT[1] for a in accepted)
                    rows.append(dict(condition=condition, rule=rule, agreement_m=agreement[0], agreement_deg=agreement[1],
                                     images=len(names), localized=sum(a.localized for a in accepted),
                                     min_inliers=sum(a.num_inliers >= online["min_inliers"] for a in accepted),
                                     right_localized=correct_all, accepted=len(ok), accepted_right=right,
                                     precision=right / len(ok) if ok else np.nan))
    table = pd.DataFrame(rows)
    args.out.with_suffix(".csv").write_text(table.to_csv(index=False, float_format="%.3g"))
    lines = [f"Acceptance rule on the few-shot train + val images ({args.results}), pretrained {backbone}; "
             f"right = within {RIGHT[0]:g} m, {RIGHT[1]:g}° of ground truth; '≥ min_inliers' is the inlier threshold "
             f"alone; agreement 'none' only asks both halves for a pose; 'whole rule' also asks each half for "
             f"{online['half_min_inliers']} inliers and the accepted pose to agree with both halves.", "",
             "| condition | rule | agreement | images | localized | right | ≥ min_inliers | accepted | accepted right | precision |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for t in rows:
        agree = "none" if t["agreement_m"] > 1e6 else f"{t['agreement_m']:g} m, {t['agreement_deg']:g}°"
        lines.append(f"| {t['condition']} | {t['rule']} | {agree} | {t['images']} | {t['localized']} | {t['right_localized']} | "
                     f"{t['min_inliers']} | {t['accepted']} | {t['accepted_right']} | {t['precision']:.2f} |")
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
