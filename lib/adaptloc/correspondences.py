"""Training correspondences: the localization map's 3D points, observed by reference
keypoints (fixed source descriptors), reprojected into a registered target image.

For a target image T with its training pose and each covisible reference image S, a
correspondence is a keypoint of S with a 3D point X whose projection into T is in front
of the camera, inside the image and plausibly unoccluded: the rays from S and T to X make
an angle below `max_view_angle`, the distance ratio is at most `max_scale_ratio`, and no
map point projecting into the same `occlusion_cell` of T is nearer by more than
`occlusion_tolerance` (a sparse depth test against the map itself).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from . import logger
from .camera import Camera
from .geometry import Pose
from .io.h5 import atomic_h5, open_h5, pair_key
from .localization import MapIndex
from .vocabulary import assign_words


@dataclass
class PairCorrespondences:
    target: str
    reference: str
    split: str
    source_keypoint: np.ndarray  # N int: keypoint index in the reference features
    source_xy: np.ndarray  # N×2
    target_xy: np.ndarray  # N×2, hloc pixel convention
    point3D_id: np.ndarray  # N
    word: np.ndarray  # N: visual word of the source descriptor


def project(camera: Camera, pose: Pose, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (hloc convention, distortion applied by pycolmap) and depths of N×3 points."""
    import pycolmap

    p = pose.transform(xyz)
    z = p[:, 2]
    uv = np.full((len(p), 2), np.nan)
    front = z > 1e-6
    if front.any():
        uv[front] = pycolmap.Camera(**camera.to_dict()).img_from_cam(np.ascontiguousarray(p[front])) - 0.5
    return uv, z


def unoccluded(uv: np.ndarray, z: np.ndarray, valid: np.ndarray, cell: float, tolerance: float,
               neighbourhood: int = 0) -> np.ndarray:
    """Sparse depth test: a point is occluded if some other valid point in its grid cell,
    or within `neighbourhood` cells of it, is nearer than z / (1 + tolerance). The map's
    points are sparse: a wider neighbourhood finds the occluder that a single cell of a
    thinly reconstructed foreground surface misses."""
    out = np.zeros(len(z), dtype=bool)
    idx = np.flatnonzero(valid)
    if len(idx) == 0:
        return out
    cells = np.floor(uv[idx] / cell).astype(np.int64)
    cells -= cells.min(0) - neighbourhood  # a margin of empty cells around the occupied ones
    grid = np.full(tuple(cells.max(0) + neighbourhood + 1), np.inf)
    np.minimum.at(grid, (cells[:, 0], cells[:, 1]), z[idx])
    nearest = grid.copy()
    for dx in range(-neighbourhood, neighbourhood + 1):
        for dy in range(-neighbourhood, neighbourhood + 1):
            np.minimum(nearest, np.roll(grid, (dx, dy), axis=(0, 1)), out=nearest)  # margin: nothing wraps in
    out[idx] = z[idx] <= nearest[cells[:, 0], cells[:, 1]] * (1 + tolerance)
    return out


def correspondences_for_target(
    name: str,
    split: str,
    camera: Camera,
    pose: Pose,
    index: MapIndex,
    references: dict[str, tuple[Pose, np.ndarray]],
    *,
    max_view_angle: float,
    max_scale_ratio: float,
    occlusion_cell: float,
    occlusion_tolerance: float,
    occlusion_neighbourhood: int,
    min_correspondences: int,
    max_pairs: int,
    border: float,
) -> list[PairCorrespondences]:
    """Correspondences of one target image with its most covisible reference images.

    references: name -> (pose, N×2 keypoints of its features, hloc convention)."""
    xyz = index.xyz
    uv, z = project(camera, pose, xyz)
    inside = (z > 0) & (uv[:, 0] >= border) & (uv[:, 1] >= border) & (uv[:, 0] <= camera.width - 1 - border) & (uv[:, 1] <= camera.height - 1 - border)
    visible = unoccluded(uv, z, inside, occlusion_cell, occlusion_tolerance, occlusion_neighbourhood)
    c_t = pose.center
    pairs = []
    for ref, (ref_pose, ref_keypoints) in references.items():
        ids = index.point_ids.get(ref)
        if ids is None:
            continue
        kp = np.flatnonzero(ids >= 0)
        pid = ids[kp]
        r = index.rows(pid)
        keep = visible[r]
        ray_t = xyz[r] - c_t
        ray_s = xyz[r] - ref_pose.center
        dist_t, dist_s = np.linalg.norm(ray_t, axis=1), np.linalg.norm(ray_s, axis=1)
        cos = np.sum(ray_t * ray_s, 1) / np.maximum(dist_t * dist_s, 1e-12)
        keep &= cos >= np.cos(np.radians(max_view_angle))
        ratio = dist_t / np.maximum(dist_s, 1e-12)
        keep &= (ratio <= max_scale_ratio) & (ratio >= 1 / max_scale_ratio)
        if keep.sum() < min_correspondences:
            continue
        pairs.append(PairCorrespondences(name, ref, split, kp[keep], ref_keypoints[kp[keep]], uv[r[keep]], pid[keep], np.zeros(0)))
    pairs.sort(key=lambda p: -len(p.source_keypoint))
    return pairs[:max_pairs]


def build_correspondences(
    targets: list[tuple[str, str, Camera, Pose]],
    model_path: Path,
    reference_poses: dict[str, Pose],
    features_path: Path,
    vocabulary: np.ndarray,
    **options,
) -> list[PairCorrespondences]:
    """Correspondences of every (name, split, camera, training pose) target, with the
    visual word of each source descriptor (read from the fixed reference features)."""
    import pycolmap

    index = MapIndex.from_reconstruction(pycolmap.Reconstruction(str(model_path)))
    with open_h5(features_path) as f:
        references = {n: (p, f[n]["keypoints"][()]) for n, p in reference_poses.items()}
        words = {n: assign_words(f[n]["descriptors"][()].T, vocabulary) for n in reference_poses}
    out = []
    for name, split, camera, pose in tqdm(targets, desc="correspondences", unit="img"):
        pairs = correspondences_for_target(name, split, camera, pose, index, references, **options)
        for p in pairs:
            p.word = words[p.reference][p.source_keypoint]
        n = sum(len(p.source_keypoint) for p in pairs)
        logger.info("%-5s %s: %d reference pairs, %d correspondences", split, name, len(pairs), n)
        out += pairs
    return out


def write_correspondences(pairs: list[PairCorrespondences], targets: list[tuple[str, str, Camera, Pose]], path: Path, attrs: dict | None = None) -> Path:
    """`targets/{name}`: training pose (qvec, tvec), image_size, split attribute;
    `pairs/{target}/{reference}` (names as in hloc's pair keys): the correspondences."""
    with atomic_h5(path, dict(stage="correspondences", **(attrs or {}))) as f:
        for name, split, camera, pose in targets:
            g = f.create_group(f"targets/{name}")
            g.create_dataset("qvec", data=pose.qvec)
            g.create_dataset("tvec", data=pose.t)
            g.create_dataset("image_size", data=[camera.width, camera.height])
            g.attrs["split"] = split
        for p in pairs:
            g = f.create_group(f"pairs/{pair_key(p.target, p.reference)}")
            g.attrs.update(target=p.target, reference=p.reference, split=p.split)
            for key in ("source_keypoint", "source_xy", "target_xy", "point3D_id", "word"):
                g.create_dataset(key, data=getattr(p, key))
    return Path(path)


def not_adapted_reason(path: Path) -> str | None:
    """Why a condition is not adapted (its few-shot images registered too few: the
    correspondences file of stages.correspondences holds no pair and says so), or None."""
    with open_h5(path) as f:
        reason = f.attrs.get("not_adapted")
    return str(reason) if reason is not None else None


def read_target_poses(path: Path, split: str | None = None) -> dict[str, Pose]:
    """The training pose of each target image of a correspondences file (those in `split`
    only, if given): the label its pairs were reprojected with."""
    out = {}
    with open_h5(path) as f:
        if "targets" not in f:
            return out

        def visit(name, g):
            if isinstance(g, h5py.Group) and "qvec" in g and (split is None or g.attrs["split"] == split):
                out[name] = Pose.from_qvec(g["qvec"][()], g["tvec"][()])

        f["targets"].visititems(visit)
    return out


def read_correspondences(path: Path) -> list[PairCorrespondences]:
    out = []
    with open_h5(path) as f:
        if "pairs" not in f:
            return out
        for a in f["pairs"].values():
            for g in a.values():
                out.append(PairCorrespondences(
                    str(g.attrs["target"]), str(g.attrs["reference"]), str(g.attrs["split"]),
                    *(g[k][()] for k in ("source_keypoint", "source_xy", "target_xy", "point3D_id", "word"))))
    return out
