"""Pose recall against ground truth: the share of test queries within (t m, r°) of their
true pose, per condition, in percent as the paper's tables. A query without a pose counts
as a miss; a condition without ground truth gets empty recall (upload the poses to
visuallocalization.net instead)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from . import logger
from .datasets.base import Dataset
from .geometry import Pose, pose_errors
from .io.files import atomic_write

RECALL_COLUMNS = ["method", "condition", "threshold_m", "threshold_deg", "recall", "n_queries"]


def method_recall(method: str, dataset: Dataset, test_names: dict[str, list[str]], poses: dict[str, Pose],
                  thresholds: list[tuple[float, float]]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(recall rows, per-query errors). `poses` is keyed by submission name;
    `test_names[condition]` lists the test queries by image name."""
    rows, errors = [], []
    for condition, names in test_names.items():
        truth = {v.name: v.pose for v in dataset.queries[condition]}
        known = dataset.has_ground_truth(condition)
        dt = np.full(len(names), np.inf)
        dr = np.full(len(names), np.inf)
        for i, name in enumerate(names):
            estimate = poses.get(dataset.submission_name(name))
            if known and estimate is not None:
                dt[i], dr[i] = pose_errors(estimate, truth[name])
            errors.append(dict(method=method, condition=condition, name=name, position_error_m=dt[i] if known else np.nan,
                               rotation_error_deg=dr[i] if known else np.nan, localized=estimate is not None))
        for t, r in thresholds:
            recall = 100.0 * np.mean((dt <= t) & (dr <= r)) if known and len(names) else np.nan
            rows.append(dict(method=method, condition=condition, threshold_m=t, threshold_deg=r, recall=recall, n_queries=len(names)))
        if not known:
            logger.warning("%s: no ground truth for %s; upload the poses file to visuallocalization.net for its recall", method, condition)
    return pd.DataFrame(rows, columns=RECALL_COLUMNS), pd.DataFrame(errors)


def write_csv(df: pd.DataFrame, path: Path) -> Path:
    with atomic_write(path) as tmp:
        df.to_csv(tmp, index=False, float_format="%.4g")
    return Path(path)


def aggregate(paths: list[Path]) -> pd.DataFrame:
    return pd.concat([pd.read_csv(p) for p in paths], ignore_index=True)[RECALL_COLUMNS]
