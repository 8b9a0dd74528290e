"""Optional ground-truth query poses: `ground_truth/{condition}.txt` under a dataset root,
in the submission format (names as the dataset's submissions name images)."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ..io.poses import read_poses
from .base import Dataset, DatasetError, first_names


def ground_truth_expected(kind: str, root: str | Path, condition: str) -> bool:
    """Whether a dataset's `condition` will have ground-truth poses, known before it is
    loaded (the workflow decides from it which streams it can score): a synthetic dataset
    always (its generator writes them), any other where `ground_truth/{condition}.txt` is."""
    return kind == "synthetic" or (Path(root) / "ground_truth" / f"{condition}.txt").is_file()


def attach_ground_truth(dataset: Dataset) -> Dataset:
    """Fill `View.pose` of every query of a condition that has a ground-truth file: every
    query of that condition must be listed (all or none), and every pose must name a query
    (or a training image) of it."""
    for condition, views in dataset.queries.items():
        path = dataset.root / "ground_truth" / f"{condition}.txt"
        if not path.exists():
            continue
        poses = read_poses(path)
        names = [dataset.submission_name(v.name) for v in views]  # unique: Dataset.check_submission_names
        missing = [n for n in names if n not in poses]
        if missing:
            raise DatasetError(
                f"{path}: {len(missing)} of {len(views)} {condition} queries have no pose ({first_names(missing)}); "
                "list every query or remove the file"
            )
        known = set(names) | {dataset.submission_name(v.name) for v in dataset.training_pool.get(condition, [])}
        unknown = [n for n in poses if n not in known]
        if unknown:
            raise DatasetError(
                f"{path}: {len(unknown)} poses name no {condition} query ({first_names(unknown)}); "
                f"names are as submissions write them (e.g. {names[0]!r}): fix or remove those lines"
            )
        dataset.queries[condition] = [replace(v, pose=poses[n]) for v, n in zip(views, names)]
    return dataset
