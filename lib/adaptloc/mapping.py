"""Reference poses where a place has no model: pycolmap's incremental mapping on the
pipeline's own SIFT features and matches (pairs: every pair of a small set, VLAD
retrieval beyond `exhaustive_max_images`; the `mapping.max_keypoints` coarsest features of
each image matched, `stages.mapping_matches`), the largest reconstruction kept.

The model is in the reconstruction's own scale (no metric scale is known): distances in
its units are not metres.
"""
from __future__ import annotations

import itertools
import shutil
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from . import logger
from .datasets.base import DatasetError, View, first_names
from .io.colmap import publish_model
from .io.h5 import open_h5, read_features, read_matches


def exhaustive_pairs(names: list[str]) -> list[tuple[str, str]]:
    return [tuple(sorted(p)) for p in itertools.combinations(sorted(names), 2)]


def retrieval_pairs(features_path: Path, names: list[str], *, num_pairs: int, num_words: int, seed: int) -> list[tuple[str, str]]:
    """Each image with its `num_pairs` nearest others by VLAD of its SIFT descriptors over
    `num_words` k-means words of the set itself, each pair once."""
    from sklearn.cluster import MiniBatchKMeans  # here: importing sklearn costs every other stage a second

    from .retrieval import retrieve, vlad
    from .vocabulary import sample_descriptors

    sample, _ = sample_descriptors(features_path, len(names), 1000, seed)
    centres = MiniBatchKMeans(n_clusters=num_words, random_state=seed, batch_size=4096, n_init=3).fit(sample).cluster_centers_
    with open_h5(features_path) as f:
        # SIFT descriptors are uint8: as float, or their squares overflow in the word assignment.
        desc = np.stack([vlad(f[n]["descriptors"][()].T.astype(np.float32), centres.astype(np.float32))
                         for n in tqdm(names, desc="VLAD", unit="img")])
    ranked = retrieve(desc, desc, names, names, num_pairs + 1)  # +1: each image retrieves itself
    return sorted({tuple(sorted((a, b))) for a, b in ranked if a != b})


def mapping_pairs(names: list[str], features_path: Path, *, exhaustive_max_images: int, num_pairs: int, num_words: int,
                  seed: int) -> list[tuple[str, str]]:
    if len(names) <= exhaustive_max_images:
        pairs = exhaustive_pairs(names)
        logger.info("%d images <= mapping.exhaustive_max_images = %d: all %d pairs", len(names), exhaustive_max_images, len(pairs))
    else:
        pairs = retrieval_pairs(features_path, names, num_pairs=num_pairs, num_words=num_words, seed=seed)
        logger.info("%d images > mapping.exhaustive_max_images = %d: %d retrieved pairs (%d per image)",
                    len(names), exhaustive_max_images, len(pairs), num_pairs)
    return pairs


def camera_key(view: View, source: str, shared: bool) -> str:
    """Which images share one set of intrinsics in mapping: a configured folder's camera;
    with `shared`, the photos of one folder taken by one camera by their EXIF (the same
    make and model, size and focal length); else, and for a photo without an EXIF focal
    length (a messenger's or a web page's copy, whatever camera took it), one camera per
    image."""
    if source.startswith("config"):
        return source
    if not shared or not source.startswith("EXIF"):
        return view.name
    return f"{Path(view.name).parent}|{view.camera.to_line()}|{source}"


def _database(views, sources, prefix, features_path, matches_path, pairs, database_path, shared_cameras) -> dict[str, int]:
    """A COLMAP database of the views (names without `prefix`), their cameras grouped by
    `camera_key`, with our keypoints and raw matches."""
    import pycolmap

    db = pycolmap.Database.open(str(database_path))
    rec = pycolmap.Reconstruction()
    ids, camera_ids = {}, {}
    with open_h5(features_path) as ff:
        for image_id, view in enumerate(views, 1):
            source = sources.get(view.name, "")
            key = camera_key(view, source, shared_cameras)
            if key not in camera_ids:
                camera_ids[key] = len(camera_ids) + 1
                camera = pycolmap.Camera(camera_id=camera_ids[key], **view.camera.to_dict())
                camera.has_prior_focal_length = source.startswith(("EXIF", "config"))
                rec.add_camera_with_trivial_rig(camera)
                db.write_camera(camera, use_camera_id=True)
                db.write_rig(rec.rig(camera_ids[key]), use_rig_id=True)
            name = view.name[len(prefix):]
            ids[view.name] = image_id
            image = pycolmap.Image(name=name, camera_id=camera_ids[key], image_id=image_id)
            rec.add_image_with_trivial_frame(image)
            db.write_frame(rec.frame(image_id), use_frame_id=True)
            db.write_image(rec.image(image_id), use_image_id=True)
            # COLMAP puts the centre of the top-left pixel at (0.5, 0.5); our files at (0, 0).
            db.write_keypoints(image_id, read_features(ff, view.name).keypoints.astype(np.float32) + 0.5)
    with open_h5(matches_path) as fm:
        for name0, name1 in tqdm(pairs, desc="database matches", unit="pair"):
            m, _ = read_matches(fm, name0, name1)
            db.write_matches(ids[name0], ids[name1], m.astype(np.uint32))
    db.close()
    return ids


def largest_reconstruction(models: dict, names: list[str]):
    """The reconstruction with the most registered images of pycolmap's `models` (a scene
    that falls apart gives several), its registered image names, and every other name of
    `names` as unregistered; each model left out is named in the log with its images."""
    ordered = sorted(models.values(), key=lambda r: -r.num_reg_images())
    rec = ordered[0]
    registered = {rec.images[i].name for i in rec.reg_image_ids()}
    for k, other in enumerate(ordered[1:], 2):
        theirs = sorted(other.images[i].name for i in other.reg_image_ids())
        only = [n for n in theirs if n not in registered]  # models may share images (COLMAP's max_model_overlap)
        logger.warning("reconstruction %d of %d (%d images) is not used; its %d images outside the largest count as "
                       "unregistered: %s", k, len(ordered), len(theirs), len(only), ", ".join(only) or "none")
    return rec, registered, sorted(n for n in names if n not in registered)


def map_images(views: list[View], sources: dict[str, str], image_root: Path, features_path: Path, matches_path: Path,
               pairs: list[tuple[str, str]], output: Path, *, min_num_matches: int, min_inliers: int,
               init_min_num_inliers: int, init_min_tri_angle: float, ignore_redundant_points: bool, seed: int,
               shared_cameras: bool, refine_given_cameras: bool) -> Path:
    """Incremental mapping of `views` (all under `image_root`) into the COLMAP model
    `output/` (image names relative to `image_root`): matches verified by pycolmap's
    two-view geometry, then pycolmap.incremental_mapping; the largest reconstruction is
    written, every image outside it named in the log as unregistered. Cameras are grouped
    by `camera_key`; where every camera is given in the config, bundle adjustment holds
    their intrinsics fixed (COLMAP's ba_refine_* options) unless `refine_given_cameras`.

    The mapping runs on one thread, as the triangulation (`sfm.triangulate_model`): on two,
    the same inputs gave different models (Sacré-Cœur: one run in two), and one thread
    cost little (100 images of 1024 px: 265 s against 186–255 s on two)."""
    import pycolmap

    output, image_root = Path(output), Path(image_root)
    prefix = image_root.name + "/"
    folder = image_root
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp = output.with_name(output.name + ".tmp")  # a fixed name: what a killed run leaves is removed by the next
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        database = tmp / "database.db"
        _database(views, sources, prefix, features_path, matches_path, pairs, database, shared_cameras)
        with open(tmp / "pairs.txt", "w") as f:
            f.writelines(f"{a[len(prefix):]} {b[len(prefix):]}\n" for a, b in pairs)
        verify = pycolmap.TwoViewGeometryOptions()
        verify.min_num_inliers = min_inliers
        verify.ransac.random_seed = seed
        start = time.perf_counter()
        pycolmap.verify_matches(database, tmp / "pairs.txt", verify)
        db = pycolmap.Database.open(str(database))
        # Every verified pair has a row, the failed ones with no inliers: count those that passed.
        verified = sum(len(g.inlier_matches) >= min_inliers for g in db.read_two_view_geometries()[1])
        db.close()
        logger.info("geometric verification: %d of %d pairs with at least %d inliers (%.1f s)", verified, len(pairs),
                    min_inliers, time.perf_counter() - start)
        if verified == 0:
            raise DatasetError(f"{folder}: no pair of its {len(views)} images matches (no pair has {min_inliers} SIFT "
                               "matches consistent with one geometry); photos must overlap: add views between them")
        options = pycolmap.IncrementalPipelineOptions()
        options.min_num_matches = min_num_matches
        options.mapper.init_min_num_inliers = init_min_num_inliers
        options.mapper.init_min_tri_angle = init_min_tri_angle
        options.mapper.ba_global_ignore_redundant_points3D = ignore_redundant_points
        options.min_model_size = 3  # COLMAP's 10 would discard a small place's only model
        given = [sources.get(v.name, "").startswith("config") for v in views]
        if all(given) and not refine_given_cameras:
            options.ba_refine_focal_length = options.ba_refine_principal_point = options.ba_refine_extra_params = False
            logger.info("every camera is given in the config: bundle adjustment keeps their intrinsics")
        elif any(given) and not refine_given_cameras:
            logger.warning("%d of %d images have a camera given in the config, the others not: bundle adjustment refines "
                           "every camera (COLMAP's options are global); give every folder's camera to keep them",
                           sum(given), len(views))
        options.num_threads = 1
        options.random_seed = options.mapper.random_seed = seed
        (tmp / "sparse").mkdir()
        start = time.perf_counter()
        models = pycolmap.incremental_mapping(database, image_root, tmp / "sparse", options)
        seconds = time.perf_counter() - start
        if not models:
            raise DatasetError(f"{folder}: incremental mapping found no initial pair among {verified} matching pairs "
                               f"of its {len(views)} images; add photos with more overlap (a few metres apart, same scene)")
        rec, registered, unregistered = largest_reconstruction(models, [v.name[len(prefix):] for v in views])
        logger.info("mapping: %d of %d images registered, %d points, mean track length %.2f, mean reprojection error "
                    "%.3f px (%.1f s); units are the reconstruction's own, not metres",
                    len(registered), len(views), rec.num_points3D(), rec.compute_mean_track_length(),
                    rec.compute_mean_reprojection_error(), seconds)
        if unregistered:
            logger.warning("%d images unregistered (not in the map, not used as references): %s", len(unregistered),
                           ", ".join(unregistered))
        if len(registered) < 3:
            raise DatasetError(f"{folder}: mapping registered {len(registered)} of {len(views)} images "
                               f"({first_names(sorted(registered))}); a map needs at least 3: add overlapping photos")
        publish_model(rec, tmp, output)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return output
