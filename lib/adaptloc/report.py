"""Report figures: the paper's recall table (Markdown and a bar chart), training curves,
and inlier matches of a query with its best reference image, pretrained vs adapted."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def recall_markdown(recall: pd.DataFrame) -> str:
    """One row per method, one column per condition, cells 'a / b / c' at the three
    thresholds as in the paper's tables."""
    recall = recall.copy()
    recall["cell"] = recall.recall.map(lambda r: "–" if pd.isna(r) else f"{r:.1f}")
    conditions = list(dict.fromkeys(recall.condition))
    thresholds = list(dict.fromkeys(zip(recall.threshold_m, recall.threshold_deg)))
    head = " / ".join(f"{m:g} m, {d:g}°" for m, d in thresholds)
    lines = [f"Recall (%) at {head}; n = test queries.", "",
             "| method | " + " | ".join(f"{c} (n = {int(recall[recall.condition == c].n_queries.iloc[0])})" for c in conditions) + " |",
             "| --- |" + " --- |" * len(conditions)]
    for method in dict.fromkeys(recall.method):
        cells = [" / ".join(recall[(recall.method == method) & (recall.condition == c)].sort_values("threshold_m").cell) for c in conditions]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def recall_bars(recall: pd.DataFrame, path: Path) -> Path:
    plt = _pyplot()
    conditions = list(dict.fromkeys(recall.condition))
    methods = list(dict.fromkeys(recall.method))
    thresholds = sorted(set(zip(recall.threshold_m, recall.threshold_deg)))
    fig, axes = plt.subplots(1, len(conditions), figsize=(4.5 * len(conditions), 3.6), squeeze=False)
    width = 0.8 / max(len(methods), 1)
    for ax, c in zip(axes[0], conditions):
        for i, m in enumerate(methods):
            sub = recall[(recall.condition == c) & (recall.method == m)].sort_values("threshold_m")
            ax.bar(np.arange(len(thresholds)) + i * width, sub.recall.fillna(0), width, label=m)
        ax.set_xticks(np.arange(len(thresholds)) + width * (len(methods) - 1) / 2, [f"{t:g} m, {d:g}°" for t, d in thresholds])
        ax.set_ylim(0, 100)
        ax.set_title(c)
        ax.set_ylabel("recall (%)")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def training_curves(logs: dict[str, Path], path: Path) -> Path:
    """Total training loss (smoothed), validation loss and correct validation matches
    (what the checkpoint is chosen by) per method/condition."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.6))
    for label, log in logs.items():
        df = pd.read_csv(log)
        train = df[df.split == "train"]
        val = df[df.split != "train"]
        if len(train):
            axes[0].plot(train.step, train.total.rolling(10, min_periods=1).mean(), label=label)
        axes[1].plot(val.step, val.total, marker=".", label=label)
        if "matches" in val:
            axes[2].plot(val.step, val.matches, marker=".", label=label)
    axes[0].set_title("training loss (weighted total, 10-step mean)")
    axes[1].set_title("validation loss (weighted total)")
    axes[2].set_title("validation: correct mutual-NN matches per pair")
    for ax in axes:
        ax.set_xlabel("step")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def inlier_matches(query_image: np.ndarray, reference_images: dict[str, np.ndarray], panels: list[dict], path: Path) -> Path:
    """One row per panel: the query beside its best reference with the PnP inlier matches
    drawn. panel: {'title', 'reference', 'query_xy' N×2, 'reference_xy' N×2}."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 3.9 * len(panels)), squeeze=False)
    for ax, p in zip(axes[:, 0], panels):
        ref = reference_images[p["reference"]]
        h = max(query_image.shape[0], ref.shape[0])
        canvas = np.zeros((h, query_image.shape[1] + ref.shape[1], 3), np.uint8)
        canvas[: query_image.shape[0], : query_image.shape[1]] = query_image
        canvas[: ref.shape[0], query_image.shape[1] :] = ref
        ax.imshow(canvas)
        for (x0, y0), (x1, y1) in zip(p["query_xy"], p["reference_xy"]):
            ax.plot([x0, x1 + query_image.shape[1]], [y0, y1], lw=0.5, color="lime")
        ax.set_title(f"{p['title']}: {len(p['query_xy'])} inliers with {p['reference']}", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def read_inliers(localization_log: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per query: the inlier query keypoints and their 3D point ids."""
    import h5py

    from .io.h5 import open_h5

    out = {}
    with open_h5(localization_log) as f:
        f.visititems(lambda n, g: out.__setitem__(n, (g["inlier_keypoints"][()], g["inlier_point3D_ids"][()]))
                     if isinstance(g, h5py.Group) and "inlier_keypoints" in g else None)
    return out


def representative_query(before: dict, after: dict, names: list[str]) -> str:
    """The query whose inlier gain is the median among `names`: a typical case, not the best."""
    gains = sorted((len(after.get(n, ([],))[0]) - len(before.get(n, ([],))[0]), n) for n in names)
    return gains[len(gains) // 2][1]


def inlier_panel(title: str, query: str, inliers: tuple[np.ndarray, np.ndarray], query_keypoints: np.ndarray,
                 point_ids: dict[str, np.ndarray], db_keypoints) -> dict:
    """The reference image that observes most of a query's inlier 3D points, and the
    inlier matches with it. db_keypoints: name -> N×2 reference keypoints."""
    kp, pids = inliers
    best, best_mask = None, np.zeros(0, bool)
    for ref, ids in point_ids.items():
        mask = np.isin(pids, ids)
        if mask.sum() > best_mask.sum():
            best, best_mask = ref, mask
    if best is None:
        return dict(title=title, reference=next(iter(point_ids)), query_xy=np.zeros((0, 2)), reference_xy=np.zeros((0, 2)))
    ids = point_ids[best]
    where = {int(p): i for i, p in enumerate(ids) if p >= 0}
    ref_xy = db_keypoints(best)[[where[int(p)] for p in pids[best_mask]]]
    return dict(title=title, reference=best, query_xy=query_keypoints[kp[best_mask]], reference_xy=ref_xy)


def qualitative_matches(dataset, condition: str, test_names: list[str], shown: str, *, before: Path, after: Path,
                        features_before: Path, features_after: Path, db: Path, model: Path, output: Path) -> Path:
    """Inlier matches of the test query whose inlier gain is the median, with the
    reference image that observes most of its inliers: the starting network (localization
    log `before`, query features `features_before`) above the `shown` method's."""
    import pycolmap

    from .io.h5 import open_h5
    from .io.images import read_image
    from .localization import MapIndex

    inliers_before, inliers_after = read_inliers(before), read_inliers(after)
    query = representative_query(inliers_before, inliers_after, test_names)
    index = MapIndex.from_reconstruction(pycolmap.Reconstruction(str(model)))
    with open_h5(db) as fdb, open_h5(features_before) as fb, open_h5(features_after) as fa:
        def db_keypoints(n):
            return fdb[n]["keypoints"][()]

        panels = [
            inlier_panel(f"pretrained, {condition} query {query}", query, inliers_before[query], fb[query]["keypoints"][()],
                         index.point_ids, db_keypoints),
            inlier_panel(f"{shown}, median-gain {condition} query", query, inliers_after[query], fa[query]["keypoints"][()],
                         index.point_ids, db_keypoints),
        ]
    images = {x["reference"]: read_image(dataset.image_root / x["reference"]) for x in panels}
    return inlier_matches(read_image(dataset.image_root / query), images, panels, output)


def inlier_table(logs: dict[str, Path], split: pd.DataFrame, min_inliers: int, submission_name) -> pd.DataFrame:
    """One row per method and test query: its name (as poses.txt writes it), condition,
    PnP inliers, and `confident`: at least `min_inliers`, the registration's rule for
    trusting a pose. Read from each method's localization.h5."""
    from .io.h5 import open_h5

    tests = split[split.split == "test"]
    rows = []
    for method, path in logs.items():
        with open_h5(path) as f:
            for name, condition in zip(tests.name, tests.condition):
                if name in f:
                    n = int(f[name]["num_inliers"][()])
                    rows.append((method, condition, submission_name(name), n, n >= min_inliers))
    return pd.DataFrame(rows, columns=["method", "condition", "name", "num_inliers", "confident"])


def inlier_markdown(df: pd.DataFrame, min_inliers: int) -> str:
    """Per condition and method: queries, median and quartiles of the inliers, and the
    share with at least `min_inliers` (confident poses)."""
    lines = [f"PnP inliers of the test queries per method; confident = at least {min_inliers} inliers "
             "(registration.min_inliers). More inliers with the same map = better matches.", "",
             "| condition | method | n | median | 25 % – 75 % | confident |", "| --- | --- | --- | --- | --- | --- |"]
    for (condition, method), g in df.groupby(["condition", "method"], sort=False):
        q1, med, q3 = np.percentile(g.num_inliers, [25, 50, 75])
        lines.append(f"| {condition} | {method} | {len(g)} | {med:.0f} | {q1:.0f} – {q3:.0f} | "
                     f"{g.confident.sum()} ({100 * g.confident.mean():.0f} %) |")
    return "\n".join(lines) + "\n"


def inlier_boxes(df: pd.DataFrame, min_inliers: int, path: Path) -> Path:
    """A box plot of the inliers per method, one panel per condition, the confidence line dashed."""
    plt = _pyplot()
    conditions = list(dict.fromkeys(df.condition)) or ["(no queries)"]
    fig, axes = plt.subplots(1, len(conditions), figsize=(4.5 * len(conditions), 3.6), squeeze=False)
    for ax, c in zip(axes[0], conditions):
        sub = df[df.condition == c]
        methods = list(dict.fromkeys(sub.method))
        if methods:
            ax.boxplot([sub[sub.method == m].num_inliers for m in methods], tick_labels=methods)
        ax.axhline(min_inliers, ls="--", color="grey", lw=1)
        ax.set_title(c)
        ax.set_ylabel("PnP inliers")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
