"""A place of one's own: a folder of photos, and optionally a COLMAP model of them.

    {root}/reference/**.jpg               images of the source condition (any names, subfolders)
    {root}/reference_model/               (optional) COLMAP model of them, text or binary:
                                          cameras, images, points3D; image names relative to reference/
    {root}/{condition}/**.jpg             one folder per other condition (e.g. night/), no poses
    {root}/ground_truth/{condition}.txt   (optional) submission format, names relative to {condition}/

Without reference_model/ the pipeline maps the reference images itself (adaptloc.mapping,
rule `mapping`: results/{dataset}/sfm/mapped, in the reconstruction's own scale) and the
adapter is then given that model. Intrinsics of images without a model: one camera per
folder from the config (`cameras: {folder: "MODEL width height params..."}`), else
pycolmap's inference from EXIF (COLMAP's image reader: the focal length from EXIF, or
1.2 × the longer side without one); the choice per image is logged.
"""
from __future__ import annotations

import os
from pathlib import Path

from .. import logger
from ..camera import Camera
from ..io.colmap import camera_from_pycolmap, has_model, read_registered_images
from ..io.images import image_size
from ..scale import units_per_metre
from .base import IMAGE_SUFFIXES, Dataset, DatasetError, View, first_names
from .ground_truth import attach_ground_truth

REFERENCE = "reference"
REFERENCE_MODEL = "reference_model"
GROUND_TRUTH = "ground_truth"
RESERVED = (REFERENCE, REFERENCE_MODEL, GROUND_TRUTH)
# The fewest photos a reconstruction can be more than its initial pair from.
MIN_REFERENCE_IMAGES = 3


def list_images(root: Path, folder: str) -> list[str]:
    """Image files under root/folder (recursively, through symbolic links), as sorted
    posix paths relative to root."""
    out = []
    for dirpath, _, filenames in os.walk(root / folder, followlinks=True):
        rel = Path(dirpath).relative_to(root)
        out += [(rel / f).as_posix() for f in filenames if os.path.splitext(f)[1].lower() in IMAGE_SUFFIXES]
    return sorted(out)


def condition_folders(root: Path) -> list[str]:
    """Top-level folders other than reference/, reference_model/ and ground_truth/."""
    return sorted(p.name for p in root.iterdir() if p.is_dir() and p.name not in RESERVED and not p.name.startswith("."))


def configured_camera(name: str, cameras: dict[str, str], root: Path) -> tuple[Camera, str] | None:
    """The camera of the deepest configured folder holding `name`, checked against the
    image's size; None when no configured folder holds it."""
    folders = [f for f in cameras if name.startswith(f.strip("/") + "/")]
    if not folders:
        return None
    folder = max(folders, key=len)
    where = f"config.yaml: datasets.*.cameras[{folder!r}]"
    try:
        camera = Camera.from_tokens(cameras[folder].split())
    except ValueError as e:
        raise DatasetError(f"{where}: {e}; expected 'MODEL width height params...'") from None
    size = image_size(root / name)
    if size != (camera.width, camera.height):
        raise DatasetError(f"{root / name} is {size[0]}×{size[1]} but {where} is {camera.width}×{camera.height}: "
                           f"give that folder's camera at the images' size or move the image to its own folder")
    return camera, f"config: {folder}"


NO_EXIF = "no EXIF focal length: 1.2 × the longer side"


def infer_camera(path: Path) -> tuple[Camera, str]:
    """COLMAP's guess from the file (pycolmap.infer_camera_from_image): SIMPLE_RADIAL, the
    focal length from EXIF where it has one, else 1.2 × the longer side. The source names
    the EXIF camera (make and model) where the file has one: photos share intrinsics in
    mapping only when they come from one camera (adaptloc.mapping.camera_key)."""
    import pycolmap

    camera = pycolmap.infer_camera_from_image(str(path))
    if not camera.has_prior_focal_length:
        return camera_from_pycolmap(camera), NO_EXIF
    return camera_from_pycolmap(camera), f"EXIF: {exif_camera(path) or 'no make and model'}"


def exif_camera(path: Path) -> str:
    """The EXIF make and model of a photo ('' without them)."""
    from PIL import Image

    with Image.open(path) as image:
        exif = image.getexif()
    return " ".join(str(exif.get(tag, "")).strip("\x00 ") for tag in (271, 272)).strip()  # Make, Model


def image_cameras(root: Path, names: list[str], cameras: dict[str, str]) -> dict[str, tuple[Camera, str]]:
    out = {}
    for name in names:
        out[name] = configured_camera(name, cameras, root) or infer_camera(root / name)
    return out


def read_model_views(root: Path, model: Path, strict: bool, images: list[str]) -> list[View]:
    """The registered images of `model`, named under reference/. A user's model must hold
    every image of reference/ and every model image must exist; a mapped model lacks the
    images mapping could not register (its log names them)."""
    views = [View(f"{REFERENCE}/{n}", c, p) for n, c, p in read_registered_images(model)]
    if not views:
        raise DatasetError(f"{model}: no registered image in the model; map the images again or remove the model")
    on_disk = set(images)
    missing = [v.name for v in views if v.name not in on_disk]
    if missing:
        raise DatasetError(f"{model}: {len(missing)} of {len(views)} model images are missing under {root / REFERENCE} "
                           f"({first_names(missing)}); place them there (names relative to {REFERENCE}/) or remove the model")
    if strict:
        unposed = sorted(on_disk - {v.name for v in views})
        if unposed:
            raise DatasetError(f"{root / REFERENCE}: {len(unposed)} images are not in {model} ({first_names(unposed)}); "
                               f"add them to the model, move them away, or remove {REFERENCE_MODEL}/ to map every image")
    return views


def load_colmap(root: Path, name: str = "place", target_conditions: list[str] | None = None, model: str | None = None,
                cameras: dict[str, str] | None = None, metric: bool = True,
                assumed_median_depth: float | None = None) -> Dataset:
    """A place as a Dataset. `model`: the COLMAP model giving the references' poses and
    intrinsics (the user's reference_model/, the mapped one or the mapped one aligned to
    the world); None: references without poses, with intrinsics from the config or EXIF
    (what mapping starts from). `metric`: the model is in the world's frame and metres, as
    `ground_truth/` is; a mapped model that is not (its own frame and scale) gets no ground
    truth, which could only be scored in another frame, and its metres are read from its
    scale, its median depth taken as `assumed_median_depth` metres (adaptloc.scale)."""
    root = Path(root)
    cameras = dict(cameras or {})
    if not (root / REFERENCE).is_dir():
        raise DatasetError(f"{root / REFERENCE} is missing: place the photos of the source condition (e.g. day) there")
    images = list_images(root, REFERENCE)
    if len(images) < MIN_REFERENCE_IMAGES:
        raise DatasetError(f"{root / REFERENCE}: {len(images)} images; a map needs at least {MIN_REFERENCE_IMAGES} "
                           "overlapping photos of the place: add more")
    target_conditions = list(target_conditions or ["night"])
    conditions = condition_folders(root)
    names = {c: list_images(root, c) for c in conditions}
    empty = [c for c in target_conditions if not names.get(c)]
    if empty:
        raise DatasetError(f"{root}: no images for target conditions {empty} (folders with images: "
                           f"{[c for c in conditions if names[c]]}); place each condition's photos in {root}/{{condition}}/")
    chosen = image_cameras(root, [n for c in conditions for n in names[c]], cameras)
    if model is None:
        chosen |= image_cameras(root, images, cameras)
        references = [View(n, chosen[n][0]) for n in images]
    else:
        model = Path(model)
        user_model = model.resolve() == (root / REFERENCE_MODEL).resolve()
        if not has_model(model):
            raise DatasetError(f"{model}: no COLMAP model (cameras, images, points3D as .bin or .txt)"
                               + ("; fix it or remove the folder to map the images" if user_model else ""))
        references = read_model_views(root, model, user_model, images)
    for n, (camera, source) in chosen.items():
        logger.info("camera of %s: %s (%s)", n, camera.to_line(), source)
    sources = {v.name: "model" for v in references} | {n: s for n, (_, s) in chosen.items()}
    queries = {c: [View(n, chosen[n][0]) for n in names[c]] for c in conditions if names[c]}
    dataset = Dataset(name=name, root=root, image_root=root, references=references, queries=queries,
                      target_conditions=target_conditions, submission_under_condition=True, camera_sources=sources,
                      small_split_is_test=True)
    if not metric:
        if model is not None:
            if assumed_median_depth is None:
                raise ValueError(f"{model}: a model not in metres needs assumed_median_depth (metres) to read its scale")
            dataset.units_per_metre = units_per_metre(model, assumed_median_depth)
        unscored = sorted(p.name for p in (root / "ground_truth").glob("*.txt")) if (root / "ground_truth").is_dir() else []
        if unscored:
            logger.warning("%s: ground truth %s not scored: the mapped model is in the reconstruction's own frame and scale, "
                           "not the ground truth's; give datasets.%s.positions (a file of 'name x y z', or exif) to align "
                           "it to the world", root, ", ".join(unscored), name)
        return dataset
    return attach_ground_truth(dataset)
