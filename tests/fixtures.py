"""Small datasets written in the real formats by the tests themselves."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from adaptloc import methods
from adaptloc.camera import Camera
from adaptloc.config import load_config
from adaptloc.datasets.base import View
from adaptloc.geometry import Pose
from adaptloc.io.colmap import write_views_model
from adaptloc.io.poses import write_poses


# config.yaml as the pipeline sees it (schema defaults filled in): tests call the library
# with the pipeline's options, overriding only what a small fixture needs.
PIPELINE = load_config()


def pipeline_options(section: str, **overrides) -> dict:
    return dict(PIPELINE[section]) | overrides


def training_options(**overrides):
    """The pipeline's TrainingOptions for XFeat, with `overrides`."""
    from adaptloc.training import TrainingOptions

    options = methods.training_options(PIPELINE["training"], "xfeat", {}, PIPELINE["datasets"]["demo"]["split"]["seed"])
    return TrainingOptions.from_options(options | overrides, PIPELINE["backbones"]["xfeat"]["max_keypoints"])


def random_pose(rng: np.random.Generator) -> Pose:
    q = rng.normal(size=4)
    return Pose.from_qvec(q / np.linalg.norm(q), rng.normal(size=3) * 10)


def write_aachen_layout(root: Path, n_db: int = 4, n_night: int = 6, n_day: int = 3, with_gt: bool = True, seed: int = 0) -> dict:
    """An Aachen Day-Night v1.1 layout: images, query intrinsics, COLMAP reference model,
    and (optionally) ground truth. Returns what was written, for comparisons."""
    rng = np.random.default_rng(seed)
    root = Path(root)
    db = []
    for i in range(n_db):
        name = f"db/{1000 + i}.jpg"
        cam = Camera("SIMPLE_RADIAL", 64, 48, (60.0 + i, 32.0, 24.0, 0.01 * i))
        db.append(View(name, cam, random_pose(rng)))
    queries = {
        "day": [View(f"query/day/milestone/day_{i:03d}.jpg", Camera("SIMPLE_RADIAL", 64, 48, (70.0, 32, 24, -0.02)), random_pose(rng)) for i in range(n_day)],
        "night": [View(f"query/night/nexus5x/IMG_{i:03d}.jpg", Camera("PINHOLE", 48, 64, (55.0, 56.0, 24, 32)), random_pose(rng)) for i in range(n_night)],
    }
    for v in db + [q for qs in queries.values() for q in qs]:
        path = root / "images_upright" / v.name
        path.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(rng.integers(0, 255, (v.camera.height, v.camera.width, 3), dtype=np.uint8)).save(path)
    (root / "queries").mkdir(parents=True, exist_ok=True)
    for condition, views in queries.items():
        with open(root / "queries" / f"{condition}_time_queries_with_intrinsics.txt", "w") as f:
            f.writelines(f"{v.name} {v.camera.to_line()}\n" for v in views)
        if with_gt:
            write_poses({v.name.split("/")[-1]: v.pose for v in views}, root / "ground_truth" / f"{condition}.txt")
    write_views_model(db, root / "3D-models" / "aachen_v_1_1")
    return dict(references=db, queries=queries)


CAMERA = Camera("PINHOLE", 640, 480, (500.0, 500.0, 319.5, 239.5))


def project(view: View, X: np.ndarray) -> np.ndarray:
    uv = view.pose.transform(X) @ view.camera.K().T
    return uv[:, :2] / uv[:, 2:]


def observe(view: View, X: np.ndarray, desc: np.ndarray, rng: np.random.Generator, keep: float = 0.7, noise: float = 0.3):
    """Features of `view`: a random share `keep` of the points it sees, with pixel noise."""
    from adaptloc.backbones.base import Features

    uv = project(view, X)
    w, h = view.camera.width, view.camera.height
    seen = (view.pose.transform(X)[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h) & (rng.random(len(X)) < keep)
    noisy = uv[seen] + rng.normal(0, noise, (seen.sum(), 2))
    return Features(noisy.astype(np.float32), desc[seen], np.ones(seen.sum(), np.float32), (w, h)), np.flatnonzero(seen)


def write_point_scene(d: Path, n_points: int = 3000) -> dict:
    """Five cameras in a row looking at `n_points` points with one descriptor each; every
    view keeps a random 70 % of the points it sees, with 0.3 px noise."""
    import torch

    from adaptloc.io.h5 import atomic_h5, write_features

    rng = np.random.default_rng(0)
    X = rng.uniform([-5, -3, 8], [5, 3, 14], (n_points, 3))
    desc = torch.nn.functional.normalize(torch.randn(n_points, 32, generator=torch.Generator().manual_seed(0)), dim=1).numpy()
    views = [View(f"db/{i}.jpg", CAMERA, Pose.from_center(np.eye(3), [i - 2.0, 0, 0])) for i in range(5)]
    with atomic_h5(d / "features.h5") as f:
        for v in views:
            write_features(f, v.name, observe(v, X, desc, rng)[0])
    return dict(dir=d, X=X, desc=desc, views=views)


def tiny_training_setup():
    """Training inputs whose answer is known: a real day image (skimage's astronaut, 256 px)
    paired with a darker copy of itself through the real XFeat, so the correspondences are
    the identity. Returns (backbone, target cache, pair); the same in every process."""
    import skimage.data
    import torch

    from adaptloc.backbones.xfeat import XFeatBackbone
    from adaptloc.training import Pair, TargetCache

    class ImageCache(TargetCache):
        """TargetCache over in-memory images instead of files."""

        def __init__(self, backbone, images):
            self.trunks, self.scales = {}, {}
            for name, image in images.items():
                x, scale = backbone.preprocess(image)
                with torch.no_grad():
                    self.trunks[name] = backbone.trunk(x)
                self.scales[name] = scale

    torch.manual_seed(0)
    backbone = XFeatBackbone(device="cpu")
    day = np.ascontiguousarray(skimage.data.astronaut()[:256, :256])
    night = (day.astype(np.float32) * 0.25).astype(np.uint8)
    source = backbone.extract(day, 256)
    cache = ImageCache(backbone, {"night.jpg": night})
    xy = torch.from_numpy(source.keypoints)
    desc = torch.from_numpy(source.descriptors)
    pair = Pair("night.jpg", desc, torch.from_numpy(source.scores), xy, xy.clone(),
                torch.zeros(len(xy), dtype=torch.long), desc, xy, torch.arange(len(xy)))
    return backbone, cache, pair


def kill_at_marker(child, marker: Path, what: str, timeout: float) -> None:
    """SIGKILL `child` (a Popen) once it writes `marker` (the point it stops at), failing
    if it ends or takes longer than `timeout` seconds first."""
    import signal
    import time

    try:
        deadline = time.monotonic() + timeout
        while not marker.exists():
            assert child.poll() is None, f"{what} ended (rc {child.returncode}) before reaching its stop"
            assert time.monotonic() < deadline, f"{what} did not reach its stop"
            time.sleep(0.05)
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait()
    assert child.returncode == -signal.SIGKILL
