"""SIFT from pycolmap (COLMAP's implementation), for the registration model."""
from __future__ import annotations

import os

import numpy as np

from .base import Features


def to_gray(image: np.ndarray) -> np.ndarray:
    """H×W×3 uint8 RGB → H×W uint8 luma (ITU-R 601), as COLMAP reads colour images."""
    if image.ndim == 2:
        return np.ascontiguousarray(image)
    luma = image.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
    return np.ascontiguousarray(luma.round().clip(0, 255).astype(np.uint8))


class SiftExtractor:
    name = "sift"
    descriptor_dim = 128

    def __init__(self, max_keypoints: int = 8192, peak_threshold: float = 0.02 / 3, num_threads: int = -1):
        import pycolmap

        # COLMAP's CPU SIFT runs one image on one core: extract_groups runs this many
        # forked worker processes, each with its copy of this extractor (-1: every core).
        self.processes = num_threads if num_threads > 0 else (os.cpu_count() or 1)
        options = pycolmap.FeatureExtractionOptions()
        options.sift.max_num_features = max_keypoints
        options.sift.peak_threshold = peak_threshold
        options.num_threads = 1
        self._extractor = pycolmap.FeatureExtractor.create(options, device=pycolmap.Device.cpu)

    def extract(self, image: np.ndarray) -> Features:
        """H×W×3 or H×W uint8 -> keypoints in hloc's convention (COLMAP puts the centre of
        the top-left pixel at (0.5, 0.5); we store it at (0, 0)), uint8 descriptors."""
        keypoints, descriptors = self._extractor.extract_from_uint8_array(to_gray(image))
        xy = np.array([(k.x, k.y) for k in keypoints], dtype=np.float32).reshape(-1, 2) - 0.5
        scale = np.array([k.compute_scale() for k in keypoints], dtype=np.float32)
        h, w = image.shape[:2]
        # COLMAP ranks by scale-space response internally; the scale stands in as a score.
        return Features(xy, np.array(descriptors.data, dtype=np.uint8).reshape(-1, 128), scale, (w, h))
