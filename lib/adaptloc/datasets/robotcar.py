"""RobotCar Seasons (v1 and v2), with the v2 training images and their poses, read from the
dataset's own layout.

    {root}/images/{condition}/{left,rear,right}/{timestamp}.jpg   overcast-reference + nine query conditions
    {root}/intrinsics/{left,rear,right}_intrinsics.txt            four lines 'label value': fx, fy, cx, cy
    {root}/3D-models/all-merged/all.nvm                           reference model (overcast-reference images)
    {root}/robotcar_v2_train.txt   (v2, optional)  'name' + camera-to-world 4×4, row by row (16 numbers)
    {root}/robotcar_v2_test.txt    (v2, optional)  test query names
    {root}/ground_truth/{condition}.txt  (optional) submission format, names as 'rear/{timestamp}.jpg'

Where each fact comes from (all read with the `search` tool; none of their code is used):
- Nine query conditions dawn, dusk, night, night-rain, overcast-summer, overcast-winter,
  rain, snow, sun, and the reference condition overcast-reference (49 locations):
  hloc `hloc/pipelines/RobotCar/pipeline.py` (CONDITIONS) and kapture
  `tools/kapture_import_RobotCar_Seasons.py` (its docstring, after Sattler et al. CVPR 2018).
- Images under images/{condition}/{camera}/{timestamp}.jpg, 1024×1024, cameras left, rear,
  right: hloc pipeline.py (`h, w = 1024, 1024`; queries are every .jpg under
  images/{condition}/, the camera taken from the parent folder); kapture (image pattern
  `condition/camera/timestamp.jpg`, PINHOLE 1024×1024 cameras).
- intrinsics/{camera}_intrinsics.txt: four lines of two fields, label then value, in the
  order fx, fy, cx, cy (hloc reads `f.readline().split()[1]` four times and asserts fx == fy;
  kapture reads `(_, fx) = readline().split()` etc. and makes a PINHOLE camera). The images
  are rectified: no distortion, so PINHOLE. Values seen in hloc's published query lists
  (`pipelines/RobotCar/queries/queries_with_intrinsics.txt`): f = 400, left c = (500.107605,
  511.461426), rear (508.222931, 498.187378), right (502.503754, 490.259033).
- Reference model 3D-models/all-merged/all.nvm (hloc pipeline.py converts it with
  3D-models/overcast-reference.db). Its image names were written for PNG files, with a
  leading './': hloc `hloc/pipelines/RobotCar/colmap_from_nvm.py` strips './' and replaces
  png by jpg ("some hack required for RobotCar"); kapture: "model was built with PNG files,
  but we have JPG". Intrinsics of references come from the intrinsics files, as kapture
  does by default (its --use_colmap_intrinsics is the exception).
- Submission names keep the camera folder, 'rear/1417176586264064.jpg': hloc's older
  `pipelines/RobotCar/localize.py` (`'/'.join(q.split('/')[-2:])  # include the camera
  name`) and localize_sfm's `prepend_camera_name=True`. For v2 that script also writes
  .png instead of .jpg (`if v2: name = name.replace('jpg', 'png')`).
- robotcar_v2_train.txt: one image a line, `{condition}/rear/{timestamp}.png` then a 4×4
  camera-to-world matrix row by row. kapture `read_robotcar_v2_train` builds R from fields
  1-3, 5-7, 9-11 and t from 4, 8, 12 and inverts it into its world-to-camera trajectories,
  replaces .png by .jpg, takes the condition from the first folder and asserts the camera
  is 'rear'; another public loader requires "image_name and camera-to-world 4x4 matrix"
  (17 fields). 1,906 training and 1,872 test images (a public hloc-based project's notes).
- robotcar_v2_test.txt holds names without poses. Public loaders recover each name's
  condition from the image folders by its file name, so its names may lack the condition
  folder; both forms are accepted here.
- CSC (Larsson et al., CVPR 2019, the Cross-Season Correspondence dataset) ships 2D-2D
  matches as .mat files (im_i_path, im_j_path, pt_i, pt_j, dist_from_center;
  maunzzz/cross-season-segmentation `datasets/correspondences.py`) and no poses: the
  training images with ground-truth poses read here are those of robotcar_v2_train.txt.

Without robotcar_v2_test.txt (RobotCar Seasons v1) the queries of a condition are all its
images, as hloc's pipeline lists them, less any training image.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..camera import Camera
from ..geometry import Pose
from ..io.files import token_lines
from ..io.nvm import read_nvm
from .base import IMAGE_SUFFIXES, Dataset, DatasetError, View, first_names
from .ground_truth import attach_ground_truth

CONDITIONS = ("dawn", "dusk", "night", "night-rain", "overcast-summer", "overcast-winter", "rain", "snow", "sun")
REFERENCE_CONDITION = "overcast-reference"
CAMERAS = ("left", "rear", "right")
IMAGE_SIZE = (1024, 1024)  # width, height of every RobotCar Seasons image
REFERENCE_MODEL = Path("3D-models/all-merged/all.nvm")
V2_TRAIN = "robotcar_v2_train.txt"
V2_TEST = "robotcar_v2_test.txt"
DOWNLOAD = "https://data.ciirc.cvut.cz/public/projects/2020VisualLocalization/RobotCar-Seasons/"
INTRINSICS_LABELS = ("fx", "fy", "cx", "cy")


def image_name(name: str) -> str:
    """A name from the model or the v2 lists as the image's path under images/: without
    './' and with .jpg, since those files were made from the PNGs the release does not ship."""
    name = name.strip()
    while name.startswith("./"):
        name = name[2:]
    return name[:-4] + ".jpg" if name.endswith(".png") else name


def read_intrinsics(path: Path) -> Camera:
    """A PINHOLE 1024×1024 camera from the four 'label value' lines fx, fy, cx, cy."""
    path = Path(path)
    with open(path) as f:
        lines = [(n, line) for n, line in enumerate(f, 1) if line.strip()]
    if len(lines) < 4:
        raise DatasetError(f"{path}: expected four lines 'fx value', 'fy value', 'cx value', 'cy value'; found {len(lines)}")
    values = []
    for label, (lineno, line) in zip(INTRINSICS_LABELS, lines):
        tokens = line.split()
        given = tokens[0].rstrip(":=").lower() if tokens else ""
        try:
            if len(tokens) != 2 or (given in INTRINSICS_LABELS and given != label):
                raise ValueError
            values.append(float(tokens[1]))
        except ValueError:
            raise DatasetError(f"{path}:{lineno}: expected '{label} value', got {line.strip()!r}") from None
    return Camera("PINHOLE", *IMAGE_SIZE, tuple(values))


def read_cameras(root: Path) -> dict[str, Camera]:
    folder = root / "intrinsics"
    missing = [str(folder / f"{c}_intrinsics.txt") for c in CAMERAS if not (folder / f"{c}_intrinsics.txt").exists()]
    if missing:
        raise DatasetError(
            f"missing {', '.join(missing)}: copy the intrinsics/ folder of RobotCar Seasons ({DOWNLOAD}) to {folder}"
        )
    return {c: read_intrinsics(folder / f"{c}_intrinsics.txt") for c in CAMERAS}


def _camera_of(name: str, cameras: dict[str, Camera], where: str) -> Camera:
    parts = name.split("/")
    if len(parts) < 2 or parts[-2] not in cameras:
        raise DatasetError(f"{where}: image {name!r} is not in a {'/'.join(CAMERAS)} camera folder")
    return cameras[parts[-2]]


def read_reference_views(root: Path, cameras: dict[str, Camera]) -> list[View]:
    """The overcast-reference images of all.nvm, with world-to-camera poses, sorted by name."""
    path = root / REFERENCE_MODEL
    if not path.exists():
        raise DatasetError(
            f"{path} is missing: place RobotCar Seasons' 3D-models/all-merged/all.nvm there "
            f"(3D-models/ of {DOWNLOAD})"
        )
    views = []
    for cam in read_nvm(path).cameras:
        name = image_name(cam.name)
        if name.split("/")[0] == REFERENCE_CONDITION:  # the map is the reference condition only
            views.append(View(name, _camera_of(name, cameras, str(path)), cam.pose))
    if not views:
        raise DatasetError(f"{path}: no {REFERENCE_CONDITION}/ images in the model")
    return sorted(views, key=lambda v: v.name)


def read_v2_train(path: Path, cameras: dict[str, Camera]) -> dict[str, list[View]]:
    """Training images per condition with ground-truth world-to-camera poses, from lines
    'name m11 m12 m13 m14 ... m44' holding the camera-to-world matrix."""
    pool: dict[str, list[View]] = {}
    seen = set()
    for lineno, tokens in token_lines(path):
        where = f"{path}:{lineno}"
        if len(tokens) != 17:
            raise DatasetError(
                f"{where}: expected 'name' and a camera-to-world 4×4 matrix row by row (17 fields), got {len(tokens)}"
            )
        try:
            M = np.array(tokens[1:], dtype=np.float64).reshape(4, 4)
        except ValueError:
            raise DatasetError(f"{where}: non-numeric matrix in {' '.join(tokens)[:80]!r}") from None
        R = M[:3, :3]
        if not (np.allclose(M[3], [0, 0, 0, 1], atol=1e-6) and np.allclose(R @ R.T, np.eye(3), atol=1e-3)
                and np.linalg.det(R) > 0):
            raise DatasetError(f"{where}: not a rigid camera-to-world matrix (rotation, then last row 0 0 0 1)")
        name = image_name(tokens[0])
        parts = name.split("/")
        if len(parts) != 3 or parts[0] not in CONDITIONS:
            raise DatasetError(
                f"{where}: image {tokens[0]!r} is not '{{condition}}/{{camera}}/{{timestamp}}.png' "
                f"with a condition among {', '.join(CONDITIONS)}"
            )
        if name in seen:
            raise DatasetError(f"{where}: duplicate image {tokens[0]!r}")
        seen.add(name)
        view = View(name, _camera_of(name, cameras, where), Pose(R, M[:3, 3]).inverse())
        pool.setdefault(parts[0], []).append(view)
    return pool


def read_v2_test(path: Path, image_root: Path) -> dict[str, list[str]]:
    """Test image names per condition. A name without its condition folder ('rear/123.png')
    is found under the condition whose folder holds it."""
    found: dict[str, list[str]] = {c: [] for c in CONDITIONS}
    unknown, ambiguous = [], []
    for lineno, tokens in token_lines(path):
        parts = image_name(tokens[0]).split("/")
        if len(parts) >= 3 and parts[-3] in CONDITIONS:
            found[parts[-3]].append("/".join(parts[-3:]))
            continue
        if len(parts) < 2 or parts[-2] not in CAMERAS:
            raise DatasetError(f"{path}:{lineno}: expected '[condition/]camera/timestamp.png', got {tokens[0]!r}")
        where = [c for c in CONDITIONS if (image_root / c / parts[-2] / parts[-1]).exists()]
        if len(where) == 1:
            found[where[0]].append(f"{where[0]}/{parts[-2]}/{parts[-1]}")
        else:
            (ambiguous if where else unknown).append(tokens[0])
    if unknown or ambiguous:
        problem = [f"{len(unknown)} test images are under no images/{{condition}}/ ({first_names(unknown)})"] if unknown else []
        problem += [f"{len(ambiguous)} are under several conditions ({first_names(ambiguous)})"] if ambiguous else []
        raise DatasetError(f"{path}: {'; '.join(problem)}; unzip every images/{{condition}}.zip into {image_root}")
    return found


def scan_queries(image_root: Path, exclude: set[str]) -> dict[str, list[str]]:
    """v1: every image of each condition, as hloc lists them, less the training images."""
    return {
        c: [n for cam in CAMERAS for n in sorted(f"{c}/{cam}/{p.name}" for p in (image_root / c / cam).glob("*.jpg"))
            if n not in exclude]
        for c in CONDITIONS
    }


def _require_images(image_root: Path, names: list[str], what: str) -> None:
    missing = [n for n in names if not (image_root / n).exists()]
    if missing:
        folders = sorted({n.split("/")[0] for n in missing})
        raise DatasetError(
            f"{image_root}: {len(missing)} of {len(names)} {what} images are missing ({first_names(missing)}); "
            f"unzip {', '.join(f'images/{c}.zip' for c in folders)} of {DOWNLOAD} into {image_root}"
        )


def _require_camera_folders(image_root: Path) -> None:
    """Every query image lies in a camera folder, the only place its intrinsics come from:
    an image elsewhere would be dropped from the queries without a word."""
    stray = []
    for condition in CONDITIONS:
        for entry in sorted((image_root / condition).iterdir()):
            if entry.is_dir() and entry.name not in CAMERAS:
                stray += sorted(p.relative_to(image_root).as_posix() for p in entry.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
            elif entry.is_file() and entry.suffix.lower() in IMAGE_SUFFIXES:
                stray.append(entry.relative_to(image_root).as_posix())
    if stray:
        raise DatasetError(
            f"{image_root}: {len(stray)} images are in no {'/'.join(CAMERAS)} camera folder, so they have no intrinsics "
            f"({first_names(stray)}); move each into images/{{condition}}/{{camera}}/ or away"
        )


def load_robotcar(root: Path, name: str = "robotcar", target_conditions: list[str] | None = None) -> Dataset:
    """RobotCar Seasons as a Dataset: overcast-reference images of all.nvm as references,
    the nine conditions' queries (v2 test list if present, else every image), the v2
    training images with poses as the training pool, ground truth where given."""
    root = Path(root)
    image_root = root / "images"
    target_conditions = list(target_conditions or CONDITIONS)
    unknown = [c for c in target_conditions if c not in CONDITIONS]
    if unknown:
        raise DatasetError(f"{name}: unknown target conditions {unknown}; RobotCar Seasons has {list(CONDITIONS)}")
    absent = [c for c in (REFERENCE_CONDITION, *CONDITIONS) if not (image_root / c).is_dir()]
    if absent:
        raise DatasetError(
            f"{image_root}: no folder for {', '.join(absent)}; download RobotCar Seasons ({DOWNLOAD}) and unzip "
            f"each images/{{condition}}.zip into {image_root} so that {image_root}/{{condition}}/{{left,rear,right}}/ exist"
        )
    cameras = read_cameras(root)
    _require_camera_folders(image_root)
    references = read_reference_views(root, cameras)
    _require_images(image_root, [v.name for v in references], "reference")

    training_pool = read_v2_train(root / V2_TRAIN, cameras) if (root / V2_TRAIN).exists() else {}
    train_names = {v.name for views in training_pool.values() for v in views}
    _require_images(image_root, sorted(train_names), "training")
    if (root / V2_TEST).exists():
        names = read_v2_test(root / V2_TEST, image_root)
        _require_images(image_root, [n for ns in names.values() for n in ns], "test")
        overlap = sorted(train_names.intersection(n for ns in names.values() for n in ns))
        if overlap:
            raise DatasetError(f"{root / V2_TEST}: {len(overlap)} test images are also training images ({first_names(overlap)})")
    else:
        names = scan_queries(image_root, train_names)
    empty = [c for c in target_conditions if not names[c]]
    if empty:
        raise DatasetError(f"{image_root}: target conditions {empty} have no query images")
    queries = {c: [View(n, _camera_of(n, cameras, str(image_root))) for n in names[c]] for c in CONDITIONS}

    dataset = Dataset(
        name=name,
        root=root,
        image_root=image_root,
        references=references,
        queries=queries,
        target_conditions=target_conditions,
        training_pool=training_pool,
        submission_keeps_camera=True,
    )
    return attach_ground_truth(dataset)
