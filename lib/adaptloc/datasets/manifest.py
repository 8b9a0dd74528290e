"""Dataset manifests: the files a run reads, listed by folder layout and grouped into parts,
so that a repaired, replaced, added or removed file reruns the stages that read its part.

Parts (the same two for every layout; see aachen.py, robotcar.py and colmap.py for the layouts):

    reference   reference images, the reference model (poses; intrinsics for Aachen),
                reference intrinsics (RobotCar's intrinsics/)
    queries     query images (RobotCar: every image of the nine conditions, the v2
                training images among them), query intrinsics (Aachen's queries/*.txt,
                RobotCar's intrinsics/), the RobotCar v2 train/test lists, ground_truth/

Files are found by globs only (no file is parsed), so listing Aachen's 6,697 reference
images is a directory walk and one stat per file. Optional files are listed when present.
Images are the suffixes the adapters take as images (IMAGE_SUFFIXES); other files in the
image folders are not read by any stage and are not listed.
"""
from __future__ import annotations

import csv
import hashlib
import os
from pathlib import Path

from .. import logger
from ..io.files import atomic_write
from .base import IMAGE_SUFFIXES, DatasetError

PARTS = ("reference", "queries")
MODES = ("stat", "content")
COLUMNS = ("path", "size", "mtime_ns")

# Aachen v1.1 (and v1.0) layout; the synthetic datasets are written in it.
_AACHEN_MODEL_FILES = [f"3D-models/aachen_v_1_1/{n}.{ext}" for n in ("cameras", "images", "points3D") for ext in ("bin", "txt")]
_AACHEN_NVM = "3D-models/aachen_cvpr2018_db.nvm"


def _images(root: Path, folder: str, skip: str | None = None) -> list[str]:
    """Image files under `root/folder` (recursively, through symbolic links: datasets are
    often linked in), as posix paths relative to root; `skip` is a subfolder left out."""
    top = root / folder
    out = []
    for dirpath, dirnames, filenames in os.walk(top, followlinks=True):
        if skip is not None and Path(dirpath) == top:
            dirnames[:] = [d for d in dirnames if d != skip]
        rel = Path(dirpath).relative_to(root)
        out += [(rel / f).as_posix() for f in filenames if os.path.splitext(f)[1].lower() in IMAGE_SUFFIXES]
    return out


def _existing(root: Path, names) -> list[str]:
    return [n for n in names if (root / n).is_file()]


def _globbed(root: Path, folder: str, pattern: str) -> list[str]:
    return [p.relative_to(root).as_posix() for p in (root / folder).glob(pattern) if p.is_file()]


def _aachen(root: Path) -> dict[str, list[str]]:
    return {
        # db/ and (v1.1) sequences/: every image folder but the queries'.
        "reference": _images(root, "images_upright", skip="query") + _existing(root, [*_AACHEN_MODEL_FILES, _AACHEN_NVM]),
        "queries": _images(root, "images_upright/query") + _globbed(root, "queries", "*_time_queries_with_intrinsics.txt")
        + _globbed(root, "ground_truth", "*.txt"),
    }


def _robotcar(root: Path) -> dict[str, list[str]]:
    from .robotcar import CAMERAS, CONDITIONS, REFERENCE_CONDITION, REFERENCE_MODEL, V2_TEST, V2_TRAIN

    # References and queries both take their intrinsics from these three files.
    intrinsics = _existing(root, [f"intrinsics/{c}_intrinsics.txt" for c in CAMERAS])
    return {
        "reference": _images(root, f"images/{REFERENCE_CONDITION}") + _existing(root, [REFERENCE_MODEL.as_posix()]) + intrinsics,
        "queries": [n for c in CONDITIONS for n in _images(root, f"images/{c}")] + intrinsics
        + _existing(root, [V2_TRAIN, V2_TEST]) + _globbed(root, "ground_truth", "*.txt"),
    }


def _colmap(root: Path) -> dict[str, list[str]]:
    from .colmap import GROUND_TRUTH, REFERENCE, REFERENCE_MODEL, RESERVED

    conditions = [p.name for p in root.iterdir() if p.is_dir() and p.name not in RESERVED] if root.is_dir() else []
    return {
        "reference": _images(root, REFERENCE) + _globbed(root, REFERENCE_MODEL, "*.bin") + _globbed(root, REFERENCE_MODEL, "*.txt"),
        "queries": [n for c in conditions for n in _images(root, c)] + _globbed(root, GROUND_TRUTH, "*.txt"),
    }


def manifest_files(type: str, root: Path | str) -> dict[str, list[str]]:
    """Per part, the sorted paths (posix, relative to `root`) of the files a run reads.
    A missing folder lists nothing (Snakemake names a missing dataset folder itself)."""
    from . import DATASET_TYPES

    root = Path(root)
    if type in ("synthetic", "aachen"):
        parts = _aachen(root)
    elif type == "robotcar":
        parts = _robotcar(root)
    elif type == "colmap":
        parts = _colmap(root)
    else:
        raise DatasetError(f"unknown dataset type {type!r}; expected one of {DATASET_TYPES}")
    return {part: sorted(set(names)) for part, names in parts.items()}


def _check(part: str, mode: str) -> None:
    if part not in PARTS:
        raise ValueError(f"unknown manifest part {part!r}; expected one of {PARTS}")
    if mode not in MODES:
        raise ValueError(f"manifest must be one of {MODES}, got {mode!r} (config.yaml: manifest)")


def file_sha256(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def manifest_rows(type: str, root: Path | str, part: str, mode: str) -> list[dict]:
    """One row per file of `part`: path, size, mtime_ns, and sha256 in content mode."""
    _check(part, mode)
    root = Path(root)
    rows = []
    for name in manifest_files(type, root)[part]:
        st = (root / name).stat()
        row = dict(path=name, size=st.st_size, mtime_ns=st.st_mtime_ns)
        if mode == "content":
            row["sha256"] = file_sha256(root / name)
        rows.append(row)
    return rows


def fingerprint(type: str, root: Path | str, part: str, mode: str) -> str:
    """sha256 over the sorted (path, size, mtime_ns) of a part's files (stat), or over
    (path, sha256 of the file) (content: a rewrite with the same bytes changes nothing).
    It changes when a file of the part is repaired, replaced, added or removed."""
    h = hashlib.sha256(f"{mode}\n".encode())
    for r in manifest_rows(type, root, part, mode):
        fields = (r["path"], r["sha256"]) if mode == "content" else (r["path"], r["size"], r["mtime_ns"])
        h.update(("\0".join(map(str, fields)) + "\n").encode())
    return h.hexdigest()


def write_manifest(type: str, root: Path | str, part: str, mode: str, path: Path | str) -> Path:
    """`path` (CSV: path, size, mtime_ns, and sha256 in content mode), written under a
    temporary name and renamed, so a killed job never leaves a partial manifest."""
    rows = manifest_rows(type, root, part, mode)
    if not rows:
        section = {"robotcar": "Running on RobotCar Seasons", "colmap": "Your own place"}.get(type, "Running on Aachen Day-Night v1.1")
        raise DatasetError(f"{root}: no {part} files in the {type} layout; place the dataset as README.md's "
                           f"\"{section}\" says")
    with atomic_write(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, [*COLUMNS, "sha256"] if mode == "content" else list(COLUMNS))
        w.writeheader()
        w.writerows(rows)
    logger.info("%s %s: %d files, %.1f MB (%s)", root, part, len(rows), sum(r["size"] for r in rows) / 1e6, mode)
    return Path(path)


def read_manifest(path: Path | str) -> list[dict]:
    """The rows of a manifest CSV (size and mtime_ns as integers)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r["size"], r["mtime_ns"] = int(r["size"]), int(r["mtime_ns"])
    return rows
