"""Absolute pose from 2D–3D matches through image pairs, as hloc's localize_sfm: a query
keypoint matched to a reference keypoint that observes a 3D point of the map gives a
2D–3D correspondence; pycolmap's LO-RANSAC + refinement estimates the pose."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .camera import Camera
from .geometry import Pose


@dataclass
class MapIndex:
    """A map as arrays: per reference image name, the 3D point id of each of its keypoints
    (−1 where none); the sorted point ids and their xyz (P×3)."""

    point_ids: dict[str, np.ndarray]
    ids: np.ndarray = field(repr=False)
    xyz: np.ndarray = field(repr=False)
    # The model's units in one metre (adaptloc.scale): poses are solved in metres, since
    # pycolmap's refinement stops at absolute tolerances, and returned in the model's units.
    units_per_metre: float = 1.0

    @classmethod
    def from_reconstruction(cls, rec, units_per_metre: float = 1.0) -> "MapIndex":
        point_ids = {}
        for image in rec.images.values():
            ids = np.array([p.point3D_id if p.has_point3D() else -1 for p in image.points2D], dtype=np.int64)
            point_ids[image.name] = ids
        ids = np.array(sorted(rec.points3D), dtype=np.int64)
        xyz = np.stack([rec.points3D[int(i)].xyz for i in ids]) if len(ids) else np.zeros((0, 3))
        return cls(point_ids, ids, xyz, units_per_metre)

    def observing(self) -> dict[str, np.ndarray]:
        """Per reference image, the indices of its keypoints that observe a map point: the
        only ones a 2D–3D correspondence can come from."""
        return {name: np.flatnonzero(ids >= 0) for name, ids in self.point_ids.items()}

    def rows(self, point_ids: np.ndarray) -> np.ndarray:
        """Row of each point id in `ids` / `xyz`."""
        return np.searchsorted(self.ids, point_ids)


@dataclass
class PoseEstimate:
    pose: Pose | None
    num_inliers: int
    num_correspondences: int
    keypoint_indices: np.ndarray  # query keypoint of each 2D–3D correspondence
    point3D_ids: np.ndarray
    inlier_mask: np.ndarray


def map_keypoints(model_path) -> dict[str, np.ndarray]:
    """`MapIndex.observing` of the COLMAP model in `model_path`."""
    import pycolmap

    return MapIndex.from_reconstruction(pycolmap.Reconstruction(str(model_path))).observing()


def correspondences_2d3d(matches_by_ref: dict[str, np.ndarray], index: MapIndex) -> tuple[np.ndarray, np.ndarray]:
    """(query keypoint index, 3D point id) of every match whose reference keypoint has a
    3D point; a query keypoint may take several points (kept, as hloc does without
    covisibility clustering), but each (keypoint, point) pair once."""
    kp, pid = [], []
    for ref, matches in matches_by_ref.items():
        ids = index.point_ids.get(ref)
        if ids is None or len(matches) == 0:
            continue
        p = ids[matches[:, 1]]
        valid = p >= 0
        kp.append(matches[valid, 0])
        pid.append(p[valid])
    if not kp:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    pairs = np.unique(np.stack([np.concatenate(kp), np.concatenate(pid)], 1), axis=0)
    return pairs[:, 0], pairs[:, 1]


def estimate_pose(
    camera: Camera,
    keypoints: np.ndarray,
    matches_by_ref: dict[str, np.ndarray],
    index: MapIndex,
    ransac_max_error: float = 12.0,
    seed: int = 0,
) -> PoseEstimate:
    """Pose of a query with N×2 `keypoints` (hloc pixel convention) from its matches
    (M×2 query/reference keypoint indices) to each reference image."""
    kp_idx, pids = correspondences_2d3d(matches_by_ref, index)
    return estimate_pose_from(camera, keypoints, kp_idx, pids, index, ransac_max_error, seed)


def estimate_pose_from(camera: Camera, keypoints: np.ndarray, kp_idx: np.ndarray, pids: np.ndarray, index: MapIndex,
                       ransac_max_error: float = 12.0, seed: int = 0) -> PoseEstimate:
    """Pose from given 2D–3D correspondences (query keypoint index, 3D point id)."""
    import pycolmap

    empty = PoseEstimate(None, 0, len(kp_idx), kp_idx, pids, np.zeros(len(kp_idx), bool))
    if len(kp_idx) < 4:
        return empty
    points2D = keypoints[kp_idx].astype(np.float64) + 0.5  # COLMAP: top-left pixel centre at 0.5
    points3D = index.xyz[index.rows(pids)] / index.units_per_metre  # in metres (/ 1.0 is exact: a metric map's bits)
    options = pycolmap.AbsolutePoseEstimationOptions()
    options.ransac.max_error = ransac_max_error
    options.ransac.random_seed = seed
    result = pycolmap.estimate_and_refine_absolute_pose(
        points2D, points3D, pycolmap.Camera(**camera.to_dict()), options, pycolmap.AbsolutePoseRefinementOptions()
    )
    if result is None:
        return empty
    cfw = result["cam_from_world"]
    pose = Pose(cfw.rotation.matrix(), cfw.translation * index.units_per_metre)
    mask = np.asarray(result["inlier_mask"], dtype=bool)
    return PoseEstimate(pose, int(result["num_inliers"]), len(kp_idx), kp_idx, pids, mask)


@dataclass
class QueryResult:
    name: str
    pose: Pose | None  # None: not localized and no fallback
    estimate: PoseEstimate
    fallback: bool  # the pose is the top retrieved reference image's
    num_matches: int  # 2D–2D matches over all pairs
    seconds: float


def localize_queries(
    views: list,
    pairs: dict[str, list[str]],
    features_path,
    matches_path,
    db_features_path,
    index: MapIndex,
    reference_poses: dict[str, Pose],
    *,
    ransac_max_error: float,
    min_inliers: int,
    fallback: str,
) -> list[QueryResult]:
    """Localize each query view through its pairs. A query without a pose (or with fewer
    than `min_inliers`) gets the pose of its top retrieved image if `fallback` is
    'top_retrieved', and none if it is 'none'."""
    import time

    from tqdm import tqdm

    from .io.h5 import open_h5, read_features, read_matches

    if fallback not in ("none", "top_retrieved"):
        raise ValueError(f"unknown fallback {fallback!r}; expected 'none' or 'top_retrieved'")
    results = []
    with open_h5(features_path) as fq, open_h5(matches_path) as fm:
        for view in tqdm(views, desc="localization", unit="query"):
            start = time.perf_counter()
            refs = pairs.get(view.name, [])
            keypoints = read_features(fq, view.name).keypoints
            matches = {r: read_matches(fm, view.name, r)[0] for r in refs}
            est = estimate_pose(view.camera, keypoints, matches, index, ransac_max_error)
            pose, used_fallback = est.pose, False
            if pose is None or est.num_inliers < min_inliers:
                pose = None
                if fallback == "top_retrieved" and refs:
                    pose, used_fallback = reference_poses[refs[0]], True
            results.append(QueryResult(view.name, pose, est, used_fallback, sum(len(m) for m in matches.values()),
                                       time.perf_counter() - start))
    return results


def write_localization_log(results: list[QueryResult], path, attrs: dict | None = None):
    """Per query: num_matches, num_correspondences (2D–3D), num_inliers, seconds,
    localized, fallback; inlier keypoint indices and their 3D point ids."""
    from .io.h5 import atomic_h5

    with atomic_h5(path, dict(stage="localization", **(attrs or {}))) as f:
        for r in results:
            e = r.estimate
            write_query_record(f, r.name, dict(
                num_matches=r.num_matches, num_correspondences=e.num_correspondences, num_inliers=e.num_inliers,
                seconds=r.seconds, localized=e.pose is not None and r.pose is not None and not r.fallback, fallback=r.fallback,
                inlier_keypoints=e.keypoint_indices[e.inlier_mask] if len(e.inlier_mask) else np.zeros(0, np.int64),
                inlier_point3D_ids=e.point3D_ids[e.inlier_mask] if len(e.inlier_mask) else np.zeros(0, np.int64)))
    return path


QUERY_RECORD = ("num_matches", "num_correspondences", "num_inliers", "seconds", "localized", "fallback",
                "inlier_keypoints", "inlier_point3D_ids")


def write_query_record(f, name: str, record: dict) -> None:
    """One query's group of the localization log, its datasets in QUERY_RECORD's order."""
    g = f.create_group(name)
    for key in QUERY_RECORD:
        g.create_dataset(key, data=record[key])


def run_localization(dataset, test_names: list[str], pairs: dict[str, list[str]], features_path, matches_path,
                     db_features_path, model_path, options: dict, poses_path, log_path, attrs: dict) -> list[QueryResult]:
    """Localize the test queries against the fixed map (in the dataset's units:
    `dataset.units_per_metre`); write the submission file and the per-query log."""
    import pycolmap

    from . import logger
    from .io.poses import write_poses

    index = MapIndex.from_reconstruction(pycolmap.Reconstruction(str(model_path)), dataset.units_per_metre)
    views = [dataset.view(n) for n in test_names]
    missing = [v.name for v in views if v.camera is None]
    if missing:
        raise ValueError(f"{dataset.root}: {len(missing)} test queries have no intrinsics ({', '.join(missing[:5])}); "
                         "list each with its camera in the dataset's query list (Aachen: queries/*_with_intrinsics.txt)")
    results = localize_queries(views, pairs, features_path, matches_path, db_features_path, index,
                               {v.name: v.pose for v in dataset.references}, ransac_max_error=options["ransac_max_error"],
                               min_inliers=options["min_inliers"], fallback=options["fallback"])
    poses = {dataset.submission_name(r.name): r.pose for r in results if r.pose is not None}
    write_poses(poses, poses_path)
    write_localization_log(results, log_path, attrs)
    n_loc = sum(r.pose is not None and not r.fallback for r in results)
    n_fb = sum(r.fallback for r in results)
    logger.info("%d of %d queries localized, %d by fallback, %d without pose; median %.0f inliers, %.3f s per query",
                n_loc, len(results), n_fb, len(results) - n_loc - n_fb,
                float(np.median([r.estimate.num_inliers for r in results])) if results else 0,
                float(np.mean([r.seconds for r in results])) if results else 0)
    return results
