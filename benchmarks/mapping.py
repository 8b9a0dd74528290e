"""Mapping a place from scratch: our stages against pycolmap's own pipeline, and the
camera centres against ground truth.

Renders N reference images of the synthetic town square (adaptloc.datasets.synthetic, exact
poses) at the given size, lays them out as a place of one's own (reference/), then times

  ours      SIFT features (pycolmap's extractor, our files), pairs (all of them up to
            mapping.exhaustive_max_images, else VLAD retrieval), our SIFT matching, and the
            mapping stage (pycolmap verification + incremental mapping)
  pycolmap  pycolmap.extract_features + match_exhaustive (or nothing else) + incremental_mapping

and prints registered images and the camera centres' error after a similarity alignment
(pycolmap.estimate_sim3d) as a percentage of the scene's extent (largest distance between
ground-truth centres). With a folder instead (--images), only the times and registration.

    python benchmarks/mapping.py --num 20 --width 1024 --height 768
    python benchmarks/mapping.py --images ../shared/data/sacre_coeur_hloc/mapping
"""
import numpy as np  # noqa: I001  (before pycolmap: docs/design.md, "Dependencies")

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from adaptloc import stages
from adaptloc.config import load_config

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


def ours(root: Path, work: Path, config: dict) -> tuple[float, Path]:
    ds = dict(name="bench", type="colmap", root=str(root), target_conditions=["night"], model=None, cameras={})
    start = time.perf_counter()
    stages.reference_features(dataset=ds, backbone="sift", options=config["backbones"]["sift"], device="cpu",
                              threads=THREADS, shard=None, output=work / "sift-mapping.h5")
    stages.mapping_pairs(dataset=ds, features=work / "sift-mapping.h5", options=config["mapping"], output=work / "pairs.txt")
    stages.reference_matches(features=work / "sift-mapping.h5", pairs=work / "pairs.txt", backbone="sift", min_similarity=None,
                             device="cpu", threads=THREADS, shard=None, output=work / "matches.h5")
    stages.mapping(dataset=ds, features=work / "sift-mapping.h5", matches=work / "matches.h5", pairs=work / "pairs.txt",
                   options=config["mapping"], threads=THREADS, output=work / "mapped")
    return time.perf_counter() - start, work / "mapped"


def theirs(images: Path, work: Path, config: dict):
    import pycolmap

    work.mkdir()
    start = time.perf_counter()
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = THREADS
    extraction.sift.max_num_features = config["backbones"]["sift"]["max_keypoints"]
    pycolmap.extract_features(work / "database.db", images, extraction_options=extraction, device=pycolmap.Device.cpu)
    pycolmap.match_exhaustive(work / "database.db", device=pycolmap.Device.cpu)
    options = pycolmap.IncrementalPipelineOptions()
    options.min_model_size, options.num_threads = 3, THREADS
    models = pycolmap.incremental_mapping(work / "database.db", images, work, options)
    seconds = time.perf_counter() - start
    return seconds, max(models.values(), key=lambda r: r.num_reg_images()) if models else None


def centres(rec) -> dict:
    return {Path(i.name).name: i.projection_center() for i in rec.images.values() if i.has_pose}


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
                   ours_s=round(seconds, 1), ours_registered=rec.num_reg_images(), ours_points=rec.num_points3D())
        if truth:
            row["ours_centre_error_pct_median"], row["ours_centre_error_pct_max"] = map(lambda x: round(x, 3), centre_error(centres(rec), truth))
        if not args.skip_pycolmap:
            seconds, theirs_rec = theirs(images, tmp / "pycolmap", config)
            row |= dict(pycolmap_s=round(seconds, 1), pycolmap_registered=theirs_rec.num_reg_images() if theirs_rec else 0)
            if truth and theirs_rec:
                row["pycolmap_centre_error_pct_median"], row["pycolmap_centre_error_pct_max"] = map(
                    lambda x: round(x, 3), centre_error(centres(theirs_rec), truth))
        print(json.dumps(row))


if __name__ == "__main__":
    main()
