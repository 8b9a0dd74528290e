"""Reference image pairs from known poses: for each image, the nearest others whose view
frusta overlap (points sampled in one frustum that project into the other)."""
from __future__ import annotations

import numpy as np
from sklearn.neighbors import NearestNeighbors

from . import logger
from .datasets.base import View


def frustum_points(view: View, depths: np.ndarray, grid: int = 5) -> np.ndarray:
    """World points on a grid×grid pixel lattice at each depth: (grid²·len(depths))×3."""
    cam = view.camera
    u = np.linspace(0, cam.width - 1, grid)
    v = np.linspace(0, cam.height - 1, grid)
    uv1 = np.stack([*np.meshgrid(u, v, indexing="xy"), np.ones((grid, grid))], -1).reshape(-1, 3)
    rays = uv1 @ np.linalg.inv(cam.K()).T  # z = 1
    points_cam = (rays[None] * depths[:, None, None]).reshape(-1, 3)
    return view.pose.inverse().transform(points_cam)


def visible_fraction(view: View, points: np.ndarray) -> float:
    """Share of world points in front of `view` and inside its image (distortion ignored)."""
    p = view.pose.transform(points)
    front = p[:, 2] > 1e-6
    uv = p[front] @ view.camera.K().T
    uv = uv[:, :2] / uv[:, 2:]
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= view.camera.width - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= view.camera.height - 1)
    return float(inside.sum()) / len(points)


def pairs_from_poses(
    views: list[View],
    *,
    num_pairs: int,
    depth_range: tuple[float, float],
    min_overlap: float,
    num_candidates: int,
) -> list[tuple[str, str]]:
    """For each view, among its `num_candidates` nearest others (by camera centre), the
    `num_pairs` whose frusta overlap it most, if by at least `min_overlap` (the share of
    points sampled in one frustum that the other sees, averaged over both directions).
    Pairs are returned once each, as (name_a, name_b) with name_a < name_b."""
    if len(views) < 2:
        return []
    centers = np.stack([v.pose.center for v in views])
    depths = np.geomspace(*depth_range, 4)
    samples = [frustum_points(v, depths) for v in views]
    k = min(num_candidates, len(views) - 1) + 1
    _, neighbours = NearestNeighbors(n_neighbors=k).fit(centers).kneighbors(centers)
    pairs = set()
    for i, candidates in enumerate(neighbours):
        scored = []
        for j in candidates:
            if j != i:
                overlap = 0.5 * (visible_fraction(views[j], samples[i]) + visible_fraction(views[i], samples[j]))
                if overlap >= min_overlap:
                    scored.append((-overlap, j))
        for _, j in sorted(scored)[:num_pairs]:
            pairs.add(tuple(sorted((views[i].name, views[j].name))))
    pairs = sorted(pairs)
    logger.info("%d reference pairs for %d images (%.1f per image)", len(pairs), len(views), 2 * len(pairs) / len(views))
    return pairs


def pairs_by_query(pairs: list[tuple[str, str]], num: int | None = None) -> dict[str, list[str]]:
    """The first `num` references of each query, in file order (retrieval rank)."""
    out: dict[str, list[str]] = {}
    for q, r in pairs:
        refs = out.setdefault(q, [])
        if num is None or len(refs) < num:
            refs.append(r)
    return out


def top_pairs(pairs: list[tuple[str, str]], queries: set[str], num: int | None = None) -> list[tuple[str, str]]:
    """The pairs of `queries` only, each keeping its first `num` references."""
    return [(q, r) for q, refs in pairs_by_query(pairs, num).items() if q in queries for r in refs]
