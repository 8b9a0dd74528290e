"""SfM models from known reference poses: pycolmap's `triangulate_points` on a database
filled from our features and matches, with matches verified against the known poses."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from tqdm import tqdm

from . import logger
from .datasets.base import View
from .io.colmap import publish_model
from .io.h5 import open_h5, read_features, read_matches


class SfMError(RuntimeError):
    pass


def fundamental_from_poses(view0: View, view1: View) -> np.ndarray:
    """F with x1ᵀ F x0 = 0 for pixels (distortion ignored) of two posed views."""
    rel = view1.pose * view0.pose.inverse()
    tx = np.array([[0, -rel.t[2], rel.t[1]], [rel.t[2], 0, -rel.t[0]], [-rel.t[1], rel.t[0], 0]])
    E = tx @ rel.R
    return np.linalg.inv(view1.camera.K()).T @ E @ np.linalg.inv(view0.camera.K())


def sampson_error(F: np.ndarray, x0: np.ndarray, x1: np.ndarray) -> np.ndarray:
    """Sampson distance (pixels) of N correspondences x0, x1 (N×2) under F."""
    h0 = np.concatenate([x0, np.ones((len(x0), 1))], 1)
    h1 = np.concatenate([x1, np.ones((len(x1), 1))], 1)
    Fx0 = h0 @ F.T
    Ftx1 = h1 @ F
    num = np.sum(h1 * Fx0, 1) ** 2
    den = Fx0[:, 0] ** 2 + Fx0[:, 1] ** 2 + Ftx1[:, 0] ** 2 + Ftx1[:, 1] ** 2
    return np.sqrt(num / np.maximum(den, 1e-12))


def _build_inputs(views, features_path, matches_path, pairs, database_path, max_epipolar_error):
    """The posed, point-less reconstruction and the COLMAP database triangulation reads."""
    import pycolmap

    rec = pycolmap.Reconstruction()
    db = pycolmap.Database.open(str(database_path))
    ids = {}
    with open_h5(features_path) as ff:
        for image_id, view in enumerate(views, 1):
            ids[view.name] = image_id
            camera = pycolmap.Camera(camera_id=image_id, **view.camera.to_dict())
            rec.add_camera_with_trivial_rig(camera)
            # COLMAP puts the centre of the top-left pixel at (0.5, 0.5); our files at (0, 0).
            keypoints = read_features(ff, view.name).keypoints.astype(np.float64) + 0.5
            image = pycolmap.Image(name=view.name, keypoints=keypoints, camera_id=image_id, image_id=image_id)
            rec.add_image_with_trivial_frame(image, pycolmap.Rigid3d(pycolmap.Rotation3d(view.pose.R), view.pose.t))
            db.write_camera(camera, use_camera_id=True)
            db.write_rig(rec.rig(image_id), use_rig_id=True)
            db.write_frame(rec.frame(image_id), use_frame_id=True)
            db.write_image(rec.image(image_id), use_image_id=True)
            db.write_keypoints(image_id, keypoints.astype(np.float32))
    by_name = {v.name: v for v in views}
    n_raw = n_verified = 0
    with open_h5(matches_path) as fm, open_h5(features_path) as ff:
        for name0, name1 in tqdm(pairs, desc="verifying pairs", unit="pair"):
            m, _ = read_matches(fm, name0, name1)
            kp0 = read_features(ff, name0).keypoints[m[:, 0]]
            kp1 = read_features(ff, name1).keypoints[m[:, 1]]
            F = fundamental_from_poses(by_name[name0], by_name[name1])
            inliers = m[sampson_error(F, kp0.astype(np.float64), kp1.astype(np.float64)) <= max_epipolar_error]
            i0, i1 = ids[name0], ids[name1]
            db.write_matches(i0, i1, m.astype(np.uint32))
            geometry = pycolmap.TwoViewGeometry()
            geometry.config = pycolmap.TwoViewGeometryConfiguration.CALIBRATED
            geometry.inlier_matches = inliers.astype(np.uint32)
            db.write_two_view_geometry(i0, i1, geometry)
            n_raw, n_verified = n_raw + len(m), n_verified + len(inliers)
    db.close()
    logger.info("geometric verification against the known poses: %d of %d matches kept (%.1f%%)", n_verified, n_raw, 100 * n_verified / max(n_raw, 1))
    return rec


def model_statistics(rec) -> dict:
    return dict(
        num_points3D=rec.num_points3D(),
        mean_track_length=float(rec.compute_mean_track_length()) if rec.num_points3D() else 0.0,
        mean_reprojection_error=float(rec.compute_mean_reprojection_error()) if rec.num_points3D() else float("nan"),
        num_images=rec.num_reg_images(),
    )


def triangulate_model(
    views: list[View],
    image_root: Path,
    features_path: Path,
    matches_path: Path,
    pairs: list[tuple[str, str]],
    output: Path,
    *,
    max_epipolar_error: float,
    min_points: int,
    min_tri_angle: float,
    max_reproj_error: float,
) -> Path:
    """Triangulate a COLMAP model of `views` (poses kept fixed) into `output/`; points
    under `min_tri_angle` degrees or above `max_reproj_error` pixels are filtered.

    Raises SfMError if fewer than `min_points` 3D points result: training on a model that
    small would learn from nothing.

    Runs on one thread: with two, the bundle adjustment's reductions ran in a thread-dependent
    order and every run wrote different last bits (the demo's 12 s triangulation takes the
    same time on one), which training then amplified into different networks.
    """
    import pycolmap

    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    # A fixed name beside the output, not a random one: what a killed run leaves there
    # (database, partial model) is removed by the next run instead of staying forever.
    tmp = output.with_name(output.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        rec = _build_inputs(views, features_path, matches_path, pairs, tmp / "database.db", max_epipolar_error)
        options = pycolmap.IncrementalPipelineOptions()
        options.num_threads = 1
        # Points seen under small angles or reprojecting badly are filtered after
        # triangulation (COLMAP's defaults: 1.5°, 4 px; the pipeline's: sfm in the schema).
        options.mapper.filter_min_tri_angle = options.triangulation.min_angle = min_tri_angle
        options.mapper.filter_max_reproj_error = max_reproj_error
        options.triangulation.merge_max_reproj_error = options.triangulation.complete_max_reproj_error = max_reproj_error
        rec = pycolmap.triangulate_points(rec, tmp / "database.db", image_root, tmp / "model", options=options)
        stats = model_statistics(rec)
        logger.info(
            "model: %d images, %d points, mean track length %.2f, mean reprojection error %.3f px",
            stats["num_images"], stats["num_points3D"], stats["mean_track_length"], stats["mean_reprojection_error"],
        )
        if stats["num_points3D"] < min_points:
            raise SfMError(
                f"triangulation gave {stats['num_points3D']} 3D points (< sfm.min_points = {min_points}): "
                "too few to localize or train with; check the features and pairs of this model"
            )
        publish_model(rec, tmp, output)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return output
