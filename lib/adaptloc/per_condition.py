"""The paper's per-condition table (its Table 1, on CSC RobotCar Seasons): the starting
network and each trained method per target condition, each condition with its own
adapted models, as the mean over the training seeds of the seeds sweep, beside the paired
differences against the starting network and of `ours` against `finetune`.

A condition whose few-shot images registered too few keeps the starting network for its
trained methods (stages.correspondences); its rows say so instead of passing the starting
network's numbers for an adapted method's.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

BASELINE = "pretrained"
CONDITION_COLUMNS = ["condition", "n_queries", "method", "threshold_m", "threshold_deg", "recall", "recall_std", "runs",
                     "adapted", "vs_pretrained", "vs_pretrained_low", "vs_pretrained_high", "vs_finetune", "vs_finetune_low",
                     "vs_finetune_high"]


def not_adapted(models: dict[str, tuple[str, str]]) -> dict[tuple[str, str], str]:
    """(method, condition) -> why its models kept the starting network, from the
    checkpoints (`models`: path -> (method, condition)); conditions adapted are left out."""
    from .io.checkpoints import load_checkpoint

    out = {}
    for path, (method, condition) in models.items():
        meta = load_checkpoint(path)
        if meta.get("trained") is False:
            out[(method, condition)] = str(meta.get("reason", "not trained"))
    return out


def conditions_table(seeds: pd.DataFrame, comparisons: pd.DataFrame, conditions: list[str], trained: set[str],
                     unadapted: dict[tuple[str, str], str]) -> pd.DataFrame:
    """One row per (target condition, method, threshold): recall (mean and std over the
    runs of the seeds sweep), whether a `trained` method adapted there ("yes" or why
    not; "" for a method that trains nothing), and its
    paired difference over queries and seeds against `pretrained` and, for `ours`,
    against `finetune` (seeds_comparisons.csv)."""
    rows = []
    diff = comparisons.set_index(["method", "baseline", "condition", "threshold_m", "threshold_deg"])
    for condition in conditions:
        sub = seeds[seeds.condition == condition]
        for (method, t, r), group in sub.groupby(["method", "threshold_m", "threshold_deg"], sort=False):
            row = dict(condition=condition, n_queries=int(group.n_queries.iloc[0]), method=method, threshold_m=t,
                       threshold_deg=r, recall=group.recall.mean(), recall_std=group.recall.std(ddof=1) if len(group) > 1 else 0.0,
                       runs=len(group), adapted=unadapted.get((method, condition), "yes") if method in trained else "")
            for baseline, key in ((BASELINE, "vs_pretrained"), ("finetune", "vs_finetune")):
                at = (method, baseline, condition, t, r)
                found = diff.loc[at] if at in diff.index else None
                row[key], row[f"{key}_low"], row[f"{key}_high"] = (
                    (found.difference, found.ci_low, found.ci_high) if found is not None else (np.nan,) * 3)
            rows.append(row)
    return pd.DataFrame(rows, columns=CONDITION_COLUMNS)


def _interval(row, key: str) -> str:
    if pd.isna(row[key]):
        return "–"
    return f"{row[key]:+.1f} [{row[f'{key}_low']:+.1f}, {row[f'{key}_high']:+.1f}]"


def conditions_markdown(table: pd.DataFrame) -> str:
    """A row per condition: each method's recall at the three thresholds (mean over the
    seeds), then the differences that carry the paper's claim at the middle threshold."""
    if table.recall.isna().all():
        return "No target condition has ground truth: nothing to tabulate.\n"
    thresholds = list(dict.fromkeys(zip(table.threshold_m, table.threshold_deg)))
    middle = thresholds[len(thresholds) // 2]
    methods = list(dict.fromkeys(table.method))
    runs = int(table[table.method != BASELINE].runs.max()) if (table.method != BASELINE).any() else 1
    head = " / ".join(f"{m:g} m, {d:g}°" for m, d in thresholds)
    at = f"{middle[0]:g} m, {middle[1]:g}°"
    pairs = [(m, BASELINE, "vs_pretrained") for m in methods if m != BASELINE]
    if "ours" in methods and "finetune" in methods:
        pairs.append(("ours", "finetune", "vs_finetune"))
    lines = [f"Recall (%) per target condition at {head}, each condition with its own adapted model; trained methods "
             f"as the mean over {runs} training seeds. Differences in points at ({at}), paired over the same queries "
             "and seeds: difference [95 % interval]; an interval that holds 0 is no difference.", "",
             "| condition (n) | " + " | ".join(methods) + " | " + " | ".join(f"{m} − {b}" for m, b, _ in pairs) + " |",
             "| --- |" + " --- |" * (len(methods) + len(pairs))]
    notes = []
    for condition, group in table.groupby("condition", sort=False):
        cells = []
        for method in methods:
            sub = group[group.method == method]
            recall = " / ".join("–" if pd.isna(v) else f"{v:.1f}" for v in sub.recall)
            reason = sub.adapted.iloc[0] if len(sub) else ""
            if reason not in ("", "yes"):
                recall += " (not adapted)"
                notes.append(f"{method} on {condition} is the starting network: {reason}")
            cells.append(recall)
        middle_rows = group[(group.threshold_m == middle[0]) & (group.threshold_deg == middle[1])].set_index("method")
        cells += [_interval(middle_rows.loc[m], key) if m in middle_rows.index else "–" for m, _, key in pairs]
        lines.append(f"| {condition} ({int(group.n_queries.iloc[0])}) | " + " | ".join(cells) + " |")
    return "\n".join(lines + [""] + [f"Not adapted: {n}." for n in notes]) + "\n"


def conditions_figure(table: pd.DataFrame, path: Path) -> Path:
    """Recall per condition, a bar per method (mean over the seeds, the std as an error
    bar), a panel per threshold."""
    from .report import _pyplot

    plt = _pyplot()
    if table.recall.isna().all():  # no ground truth: the Markdown says so, the figure too
        fig, ax = plt.subplots(figsize=(4, 1.5))
        ax.text(0.5, 0.5, "no target condition has ground truth", ha="center", va="center")
        ax.axis("off")
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return Path(path)
    thresholds = list(dict.fromkeys(zip(table.threshold_m, table.threshold_deg)))
    conditions = list(dict.fromkeys(table.condition))
    methods = list(dict.fromkeys(table.method))
    fig, axes = plt.subplots(1, len(thresholds), figsize=(1.2 + 1.4 * len(conditions) * len(thresholds), 3.6), squeeze=False)
    width = 0.8 / max(len(methods), 1)
    for ax, (t, r) in zip(axes[0], thresholds):
        at = table[(table.threshold_m == t) & (table.threshold_deg == r)]
        for i, m in enumerate(methods):
            sub = at[at.method == m].set_index("condition").reindex(conditions)
            ax.bar(np.arange(len(conditions)) + i * width, sub.recall.fillna(0), width, yerr=sub.recall_std.fillna(0),
                   capsize=2, label=m)
        ax.set_xticks(np.arange(len(conditions)) + width * (len(methods) - 1) / 2, conditions)
        ax.set_ylim(0, 100)
        ax.set_title(f"{t:g} m, {r:g}°")
        ax.set_ylabel("recall (%)")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
