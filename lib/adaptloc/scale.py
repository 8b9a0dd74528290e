"""The unit of a model: how many of its units make a metre.

A given model, or a mapped one aligned to the world (adaptloc.alignment), is in metres.
A place mapped from scratch and not aligned is in the reconstruction's arbitrary scale:
one run may give it a unit of 3 cm, another of 30 m. There, the settings in metres
(`pairs.depth_range`, `online.agreement`) are applied relative to the model's own scale,
as if its references' median camera-to-point depth were `assumed_median_depth` metres
(`mapping.unaligned_median_depth`), so that scaling the model changes no reference pair,
no accepted query and no pose but by the scale. Ground truth is not scored on such a model
(it is in another frame), so no recall threshold is ever read in its units.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import logger
from .io.colmap import image_cam_from_world, pose_from_pycolmap, read_model


def median_depth(model: Path, max_images: int = 200) -> float:
    """The median, over the model's registered images (`max_images` of them, evenly by
    name, for a large model), of the median depth (camera z) of the 3D points each
    observes: a length of the model that scales with it."""
    rec = read_model(model)
    images = sorted((im for im in rec.images.values() if im.has_pose), key=lambda im: im.name)
    medians = []
    for image in images[:: max(1, -(-len(images) // max_images))]:
        ids = [p.point3D_id for p in image.points2D if p.has_point3D()]
        if not ids:
            continue
        xyz = np.stack([rec.points3D[i].xyz for i in ids])
        z = pose_from_pycolmap(image_cam_from_world(image)).transform(xyz)[:, 2]
        z = z[z > 0]
        if len(z):
            medians.append(float(np.median(z)))
    if not medians:
        raise ValueError(f"{model}: no registered image observes a 3D point, so the model has no scale to read")
    return float(np.median(medians))


def units_per_metre(model: Path, assumed_median_depth: float) -> float:
    """An unaligned model's units in one metre: its median depth over `assumed_median_depth` (m)."""
    if not assumed_median_depth > 0:
        raise ValueError(f"assumed_median_depth must be positive (metres), got {assumed_median_depth}")
    depth = median_depth(model)
    logger.info("%s is in its own units: its median depth %.4g units is taken as %g m (mapping.unaligned_median_depth), "
                "so settings in metres apply as %.4g units a metre; align it (datasets.*.positions) to use metres",
                model, depth, assumed_median_depth, depth / assumed_median_depth)
    logger.warning("if the place's median depth is not about %g m, every setting in metres (pairs.depth_range, "
                   "online.agreement) acts scaled by the true depth over %g m: for an indoor place of 3 m the agreement "
                   "of 0.5 m acts as %.2g m (stricter) and pairs.depth_range shrinks alike, for a landmark of 100 m as "
                   "%.2g m; set mapping.unaligned_median_depth to the place's, or align the model", assumed_median_depth,
                   assumed_median_depth, 0.5 * 3 / assumed_median_depth, 0.5 * 100 / assumed_median_depth)
    return depth / assumed_median_depth
