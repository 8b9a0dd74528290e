"""Seeded few-shot split: per target condition n_train training, n_val validation and the
rest test queries (the paper's Aachen split: 20 / 16 / 62 of 98 night queries). Queries of
other conditions are all test queries."""
from __future__ import annotations

import hashlib
from pathlib import Path

import pandas as pd

from . import logger
from .datasets.base import Dataset, DatasetError
from .io.files import atomic_write

SPLIT_COLUMNS = ["name", "condition", "split"]


def make_split(dataset: Dataset, n_train: int, n_val: int, seed: int) -> pd.DataFrame:
    """One row per image: name, condition, split in {train, val, test}.

    Train and val images come from the condition's training pool when the dataset has one
    (RobotCar CSC), otherwise from its queries. Each image's role is a function of its
    name, its condition and the seed only (`name_rank`), not of the list it comes in: a
    missing or added image changes no other image's role unless it was itself drawn.
    """
    rows = []
    for condition, queries in dataset.queries.items():
        names = sorted(v.name for v in queries)
        if condition not in dataset.target_conditions:
            rows += [(n, condition, "test") for n in names]
            continue
        pool = sorted(v.name for v in dataset.training_pool.get(condition, []))
        from_pool = bool(pool)
        candidates = pool if from_pool else names
        needed = n_train + n_val + (0 if from_pool else 1)
        if len(candidates) < needed and dataset.small_split_is_test:
            logger.warning("split %s/%s: %d images cannot give %d train + %d val + at least 1 test: all are test queries, "
                           "localized by the pretrained network; adaptation needs at least %d images of %s (and at least "
                           "registration.min_train_images of its training images registered)",
                           dataset.name, condition, len(candidates), n_train, n_val, needed, condition)
            rows += [(n, condition, "test") for n in names]
            continue
        if len(candidates) < needed:
            raise DatasetError(
                f"{dataset.name}/{condition}: {len(candidates)} images cannot give "
                f"{n_train} train + {n_val} val" + ("" if from_pool else " + at least 1 test")
                + "; lower split.n_train / split.n_val in config.yaml"
            )
        order = sorted(candidates, key=lambda n: name_rank(n, condition, seed))
        train, val = set(order[:n_train]), set(order[n_train : n_train + n_val])
        if from_pool:
            rows += [(n, condition, "train" if n in train else "val") for n in sorted(train | val)]
            rows += [(n, condition, "test") for n in names]
        else:
            rows += [(n, condition, "train" if n in train else "val" if n in val else "test") for n in names]
        counts = {s: sum(1 for r in rows if r[1] == condition and r[2] == s) for s in ("train", "val", "test")}
        logger.info("split %s/%s: %s", dataset.name, condition, counts)
    return pd.DataFrame(rows, columns=SPLIT_COLUMNS)


def name_rank(name: str, condition: str, seed: int) -> str:
    """A seeded pseudo-random key of one image: sorting by it draws the split (and the
    few-shot subsets) independently of which other images are present."""
    return hashlib.sha256(f"{seed}\0{condition}\0{name}".encode()).hexdigest()


def write_split(split: pd.DataFrame, path: Path) -> Path:
    with atomic_write(path) as tmp:
        split.to_csv(tmp, index=False)
    return Path(path)


def read_split(path: Path) -> pd.DataFrame:
    split = pd.read_csv(path)
    if list(split.columns) != SPLIT_COLUMNS:
        raise DatasetError(f"{path}: expected columns {SPLIT_COLUMNS}, got {list(split.columns)}")
    return split


def evaluation_queries(split: pd.DataFrame, which: tuple[str, ...] = ("test",)) -> dict[str, list[str]]:
    """Query names per condition of the splits in `which` (test queries by default; the
    validation images for validation localization), in file order."""
    rows = split[split.split.isin(which)]
    return {c: rows[rows.condition == c].name.tolist() for c in dict.fromkeys(rows.condition)}
