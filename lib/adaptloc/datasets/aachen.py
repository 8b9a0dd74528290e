"""Aachen Day-Night (v1.1, and v1.0's NVM model), read from its own layout.

    {root}/images_upright/db/*.jpg, images_upright/query/{condition}/{camera}/*.jpg
    {root}/queries/{condition}_time_queries_with_intrinsics.txt   name MODEL w h params...
    {root}/3D-models/aachen_v_1_1/{cameras,images,points3D}.{bin,txt}   (v1.1)
    {root}/3D-models/aachen_cvpr2018_db.nvm                           (v1.0)
    {root}/ground_truth/{condition}.txt  (optional; submission format, bare file names)

The embedded synthetic dataset is written in this layout and read by this same code.
"""
from __future__ import annotations

import re
from pathlib import Path

from ..camera import Camera
from ..io.colmap import has_model, read_registered_images
from ..io.files import token_lines
from .base import IMAGE_SUFFIXES, Dataset, DatasetError, View, first_names
from .ground_truth import attach_ground_truth

QUERY_FILE = re.compile(r"^(?P<condition>.+)_time_queries_with_intrinsics\.txt$")
MODEL_V1_1 = Path("3D-models/aachen_v_1_1")
MODEL_V1_0_NVM = Path("3D-models/aachen_cvpr2018_db.nvm")


def read_query_intrinsics(path: Path) -> list[View]:
    """Parse `name MODEL width height params...`, one query per line."""
    views = []
    for lineno, tokens in token_lines(path):
        try:
            camera = Camera.from_tokens(tokens[1:])
        except ValueError as e:
            raise DatasetError(
                f"{path}:{lineno}: malformed intrinsics line ({e}); "
                "expected 'name MODEL width height params...'"
            ) from None
        views.append(View(tokens[0], camera))
    if not views:
        raise DatasetError(f"{path}: no queries listed")
    return views


def check_queries(image_root: Path, queries: dict[str, list[View]], files: dict[str, Path]) -> None:
    """Every intrinsics line names one image file, and every image beside the listed
    queries has an intrinsics line (an unlisted query would silently never be localized)."""
    condition_of: dict[str, str] = {}
    for condition, views in queries.items():
        for v in views:
            if v.name in condition_of:
                other = files[condition_of[v.name]]
                raise DatasetError(f"{files[condition]}: query {v.name} is listed twice (also in {other}); keep one line")
            condition_of[v.name] = condition
        missing = [v.name for v in views if not (image_root / v.name).is_file()]
        if missing:
            raise DatasetError(
                f"{files[condition]}: {len(missing)} of {len(views)} listed queries have no image under {image_root} "
                f"({first_names(missing)}); unzip the query images there or remove their lines"
            )
    folders = {(image_root / n).parent for n in condition_of}
    unlisted = sorted(
        rel for folder in folders for p in folder.iterdir()
        if p.suffix.lower() in IMAGE_SUFFIXES and (rel := p.relative_to(image_root).as_posix()) not in condition_of
    )
    if unlisted:
        raise DatasetError(
            f"{image_root}: {len(unlisted)} query images have no intrinsics line in "
            f"{next(iter(files.values())).parent}/*_time_queries_with_intrinsics.txt ({first_names(unlisted)}); "
            "add a line 'name MODEL width height params...' for each or move the images away"
        )


def read_reference_views(root: Path) -> list[View]:
    if has_model(root / MODEL_V1_1):
        return [View(n, c, p) for n, c, p in read_registered_images(root / MODEL_V1_1)]
    if (root / MODEL_V1_0_NVM).exists():
        from ..io.nvm import read_nvm_views

        return read_nvm_views(root / MODEL_V1_0_NVM, root / "images_upright")
    raise DatasetError(
        f"{root}: no reference model; place Aachen v1.1's COLMAP model in {root / MODEL_V1_1} "
        f"(cameras.bin, images.bin, points3D.bin from aachen_v1_1.zip) or v1.0's {root / MODEL_V1_0_NVM}"
    )


def load_aachen(root: Path, name: str = "aachen", target_conditions: list[str] | None = None) -> Dataset:
    root = Path(root)
    if not (root / "images_upright").is_dir():
        raise DatasetError(
            f"{root / 'images_upright'} is missing: unzip Aachen's database_and_query_images.zip "
            f"so that {root}/images_upright/db/ and images_upright/query/ exist"
        )
    query_files = sorted((root / "queries").glob("*_time_queries_with_intrinsics.txt"))
    if not query_files:
        raise DatasetError(
            f"{root / 'queries'}: no *_time_queries_with_intrinsics.txt; copy Aachen's queries/ folder there"
        )
    files = {QUERY_FILE.match(p.name)["condition"]: p for p in query_files}
    queries = {condition: read_query_intrinsics(p) for condition, p in files.items()}
    check_queries(root / "images_upright", queries, files)
    target_conditions = list(target_conditions or ["night"])
    missing = [c for c in target_conditions if c not in queries]
    if missing:
        raise DatasetError(
            f"{root / 'queries'}: target conditions {missing} have no query file; found {sorted(queries)}"
        )
    references = read_reference_views(root)
    missing = [v.name for v in references if not (root / "images_upright" / v.name).is_file()]
    if missing:
        raise DatasetError(
            f"{root / 'images_upright'}: {len(missing)} of {len(references)} reference images of the model are missing "
            f"({first_names(missing)}); unzip Aachen's database_and_query_images.zip there"
        )
    dataset = Dataset(
        name=name,
        root=root,
        image_root=root / "images_upright",
        references=references,
        queries=queries,
        target_conditions=target_conditions,
    )
    return attach_ground_truth(dataset)
