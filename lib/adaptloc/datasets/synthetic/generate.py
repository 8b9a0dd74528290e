"""Entry point: render the synthetic day/night benchmark in the Aachen Day-Night v1.1 layout.

    root/
      images_upright/db/0001.jpg ...                          reference images (day)
      images_upright/query/{cond}/synthphone/{cond}_0001.jpg  query images
      queries/{cond}_time_queries_with_intrinsics.txt         name MODEL w h params...
      3D-models/aachen_v_1_1/{cameras,images,points3D}.bin    reference poses (COLMAP, no points)
      ground_truth/{cond}.txt                                 basename qw qx qy qz tx ty tz
      depth/<image path>.npy                                  float32 z-depth, 0 = sky
      scene.json                                              geometry, views, options

The dataset is written to a hidden sibling folder and renamed into place at the end.
"""
from __future__ import annotations

import json
import logging
import multiprocessing as mp
import os
import shutil
import time
from pathlib import Path

import numpy as np
import cv2
from tqdm import tqdm

from ...camera import Camera
from ...geometry import Pose
from ...io.poses import write_poses
from . import conditions as cd
from . import render as rd
from .options import resolve
from .scene import build_scene
from .views import sample_views

log = logging.getLogger("adaptloc")

QUERY_CAMERA = "synthphone"
# independent random streams (SeedSequence keys), so e.g. adding dusk queries never moves a night one
STREAM_SCENE, STREAM_LIT, STREAM_REFERENCE, STREAM_QUERY, STREAM_IMAGE = range(5)
# Conditions whose images draw their noise by their place in the task list (references, day,
# night: the first ones, whose places do not depend on the others); every later condition
# draws it by (condition, number), so that its images are the same whichever other
# conditions a dataset renders.
NOISE_BY_PLACE = ("day", "night")
JPEG_QUALITY = {"lowlight": "lowlight_jpeg_quality"}  # the others: jpeg_quality

_WORK: dict = {}  # read-only state shared with forked render workers


def generate(root: Path, options: dict) -> Path:
    """Render the benchmark into `root` (replacing it) and return `root`.

    options: {'preset': 'default'|'tiny', 'seed': int, ...overrides}; see options.SPEC.
    Raises ValueError for bad options before anything is written."""
    opts = resolve(options)
    root = Path(root)
    # single-threaded OpenCV: the same results in-process and in workers, and forking a
    # process whose OpenCV pool is busy (or calling setNumThreads in a fork) deadlocks
    cv_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        return _generate(root, opts)
    finally:
        cv2.setNumThreads(cv_threads)


def _generate(root: Path, opts: dict) -> Path:
    seed = opts["seed"]
    t0 = time.perf_counter()
    rng = lambda *key: np.random.default_rng([seed, *key])  # noqa: E731

    scene = build_scene(rng(STREAM_SCENE), rng(STREAM_LIT), opts)
    w, h, fov = opts["width"], opts["height"], opts["fov_deg"]
    ref_cam = rd.make_camera(w, h, fov, "PINHOLE")
    query_cam = rd.make_camera(w, h, fov, "SIMPLE_PINHOLE")
    ref_poses, ref_probes, _ = sample_views(rng(STREAM_REFERENCE), scene, ref_cam, opts["num_reference"], opts)
    tasks = [(f"db/{i + 1:04d}.jpg", "day", ref_cam, p) for i, p in enumerate(ref_poses)]
    overlaps = {}
    for ci, cond in enumerate(cd.CONDITIONS):
        n = opts[f"num_{cond}_queries"]
        if not n:
            continue
        poses, _, best = sample_views(rng(STREAM_QUERY, ci), scene, query_cam, n, opts, refs=ref_probes)
        overlaps[cond] = float(np.mean(best))
        tasks += [(f"query/{cond}/{QUERY_CAMERA}/{cond}_{i + 1:04d}.jpg", cond, query_cam, p) for i, p in enumerate(poses)]
    noise_keys = [noise_key(i, name, cond) for i, (name, cond, _, _) in enumerate(tasks)]
    t_setup = time.perf_counter() - t0
    log.info("synthetic: scene and %d views ready in %.1f s (mean best query overlap %s)", len(tasks), t_setup,
             {k: round(v, 2) for k, v in overlaps.items()})

    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = root.parent / f".{root.name}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        cd.prepare(scene, opts, {c for _, c, _, _ in tasks})
        params = _render_all(scene, opts, tasks, noise_keys, tmp)
        _write_layout(tmp, scene, opts, tasks, params, ref_cam)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if root.exists():
        old = root.parent / f".{root.name}.old"
        shutil.rmtree(old, ignore_errors=True)
        os.replace(root, old)
        os.replace(tmp, root)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, root)
    log.info("synthetic: %d images in %s (%.1f s)", len(tasks), root, time.perf_counter() - t0)
    return root


def noise_key(index: int, name: str, condition: str) -> tuple[int, ...]:
    """The key of an image's own random stream (its condition's parameters and sensor
    noise): its place `index` in the task list for NOISE_BY_PLACE, else (condition, number)."""
    if condition in NOISE_BY_PLACE:
        return (index,)
    return (cd.CONDITIONS.index(condition), int(Path(name).stem.rsplit("_", 1)[1]))


def render_view(key: tuple[int, ...], name: str, condition: str, camera: Camera, pose: Pose, out: Path) -> dict:
    """Render one image (its random stream keyed by `key`: noise_key) and write its JPEG and
    depth map under `out`; returns its parameters."""
    scene, opts = _WORK["scene"], _WORK["opts"]
    rng = np.random.default_rng([opts["seed"], STREAM_IMAGE, *key])
    params = cd.sample_params(condition, opts, rng, len(scene.lamps))
    img, depth = cd.photograph(scene, camera, pose, params, opts, rng)
    path = out / "images_upright" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    quality = opts[JPEG_QUALITY.get(condition, "jpeg_quality")]
    if not cv2.imwrite(str(path), img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality]):
        raise OSError(f"could not write {path}")
    dpath = out / "depth" / Path(name).with_suffix(".npy")
    dpath.parent.mkdir(parents=True, exist_ok=True)
    np.save(dpath, depth)
    params.pop("lamps_on", None)  # long and derivable from the seed; keep scene.json small
    return params


def _task(args):
    return render_view(*args)


def _render_all(scene, opts, tasks, noise_keys, out: Path) -> list[dict]:
    workers = opts["workers"] or len(os.sched_getaffinity(0))
    _WORK.update(scene=scene, opts=opts)
    jobs = [(key, name, cond, cam, pose, out) for key, (name, cond, cam, pose) in zip(noise_keys, tasks)]
    bar = tqdm(total=len(jobs), desc="rendering synthetic images", unit="img")
    try:
        if workers <= 1 or len(jobs) < 4:
            results = []
            for j in jobs:
                results.append(_task(j))
                bar.update()
        else:
            # fork: workers inherit the scene and its texture atlas without copying
            with mp.get_context("fork").Pool(min(workers, len(jobs))) as pool:
                results = []
                for r in pool.imap(_task, jobs, chunksize=2):
                    results.append(r)
                    bar.update()
                pool.close()  # let workers exit; terminate() would SIGTERM them (pycolmap's
                pool.join()  # inherited glog handler then prints stack traces)
    finally:
        bar.close()
        _WORK.clear()
    return results


def write_colmap_model(path: Path, camera: Camera, names: list[str], poses: list[Pose]) -> Path:
    """Registered images with world-to-camera poses, one shared camera, no 3D points."""
    from ...io.colmap import write_views_model  # pycolmap after numpy (import-order crash)
    from ..base import View

    return write_views_model([View(n, camera, p) for n, p in zip(names, poses)], path)


def _write_layout(out: Path, scene, opts, tasks, params, ref_cam):
    refs = [(n, p) for n, c, _, p in tasks if n.startswith("db/")]
    write_colmap_model(out / "3D-models" / "aachen_v_1_1", ref_cam, [n for n, _ in refs], [p for _, p in refs])
    (out / "queries").mkdir()
    for cond in cd.CONDITIONS:
        q = [(n, cam, p) for n, c, cam, p in tasks if c == cond and n.startswith("query/")]
        if not q:
            continue
        with open(out / "queries" / f"{cond}_time_queries_with_intrinsics.txt", "w") as f:
            f.writelines(f"{n} {cam.to_line()}\n" for n, cam, _ in q)
        write_poses({n.split("/")[-1]: p for n, _, p in q}, out / "ground_truth" / f"{cond}.txt")
    views = [
        {"name": n, "condition": c, "camera": cam.to_line(), "qvec": p.qvec.tolist(), "tvec": p.t.tolist(),
         "center": p.center.tolist(), "params": prm}
        for (n, c, cam, p), prm in zip(tasks, params)
    ]
    meta = {
        "description": "synthetic day/night town square (adaptloc); Aachen Day-Night v1.1 layout",
        "pixel_convention": "COLMAP: pixel (row i, col j) centre at (j + 0.5, i + 0.5)",
        "depth_convention": "depth/<image>.npy: float32 z-depth in metres along the optical axis "
                            "through each pixel centre; 0 = sky",
        "pose_convention": "world-to-camera x_cam = R x_world + t; qvec w, x, y, z",
        "options": {k: v for k, v in opts.items() if k != "workers"},  # workers never change the output
        "views": views,
        "scene": scene.to_json(),
    }
    with open(out / "scene.json", "w") as f:
        json.dump(meta, f, indent=1)
