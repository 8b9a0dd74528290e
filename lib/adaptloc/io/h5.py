"""HDF5 files in hloc's layout.

features: one group per image name ('/' kept as nested groups) with `keypoints` (N×2
float32, pixel coordinates with (0, 0) the centre of the top-left pixel), `descriptors`
(D×N), `scores` (N) and `image_size` (w, h).
matches: one group per pair, `{name0}/{name1}` with '/' inside names replaced by '-' (hloc's
`names_to_pair`), with `matches0` (N0 int32, −1 where none) and `matching_scores0`.
Every file carries, as root attributes, what made it.
"""
from __future__ import annotations

import contextlib
import json
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..backbones.base import Features
from .files import atomic_write


class DamagedFileError(OSError):
    """An intermediate the pipeline wrote is unreadable (truncated copy, full disk, bad sector)."""


REBUILD = "delete it; it will be rebuilt by the rule that writes it"


@contextlib.contextmanager
def open_h5(path: Path | str, mode: str = "r"):
    """An HDF5 file of the pipeline, opened for reading (or mode 'a'); a truncated or
    corrupt file is a DamagedFileError naming it and the fix, not h5py's bare OSError."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such HDF5 file; the rule that writes it has not run")
    try:
        f = h5py.File(path, mode)
    except OSError as error:
        raise DamagedFileError(f"{path}: damaged or truncated HDF5 file ({error}); {REBUILD}") from None
    with f:
        yield f


@contextlib.contextmanager
def atomic_h5(path: Path | str, attrs: dict | None = None):
    """Write an HDF5 file under a temporary name and rename it on success, so a failed or
    interrupted stage never leaves a half-written output. Its attributes say what made it
    (`attrs`) and how (`made_with`, adaptloc.provenance; a gather passes its shards')."""
    from ..provenance import made_with

    with atomic_write(path) as tmp, h5py.File(tmp, "w") as f:
        attrs = dict(attrs or {})
        attrs.setdefault("made_with", made_with())
        set_attrs(f, attrs)
        yield f


def set_attrs(obj, attrs: dict) -> None:
    """Scalars and strings as attributes; anything else (lists, dicts) as JSON strings.
    Written in name order, so equal attributes give equal bytes however they were gathered
    (a sharded stage's gather writes them from a shard's file)."""
    obj.attrs["adaptloc_version"] = __version__
    for key, value in sorted(attrs.items()):
        if isinstance(value, (str, int, float, bool, np.integer, np.floating)):
            obj.attrs[key] = value
        else:
            obj.attrs[key] = json.dumps(value, default=str)


def list_groups(f: h5py.File) -> list[str]:
    """Names of the leaf groups (the images of a features file), '/' kept."""
    names = []
    f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Group) and "keypoints" in obj else None)
    return names


def write_features(f: h5py.File, name: str, features: Features) -> None:
    g = f.create_group(name)
    g.create_dataset("keypoints", data=features.keypoints.astype(np.float32))
    g.create_dataset("descriptors", data=np.ascontiguousarray(features.descriptors.T))
    g.create_dataset("scores", data=features.scores.astype(np.float32))
    g.create_dataset("image_size", data=np.asarray(features.image_size, dtype=np.int64))


def read_features(f: h5py.File, name: str) -> Features:
    try:
        g = f[name]
    except KeyError:
        raise KeyError(f"{f.filename}: no features for image {name!r}") from None
    return Features(
        keypoints=g["keypoints"][()],
        descriptors=g["descriptors"][()].T,
        scores=g["scores"][()],
        image_size=tuple(int(v) for v in g["image_size"][()]),
    )


def pair_key(name0: str, name1: str) -> str:
    return f"{name0.replace('/', '-')}/{name1.replace('/', '-')}"


def write_matches(f: h5py.File, name0: str, name1: str, matches0: np.ndarray, scores0: np.ndarray) -> None:
    g = f.create_group(pair_key(name0, name1))
    g.create_dataset("matches0", data=matches0.astype(np.int32))
    g.create_dataset("matching_scores0", data=scores0.astype(np.float32))


def read_matches(f: h5py.File, name0: str, name1: str) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (M×2) into the features of name0 and name1, and their scores (M)."""
    key = pair_key(name0, name1)
    if key in f:
        m0, s0 = f[key]["matches0"][()], f[key]["matching_scores0"][()]
        valid = m0 > -1
        return np.stack([np.flatnonzero(valid), m0[valid]], -1), s0[valid]
    key = pair_key(name1, name0)
    if key not in f:
        raise KeyError(f"{f.filename}: no matches for pair {name0} {name1}")
    m, s = read_matches(f, name1, name0)
    return m[:, ::-1].copy(), s
