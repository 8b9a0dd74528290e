"""Seeded few-shot split: per target condition n_train training, n_val validation and the
rest test queries (the paper's Aachen split: 20 / 16 / 62 of 98 night queries), or the
training and validation images named in a list file. Queries of other conditions are all
test queries."""
from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pandas as pd

from . import logger
from .datasets.base import Dataset, DatasetError
from .io.files import atomic_write

SPLIT_COLUMNS = ["name", "condition", "split"]


def make_split(dataset: Dataset, n_train: int, n_val: int, seed: int, file: str | Path | None = None) -> pd.DataFrame:
    """One row per image: name, condition, split in {train, val, test}.

    Train and val images come from the condition's training pool when the dataset has one
    (RobotCar CSC), otherwise from its queries. Each image's role is a function of its
    name, its condition and the seed only (`name_rank`), not of the list it comes in: a
    missing or added image changes no other image's role unless it was itself drawn.
    With `file` (`read_split_file`), the images it names are the training and validation
    images and n_train, n_val and seed are not used.
    """
    listed = read_split_file(file) if file is not None else None
    rows, known = [], set()
    for condition, queries in dataset.queries.items():
        names = sorted(v.name for v in queries)
        if condition not in dataset.target_conditions:
            rows += [(n, condition, "test") for n in names]
            continue
        pool = sorted(v.name for v in dataset.training_pool.get(condition, []))
        candidates = pool or names
        if listed is None:
            roles = _draw(dataset, condition, candidates, bool(pool), n_train, n_val, seed)
        else:
            known |= set(candidates)
            roles = {n: listed[n] for n in candidates if n in listed}
        if pool:  # a pool's images are no queries: its few-shot rows, then every query as a test query
            rows += [(n, condition, roles[n]) for n in sorted(roles)]
            rows += [(n, condition, "test") for n in names]
        else:
            rows += [(n, condition, roles.get(n, "test")) for n in names]
        counts = {s: sum(1 for r in rows if r[1] == condition and r[2] == s) for s in ("train", "val", "test")}
        logger.info("split %s/%s%s: %s", dataset.name, condition, f" from {file}" if listed is not None else "", counts)
    unknown = sorted(set(listed or ()) - known)
    if unknown:
        raise DatasetError(f"{file}: {len(unknown)} listed images are no image of a target condition "
                           f"({', '.join(dataset.target_conditions)}) of {dataset.name}: {', '.join(unknown[:5])}"
                           + (" ..." if len(unknown) > 5 else "") + "; name them as in splits.csv (relative to the "
                           "dataset root, e.g. night/IMG_0001.jpg)")
    return pd.DataFrame(rows, columns=SPLIT_COLUMNS)


def _draw(dataset: Dataset, condition: str, candidates: list[str], from_pool: bool, n_train: int, n_val: int,
          seed: int) -> dict[str, str]:
    """The seeded train / val roles of one condition (by `name_rank`); none where a place
    has too few images (all test queries), an error elsewhere."""
    needed = n_train + n_val + (0 if from_pool else 1)
    if len(candidates) < needed and dataset.small_split_is_test:
        logger.warning("split %s/%s: %d images cannot give %d train + %d val + at least 1 test: all are test queries, "
                       "localized by the pretrained network; adaptation needs at least %d images of %s (and at least "
                       "registration.min_train_images of its training images registered)",
                       dataset.name, condition, len(candidates), n_train, n_val, needed, condition)
        return {}
    if len(candidates) < needed:
        raise DatasetError(
            f"{dataset.name}/{condition}: {len(candidates)} images cannot give "
            f"{n_train} train + {n_val} val" + ("" if from_pool else " + at least 1 test")
            + "; lower split.n_train / split.n_val in config.yaml"
        )
    order = sorted(candidates, key=lambda n: name_rank(n, condition, seed))
    return {n: "train" for n in order[:n_train]} | {n: "val" for n in order[n_train : n_train + n_val]}


def read_split_file(path: str | Path) -> dict[str, str]:
    """A list of few-shot images: one `name role` per line (role train or val; the name as
    in splits.csv, relative to the dataset root), `#` starts a comment."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: split list file not found (split.file in config.yaml); "
                           "write one 'name train|val' per line or remove split.file to draw the split")
    roles: dict[str, str] = {}
    for number, line in enumerate(path.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        # The role is the last word (spaces or tabs before it); a name may hold spaces.
        name, role = match.groups() if (match := re.fullmatch(r"(.+?)\s+(\S+)", line)) else ("", line)
        if not name or role not in ("train", "val"):
            raise DatasetError(f"{path}:{number}: expected 'name train|val', got {line!r}")
        if roles.setdefault(name, role) != role:
            raise DatasetError(f"{path}:{number}: {name} is listed as both {roles[name]} and {role}")
    if not roles:
        raise DatasetError(f"{path}: names no image; write one 'name train|val' per line")
    return roles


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
