"""Registration of the few-shot target images against the SIFT model: an image is kept
for training only with at least `min_inliers` PnP inliers (paper: 15) and, with
`verify`, only if an independent check agrees: the SIFT pose must explain at least
`min_inliers` 2D–3D matches of the pretrained learned features against the learned map
(reprojection error below the same RANSAC threshold). It reads no ground truth and adds
no threshold of its own. It removes poses that the learned features do not support
(such as the ~167° flips the 15-inlier rule kept on an earlier demo split); it cannot
remove a wrong pose that both feature types agree on (a symmetric place: one on the
current demo split, 51 m off), and it rejects a right pose where the learned features
fail (one validation image there). Counts: docs/results.md."""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from . import logger
from .datasets.base import View
from .geometry import Pose, pose_errors
from .io.h5 import atomic_h5, open_h5, read_features, read_matches
from .correspondences import project
from .localization import MapIndex, correspondences_2d3d, estimate_pose


@dataclass
class Registration:
    name: str
    split: str  # train | val
    pose: Pose | None  # as registered against the SIFT model
    num_inliers: int
    num_correspondences: int
    kept: bool
    reason: str  # why it was rejected ('' when kept)
    training_pose: Pose | None  # the pose training uses: registered, or ground truth with refine_with_gt
    learned_support: int = -1  # learned-feature 2D–3D matches the SIFT pose explains (−1: not checked)


@dataclass
class LearnedCheck:
    """What the second check reads: the pretrained learned features of the images, their
    matches to the retrieved reference images, and the learned map."""

    features_path: Path
    matches_path: Path
    model_path: Path
    num_pairs: int


def learned_support(camera, pose: Pose, keypoints: np.ndarray, matches: dict[str, np.ndarray], index: MapIndex,
                    max_error: float) -> int:
    """Number of 2D–3D correspondences (learned matches through the learned map) whose
    3D point projects within `max_error` pixels of its keypoint under `pose`."""
    kp_idx, pids = correspondences_2d3d(matches, index)
    if len(kp_idx) == 0:
        return 0
    uv, z = project(camera, pose, index.xyz[index.rows(pids)])
    err = np.linalg.norm(uv - keypoints[kp_idx], axis=1)
    return int(np.sum((z > 0) & (err <= max_error)))


def register_images(
    views: list[View],
    splits: dict[str, str],
    pairs: dict[str, list[str]],
    features_path: Path,
    matches_path: Path,
    model_path: Path,
    *,
    min_inliers: int,
    refine_with_gt: bool,
    ransac_max_error: float,
    learned: LearnedCheck | None,
    units_per_metre: float = 1.0,
) -> list[Registration]:
    """Localize each view with SIFT against the SIFT model (in its units: `units_per_metre`,
    adaptloc.scale), apply the inlier filter and, with `learned`, the learned-feature check
    (`learned_support` >= min_inliers)."""
    import pycolmap

    index = MapIndex.from_reconstruction(pycolmap.Reconstruction(str(model_path)), units_per_metre)
    check = MapIndex.from_reconstruction(pycolmap.Reconstruction(str(learned.model_path))) if learned else None
    results = []
    with contextlib.ExitStack() as stack:
        ff, fm = (stack.enter_context(open_h5(p)) for p in (features_path, matches_path))
        if learned:
            lf, lm = (stack.enter_context(open_h5(p)) for p in (learned.features_path, learned.matches_path))
        for view in tqdm(views, desc="registration", unit="img"):
            keypoints = read_features(ff, view.name).keypoints
            matches = {ref: read_matches(fm, view.name, ref)[0] for ref in pairs.get(view.name, [])}
            est = estimate_pose(view.camera, keypoints, matches, index, ransac_max_error)
            support = -1
            if est.pose is None:
                reason = "no 2D-3D correspondences" if est.num_correspondences < 4 else "pose estimation failed"
            elif est.num_inliers < min_inliers:
                reason = f"{est.num_inliers} inliers < {min_inliers}"
            else:
                reason = ""
                if learned:
                    refs = pairs.get(view.name, [])[: learned.num_pairs]
                    support = learned_support(view.camera, est.pose, read_features(lf, view.name).keypoints,
                                              {r: read_matches(lm, view.name, r)[0] for r in refs}, check, ransac_max_error)
                    if support < min_inliers:
                        reason = f"SIFT pose explains {support} learned-feature matches < {min_inliers}"
            kept = not reason
            training_pose = (view.pose if refine_with_gt and view.pose is not None else est.pose) if kept else None
            results.append(Registration(view.name, splits[view.name], est.pose, est.num_inliers, est.num_correspondences,
                                        kept, reason, training_pose, support))
    log_summary(results, {v.name: v.pose for v in views}, min_inliers)
    return results


def log_summary(results: list[Registration], truth: dict[str, Pose | None], min_inliers: int,
                correct: tuple[float, float] = (5.0, 10.0)) -> None:
    """Per split: images passing each check; where ground truth exists (synthetic data),
    how many kept and rejected images are right (within `correct` metres, degrees)."""
    for split in ("train", "val"):
        part = [r for r in results if r.split == split]
        first = [r for r in part if r.pose is not None and r.num_inliers >= min_inliers]
        logger.info("%s: %d of %d images pass the inlier filter, %d are kept after the learned-feature check",
                    split, len(first), len(part), sum(r.kept for r in part))
        known = [r for r in first if truth.get(r.name) is not None]
        if known:
            right = {r.name for r in known if max(np.array(pose_errors(r.pose, truth[r.name])) / correct) <= 1}
            for kept in (True, False):
                group = [r for r in known if r.kept == kept]
                logger.info("  %s, ground truth within %g m, %g°: %d right, %d wrong", "kept" if kept else "rejected by the check",
                            *correct, sum(r.name in right for r in group), sum(r.name not in right for r in group))
    for r in results:
        err = ""
        if r.pose is not None and truth.get(r.name) is not None:
            dt, dr = pose_errors(r.pose, truth[r.name])
            err = f", error vs ground truth {dt:.2f} m {dr:.2f}°"
        support = f", learned support {r.learned_support:4d}" if r.learned_support >= 0 else ""
        logger.info("  %-5s %-50s %4d inliers / %5d 2D-3D%s  %s%s", r.split, r.name, r.num_inliers, r.num_correspondences, support,
                    "kept" if r.kept else f"rejected: {r.reason}", err)


def _write_pose(g: h5py.Group, prefix: str, pose: Pose | None) -> None:
    if pose is not None:
        g.create_dataset(f"{prefix}qvec", data=pose.qvec)
        g.create_dataset(f"{prefix}tvec", data=pose.t)


def write_registrations(results: list[Registration], path: Path, attrs: dict | None = None) -> Path:
    """One group per image: qvec/tvec (registered, world-to-camera, w first),
    training_qvec/training_tvec (the pose training uses), num_inliers, learned_support
    (−1: not checked), kept; attributes split and reason."""
    with atomic_h5(path, dict(stage="registration", **(attrs or {}))) as f:
        for r in results:
            g = f.create_group(r.name)
            _write_pose(g, "", r.pose)
            _write_pose(g, "training_", r.training_pose)
            g.create_dataset("num_inliers", data=r.num_inliers)
            g.create_dataset("num_correspondences", data=r.num_correspondences)
            g.create_dataset("kept", data=r.kept)
            g.create_dataset("learned_support", data=r.learned_support)
            g.attrs["split"] = r.split
            g.attrs["reason"] = r.reason
    return Path(path)


def read_registrations(path: Path) -> list[Registration]:
    def pose(g, prefix):
        return Pose.from_qvec(g[f"{prefix}qvec"][()], g[f"{prefix}tvec"][()]) if f"{prefix}qvec" in g else None

    out = []
    with open_h5(path) as f:
        groups = []
        f.visititems(lambda n, o: groups.append(n) if isinstance(o, h5py.Group) and "kept" in o else None)
        for name in groups:
            g = f[name]
            out.append(Registration(name, str(g.attrs["split"]), pose(g, ""), int(g["num_inliers"][()]),
                                    int(g["num_correspondences"][()]), bool(g["kept"][()]), str(g.attrs["reason"]), pose(g, "training_"),
                                    int(g["learned_support"][()])))
    return out


class TooFewImagesError(RuntimeError):
    pass


def check_enough_kept(results: list[Registration], min_train_images: int, source: Path) -> None:
    """Training needs `min_train_images` kept training images; otherwise say how many passed
    each check and how close the best rejected ones came."""
    train = [r for r in results if r.split == "train"]
    kept = [r for r in train if r.kept]
    if len(kept) >= min_train_images:
        return
    if not train:  # the split made every image a test query (a place with few target images)
        raise TooFewImagesError(
            f"{source}: the split drew no training images of this condition (logs/split.log says how many images it "
            f"needs: split.n_train + split.n_val + 1); adaptation needs at least min_train_images = {min_train_images} "
            "registered training images. Add target images, or lower split.n_train / split.n_val; the pretrained "
            "localization of every target image runs without it."
        )
    first = [r for r in train if r.kept or r.learned_support >= 0]  # the check runs on what passed the filter
    rejected = sorted((r for r in train if not r.kept), key=lambda r: (-r.learned_support, -r.num_inliers))[:5]
    best = ", ".join(f"{r.name}: {r.num_inliers} inliers" + (f", {r.learned_support} learned" if r.learned_support >= 0 else "")
                     for r in rejected) or "none"
    raise TooFewImagesError(
        f"{source}: of {len(train)} training images {len(first)} passed the inlier filter and {len(kept)} the "
        f"learned-feature check, fewer than min_train_images = {min_train_images}; best rejected: {best}. "
        "Add training images (split.n_train) or lower registration.min_inliers / registration.min_train_images, "
        "or turn the second check off (registration.verify: false)."
    )
