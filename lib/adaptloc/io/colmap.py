"""COLMAP models (binary or text) through pycolmap."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np  # noqa: F401  (numpy before pycolmap, an import-order crash: docs/design.md, "Dependencies")

from ..camera import CAMERA_MODEL_NUM_PARAMS, Camera
from ..geometry import Pose

MODEL_FILES = ("cameras", "images", "points3D")


def has_model(path: Path) -> bool:
    path = Path(path)
    return any(all((path / f"{n}.{ext}").exists() for n in MODEL_FILES) for ext in ("bin", "txt"))


def read_model(path: Path):
    """A pycolmap.Reconstruction from a folder holding cameras/images/points3D .bin or .txt."""
    import pycolmap

    path = Path(path)
    if not has_model(path):
        raise FileNotFoundError(
            f"{path}: no COLMAP model (expected cameras, images and points3D as .bin or .txt)"
        )
    return pycolmap.Reconstruction(str(path))


def camera_from_pycolmap(camera) -> Camera:
    model = camera.model.name if hasattr(camera.model, "name") else str(camera.model)
    if model not in CAMERA_MODEL_NUM_PARAMS:
        raise ValueError(f"camera {camera.camera_id}: unsupported COLMAP model {model}")
    return Camera(model, int(camera.width), int(camera.height), tuple(camera.params))


def pose_from_pycolmap(rigid) -> Pose:
    """pycolmap.Rigid3d (cam_from_world) -> Pose. Rotation3d.quat is xyzw."""
    return Pose(rigid.rotation.matrix(), rigid.translation)


def image_cam_from_world(image):
    cfw = image.cam_from_world
    return cfw() if callable(cfw) else cfw


def read_registered_images(path: Path) -> list[tuple[str, Camera, Pose]]:
    """(name, intrinsics, world-to-camera pose) of every registered image, sorted by name."""
    rec = read_model(path)
    out = []
    for image in rec.images.values():
        if not image.has_pose:
            continue
        camera = camera_from_pycolmap(rec.cameras[image.camera_id])
        out.append((image.name, camera, pose_from_pycolmap(image_cam_from_world(image))))
    return sorted(out, key=lambda x: x[0])


def write_views_model(views, path: Path) -> Path:
    """A COLMAP binary model of posed views (one camera per distinct intrinsics, no 3D
    points): the layout of Aachen's reference model, for datasets we generate and fixtures."""
    import pycolmap

    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    rec = pycolmap.Reconstruction()
    camera_ids: dict = {}
    for image_id, view in enumerate(views, 1):
        if view.camera not in camera_ids:
            camera_ids[view.camera] = len(camera_ids) + 1
            rec.add_camera_with_trivial_rig(pycolmap.Camera(camera_id=camera_ids[view.camera], **view.camera.to_dict()))
        image = pycolmap.Image(name=view.name, camera_id=camera_ids[view.camera], image_id=image_id)
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(view.pose.R), view.pose.t)
        rec.add_image_with_trivial_frame(image, pose)
    rec.write_binary(str(path))
    return path


def publish_model(rec, tmp: Path, output: Path) -> Path:
    """Write `rec` under the working folder `tmp`, then move it to `output` (replacing an
    older model): the model folder appears whole or not at all."""
    final = Path(tmp) / "final"
    final.mkdir()
    rec.write_binary(str(final))
    if Path(output).exists():
        shutil.rmtree(output)
    final.rename(output)
    return Path(output)

