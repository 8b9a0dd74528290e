"""Mapping a place from scratch: our stages against pycolmap's own pipeline, and the
camera centres against ground truth.

Renders N reference images of the synthetic town square (adaptloc.datasets.synthetic, exact
poses) at the given size, lays them out as a place of one's own (reference/), then times

  ours      SIFT features (pycolmap's extractor, our files), pairs (all of them up to
            mapping.exhaustive_max_images, else VLAD retrieval), our SIFT matching, and the
            mapping stage (pycolmap verification + incremental mapping)
  pycolmap  pycolmap.extract_features + match_exhaustive (or match_image_pairs on ours'
            retrieved pairs) + incremental_mapping, at ours' feature count and mapper options

and prints registered images and the camera centres' error after a similarity alignment
(pycolmap.estimate_sim3d) as a percentage of the scene's extent (largest distance between
ground-truth centres). With a folder instead (--images), only the times and registration.
Each run's row is appended to benchmarks/mapping.csv with the date, the machine and the
mapping options it ran with.

    python benchmarks/mapping.py --num 20 --width 1024 --height 768
    python benchmarks/mapping.py --images ../shared/data/sacre_coeur_hloc/mapping
"""
from adaptloc.config import load_config  # noqa: I001
from adaptloc.reproducibility import run_under

run_under(load_config()["cpu_isa"])  # the pipeline's CPU controls (restarts the process), before numpy and torch load

import numpy as np  # noqa: I001  (before pycolmap: docs/design.md, "Dependencies")

import argparse
import datetime
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import pandas as pd

from adaptloc import stages

THREADS = 2


def centre_error(estimated: dict, truth: dict) -> tuple[float, float]:
    """Median and max camera-centre error (% of the ground truth's extent) after the
    similarity that best maps the estimated centres onto the true ones."""
    import pycolmap

    names = sorted(set(estimated) & set(truth))
    src, tgt = np.array([estimated[n] for n in names]), np.array([truth[n] for n in names])
    sim = pycolmap.estimate_sim3d(src, tgt)
    err = np.linalg.norm(np.array([sim * p for p in src]) - tgt, axis=1)
    extent = max(np.linalg.norm(a - b) for a in tgt for b in tgt)
    return float(100 * np.median(err) / extent), float(100 * err.max() / extent)


def ours(root: Path, work: Path, config: dict) -> tuple[dict, Path]:
    """Seconds of each of ours' stages (and their sum), and the mapped model's folder."""
    ds = dict(name="bench", type="colmap", root=str(root), target_conditions=["night"], model=None, cameras={})
    features, pairs, matches = work / "sift-mapping.h5", work / "pairs.txt", work / "matches.h5"
    steps = dict(
        sift=lambda: stages.reference_features(dataset=ds, backbone="sift", options=config["backbones"]["sift"], device="cpu",
                                               threads=THREADS, shard=None, output=features),
        pairs=lambda: stages.mapping_pairs(dataset=ds, features=features, options=config["mapping"], output=pairs),
        matching=lambda: stages.mapping_matches(features=features, pairs=pairs, max_keypoints=config["mapping"]["max_keypoints"],
                                                device="cpu", threads=THREADS, output=matches),
        mapping=lambda: stages.mapping(dataset=ds, features=features, matches=matches, pairs=pairs, options=config["mapping"],
                                       output=work / "mapped"))
    seconds = {}
    for name, step in steps.items():
        start = time.perf_counter()
        step()
        seconds[name] = round(time.perf_counter() - start, 1)
    return seconds | dict(total=round(sum(seconds.values()), 1)), work / "mapped"


def theirs(images: Path, work: Path, config: dict, pairs: Path):
    """pycolmap's own extraction, matching and mapping, on what ours uses: the same SIFT
    budget (max_num_features, which COLMAP does not hold exactly: it keeps more), the
    same pairs (every pair, or ours' retrieved ones), the mapper with ours' options but on
    both cores (ours maps on one, for reproducibility)."""
    import pycolmap

    work.mkdir()
    start = time.perf_counter()
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = THREADS
    extraction.sift.max_num_features = config["mapping"]["max_keypoints"] or config["backbones"]["sift"]["max_keypoints"]
    pycolmap.extract_features(work / "database.db", images, extraction_options=extraction, device=pycolmap.Device.cpu)
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = THREADS
    if len(list(images.iterdir())) <= config["mapping"]["exhaustive_max_images"]:
        pycolmap.match_exhaustive(work / "database.db", matching_options=matching, device=pycolmap.Device.cpu)
    else:
        prefix = "reference/"  # ours' names are relative to the place's root
        (work / "pairs.txt").write_text("".join(" ".join(n.removeprefix(prefix) for n in line.split()) + "\n"
                                                for line in pairs.read_text().splitlines()))
        pycolmap.match_image_pairs(work / "database.db", matching_options=matching,
                                   pairing_options=pycolmap.ImportedPairingOptions(match_list_path=str(work / "pairs.txt")),
                                   device=pycolmap.Device.cpu)
    options = pycolmap.IncrementalPipelineOptions()
    options.min_model_size, options.num_threads = 3, THREADS
    options.mapper.ba_global_ignore_redundant_points3D = config["mapping"]["ignore_redundant_points"]
    models = pycolmap.incremental_mapping(work / "database.db", images, work, options)
    seconds = time.perf_counter() - start
    return seconds, max(models.values(), key=lambda r: r.num_reg_images()) if models else None


def centres(rec) -> dict:
    return {Path(i.name).name: i.projection_center() for i in rec.images.values() if i.has_pose}


def log_row(row: dict, options: dict) -> None:
    from table import machine

    flat = {k: v for k, v in row.items() if not isinstance(v, dict)}
    flat |= {f"ours_{k}_s": v for k, v in row["ours_stages_s"].items() if k != "total"}
    flat |= {k: options[k] for k in ("max_keypoints", "ignore_redundant_points", "num_pairs", "exhaustive_max_images")}
    flat |= dict(date=datetime.date.today().isoformat(), machine=machine())
    path = Path(__file__).resolve().parent / "mapping.csv"
    old = pd.read_csv(path) if path.exists() else pd.DataFrame()
    pd.concat([old, pd.DataFrame([flat])], ignore_index=True).to_csv(path, index=False)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num", type=int, default=20, help="synthetic reference images")
    parser.add_argument("--width", type=int, default=1024)
    parser.add_argument("--height", type=int, default=768)
    parser.add_argument("--images", type=Path, help="map this folder instead (no ground truth)")
    parser.add_argument("--skip-pycolmap", action="store_true")
    args = parser.parse_args()
    import pycolmap

    config = load_config()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        truth = {}
        if args.images:
            images = args.images.resolve()
        else:
            from adaptloc.datasets.synthetic import generate

            generate(tmp / "synthetic", dict(preset="tiny", seed=0, width=args.width, height=args.height, num_reference=args.num,
                                             num_day_queries=1, num_night_queries=1, workers=THREADS))
            images = tmp / "synthetic" / "images_upright" / "db"
            gt = pycolmap.Reconstruction(str(tmp / "synthetic" / "3D-models" / "aachen_v_1_1"))
            truth = centres(gt)
        root = tmp / "place"
        (root / "night").mkdir(parents=True)
        os.symlink(images, root / "reference")
        first = sorted(p for p in images.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))[0]
        shutil.copy(first, root / "night" / first.name)  # the adapter wants a target condition
        (tmp / "ours").mkdir()
        seconds, model = ours(root, tmp / "ours", config)
        rec = pycolmap.Reconstruction(str(model))
        row = dict(images=len(list(images.iterdir())), size=f"{args.width}x{args.height}" if not args.images else "as is",
                   ours_s=seconds["total"], ours_stages_s=seconds, ours_registered=rec.num_reg_images(), ours_points=rec.num_points3D())
        if truth:
            row["ours_centre_error_pct_median"], row["ours_centre_error_pct_max"] = map(lambda x: round(x, 3), centre_error(centres(rec), truth))
        if not args.skip_pycolmap:
            seconds, theirs_rec = theirs(images, tmp / "pycolmap", config, tmp / "ours" / "pairs.txt")
            row |= dict(pycolmap_s=round(seconds, 1), pycolmap_registered=theirs_rec.num_reg_images() if theirs_rec else 0)
            if truth and theirs_rec:
                row["pycolmap_centre_error_pct_median"], row["pycolmap_centre_error_pct_max"] = map(
                    lambda x: round(x, 3), centre_error(centres(theirs_rec), truth))
        print(json.dumps(row))
        log_row(row, config["mapping"])


if __name__ == "__main__":
    main()
