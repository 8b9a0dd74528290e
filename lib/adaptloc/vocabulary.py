"""Coarse visual vocabulary: k-means on descriptors sampled from reference images (paper:
k = 64 on 1k images × 3k descriptors). VW-CORAL and CD-SOS group correspondences by the
word of their source descriptor."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import logger
from .io.h5 import atomic_h5, list_groups, open_h5


def sample_descriptors(features_path: Path, num_images: int, per_image: int, seed: int) -> tuple[np.ndarray, list[str]]:
    """Up to `per_image` random descriptors from each of up to `num_images` random images."""
    rng = np.random.default_rng(seed)
    with open_h5(features_path) as f:
        names = sorted(list_groups(f))
        chosen = sorted(rng.choice(names, size=min(num_images, len(names)), replace=False).tolist())
        samples = []
        for name in chosen:
            desc = f[name]["descriptors"][()].T  # N×D
            keep = rng.choice(len(desc), size=min(per_image, len(desc)), replace=False)
            samples.append(desc[np.sort(keep)])
    return np.concatenate(samples).astype(np.float32), chosen


def build_vocabulary(
    features_path: Path, output: Path, *, num_words: int, num_images: int, per_image: int, seed: int, attrs: dict | None = None
) -> Path:
    """Fit MiniBatchKMeans and write `centres` (K×D), `sizes` (K, training samples per word)
    and `inertia` to `output`."""
    desc, chosen = sample_descriptors(features_path, num_images, per_image, seed)
    if len(desc) < num_words:
        raise ValueError(f"{features_path}: {len(desc)} descriptors cannot make {num_words} visual words")
    from sklearn.cluster import MiniBatchKMeans  # here: importing sklearn costs every other stage a second

    kmeans = MiniBatchKMeans(n_clusters=num_words, random_state=seed, batch_size=4096, n_init=3).fit(desc)
    sizes = np.bincount(kmeans.labels_, minlength=num_words)
    with atomic_h5(output, dict(stage="vocabulary", num_words=num_words, num_images=len(chosen), per_image=per_image,
                                num_descriptors=len(desc), seed=seed, features=str(features_path), **(attrs or {}))) as f:
        f.create_dataset("centres", data=kmeans.cluster_centers_.astype(np.float32))
        f.create_dataset("sizes", data=sizes)
        f.create_dataset("inertia", data=float(kmeans.inertia_))
    logger.info("%d words from %d descriptors of %d images; word sizes %d..%d", num_words, len(desc), len(chosen), sizes.min(), sizes.max())
    return output


def read_vocabulary(path: Path) -> np.ndarray:
    with open_h5(path) as f:
        return f["centres"][()]


def assign_words(descriptors: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Index of the nearest centre (squared L2) for each N×D descriptor."""
    d2 = (descriptors**2).sum(1)[:, None] - 2 * descriptors @ centres.T + (centres**2).sum(1)[None]
    return d2.argmin(1)
