"""Paired comparison of two methods over the same queries.

Recall differences of a few points on a few hundred queries are within what chance and
float rounding move (docs/results.md), so every comparison is made query by query: at each
threshold a query is *gained* (right with the method, wrong with the baseline) or *lost*
(the reverse). Reported per threshold:

- gained, lost: the queries whose correctness, averaged over the training seeds, is
  higher (lower) with the method: the units of the sign test (with one seed, the
  discordant queries);
- difference: recall(method) − recall(baseline) in points, over every (query, seed) pair;
- ci_low, ci_high: a paired bootstrap 95 % interval of that difference that resamples
  both sources of chance: the queries with replacement (a query keeps its seeds: seeds of
  one query are not independent draws) and, with several seeds, the training seeds with
  replacement (so the interval is not conditional on the networks trained);
- p_value: an exact two-sided sign test on the gained against the lost queries (with one
  seed, McNemar's exact test).

A difference whose interval holds 0 is not told apart from no difference.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

# Bootstrap resamples: the interval's end points move by ~0.1 point between seeds at 10,000.
BOOTSTRAP_SAMPLES = 10_000
BOOTSTRAP_SEED = 0

COMPARISON_COLUMNS = ["method", "baseline", "condition", "threshold_m", "threshold_deg", "n_queries", "n_seeds",
                      "recall", "recall_baseline", "difference", "ci_low", "ci_high", "gained", "lost", "p_value"]


@dataclass(frozen=True)
class Paired:
    recall: float
    recall_baseline: float
    difference: float
    ci_low: float
    ci_high: float
    gained: int
    lost: int
    p_value: float


def sign_test(wins: int, losses: int) -> float:
    """Exact two-sided binomial test of `wins` against `losses` at p = 1/2 (ties dropped)."""
    from scipy.stats import binomtest

    n = wins + losses
    return 1.0 if n == 0 else float(binomtest(wins, n, 0.5).pvalue)


def paired(correct: np.ndarray, correct_baseline: np.ndarray, samples: int = BOOTSTRAP_SAMPLES,
           seed: int = BOOTSTRAP_SEED) -> Paired:
    """Compare boolean correctness arrays of shape (queries,) or (queries, seeds), paired by
    row (the same query) and column (the same training seed)."""
    a = np.asarray(correct, bool).reshape(len(correct), -1)
    b = np.asarray(correct_baseline, bool).reshape(len(correct_baseline), -1)
    if a.shape != b.shape:
        raise ValueError(f"paired arrays differ in shape: {a.shape} vs {b.shape}")
    if not a.size:
        return Paired(*[float("nan")] * 5, 0, 0, float("nan"))
    diff = a.astype(float) - b.astype(float)  # (queries, seeds)
    per_query = diff.mean(1)  # each query's difference, averaged over its seeds
    boot = 100.0 * _two_level_bootstrap(diff, samples, seed)
    low, high = np.percentile(boot, [2.5, 97.5])
    gained, lost = int((per_query > 0).sum()), int((per_query < 0).sum())
    # The mean of the per-query means, from integer counts: no rounding residue (a tie prints +0.0, not -0.0).
    difference = 100.0 * float(a.sum() - b.sum()) / a.size
    return Paired(recall=100.0 * a.mean(), recall_baseline=100.0 * b.mean(), difference=difference,
                  ci_low=float(low), ci_high=float(high), gained=gained, lost=lost, p_value=sign_test(gained, lost))


def _two_level_bootstrap(diff: np.ndarray, samples: int, seed: int) -> np.ndarray:
    """Mean differences of `samples` resamples of a (queries, seeds) array: queries drawn
    with replacement and, independently, seeds drawn with replacement (one seed: queries
    only). Each resample's mean is Σ_q Σ_s c_s D[q_i, s] over the drawn queries, with c_s
    the drawn seed counts: computed from per-query sums weighted by the seed draws."""
    n_queries, n_seeds = diff.shape
    rng = np.random.default_rng(seed)
    queries = rng.integers(0, n_queries, size=(samples, n_queries))
    if n_seeds == 1:
        return diff[:, 0][queries].mean(1)
    seeds = rng.integers(0, n_seeds, size=(samples, n_seeds))
    weights = np.stack([np.bincount(s, minlength=n_seeds) for s in seeds]) / n_seeds  # (samples, seeds)
    per_query = diff @ weights.T  # (queries, samples): each query's mean over the drawn seeds
    return np.take_along_axis(per_query.T, queries, axis=1).mean(1)


def correctness(errors: pd.DataFrame, threshold_m: float, threshold_deg: float) -> pd.Series:
    """Per query (indexed by condition and name): within both thresholds of its true pose."""
    ok = (errors.position_error_m <= threshold_m) & (errors.rotation_error_deg <= threshold_deg)
    return pd.Series(ok.to_numpy(), index=pd.MultiIndex.from_frame(errors[["condition", "name"]]))


def compare(runs: dict[str, list[pd.DataFrame]], pairs: list[tuple[str, str]],
            thresholds: list[tuple[float, float]]) -> pd.DataFrame:
    """Paired rows for each (method, baseline) in `pairs`, condition and threshold.

    runs: method -> its per-query errors (errors.csv), one frame per training seed in seed
          order; a method trained once (or untrained) may have one frame, paired with each
          seed of the other.
    Conditions without ground truth (NaN errors) give no row.
    """
    rows = []
    for method, baseline in pairs:
        ours, theirs = runs[method], runs[baseline]
        n_seeds = max(len(ours), len(theirs))
        for condition in dict.fromkeys(ours[0].condition):
            frames = [f[f.condition == condition] for f in ours]
            if frames[0].position_error_m.isna().all():
                continue
            names = frames[0].name.tolist()
            base = [f[f.condition == condition] for f in theirs]
            for t, r in thresholds:
                a = _stack([correctness(f, t, r) for f in frames], condition, names, method, n_seeds)
                b = _stack([correctness(f, t, r) for f in base], condition, names, baseline, n_seeds)
                rows.append(dict(method=method, baseline=baseline, condition=condition, threshold_m=t, threshold_deg=r,
                                 n_queries=len(names), n_seeds=n_seeds, **asdict(paired(a, b))))
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


def _stack(columns: list[pd.Series], condition: str, names: list[str], method: str, n_seeds: int) -> np.ndarray:
    """(queries, seeds) correctness in `names` order; one column is repeated for every seed."""
    index = pd.MultiIndex.from_tuples([(condition, n) for n in names])
    out = []
    for c in columns:
        missing = index.difference(c.index)
        if len(missing):
            raise ValueError(f"{method}: no error row for {len(missing)} of the compared queries, e.g. {missing[0][1]}; "
                             "the methods were not evaluated on the same queries")
        out.append(c.reindex(index).to_numpy())
    if len(out) == 1:
        out = out * n_seeds
    if len(out) != n_seeds:
        raise ValueError(f"{method}: {len(out)} seeds cannot be paired with {n_seeds}")
    return np.stack(out, 1)


def default_pairs(methods: list[str], baseline: str = "pretrained") -> list[tuple[str, str]]:
    """Each method against the starting network, and `ours` against `finetune` (the
    question of the four losses over the correspondence loss alone)."""
    out = [(m, baseline) for m in methods if m != baseline and baseline in methods]
    if "ours" in methods and "finetune" in methods:
        out.append(("ours", "finetune"))
    return out


def describe(row) -> str:
    """'+3.0 [−0.5, +6.5] (9 gained, 3 lost, p = 0.15)' for one comparison row."""
    if pd.isna(row.difference):
        return "–"
    return (f"{row.difference:+.1f} [{row.ci_low:+.1f}, {row.ci_high:+.1f}] "
            f"({row.gained} gained, {row.lost} lost, p = {row.p_value:.2g})")


def comparison_markdown(table: pd.DataFrame) -> str:
    """One row per (method, baseline, condition), a column per threshold: the difference in
    points, its 95 % interval, the queries gained and lost, the sign test's p."""
    if table.empty:
        return "No paired comparison (no condition has ground truth).\n"
    thresholds = list(dict.fromkeys(zip(table.threshold_m, table.threshold_deg)))
    n_seeds = int(table.n_seeds.max())
    seeds = (f" over {n_seeds} training seeds (the interval resamples queries and seeds; a query is gained or lost by "
             "its mean over the seeds)") if n_seeds > 1 else ""
    lines = [f"Paired differences in recall (points) over the same queries{seeds}: difference [paired bootstrap 95 % "
             "interval] (queries gained, lost; exact sign test). An interval that holds 0 is no difference.", "",
             "| method | baseline | condition (n) | " + " | ".join(f"{m:g} m, {d:g}°" for m, d in thresholds) + " |",
             "| --- | --- | --- |" + " --- |" * len(thresholds)]
    for (method, baseline, condition), group in table.groupby(["method", "baseline", "condition"], sort=False):
        cells = [describe(group[(group.threshold_m == m) & (group.threshold_deg == d)].iloc[0]) for m, d in thresholds]
        lines.append(f"| {method} | {baseline} | {condition} ({int(group.n_queries.iloc[0])}) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
