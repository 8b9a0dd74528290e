"""Dataset adapters: each turns a dataset's own layout into a base.Dataset."""
from __future__ import annotations

from pathlib import Path

from .base import Dataset, DatasetError, View

DATASET_TYPES = ("synthetic", "aachen", "robotcar", "colmap")


def load_dataset(name: str, type: str, root: Path | str, target_conditions: list[str] | None = None, **options) -> Dataset:
    """The adapter for `type`. Synthetic datasets are written in the Aachen v1.1 layout, so
    the Aachen adapter reads them with no special case. `options` are a place's own
    (colmap: the model giving the references' poses, cameras per folder)."""
    if type in ("synthetic", "aachen"):
        from .aachen import load_aachen

        return load_aachen(Path(root), name, target_conditions)
    if type == "robotcar":
        from .robotcar import load_robotcar

        return load_robotcar(Path(root), name, target_conditions)
    if type == "colmap":
        from .colmap import load_colmap

        return load_colmap(Path(root), name, target_conditions, **options)
    raise DatasetError(f"unknown dataset type {type!r}; expected one of {DATASET_TYPES}")


__all__ = ["Dataset", "DatasetError", "View", "load_dataset", "DATASET_TYPES"]
