"""Experiment sweeps: the training seeds of the main table, other recipes beside it (the
paper's as published), the loss ablation (paper's Table 5) and the number of training
images (paper's Table 3).

Each sweep point is a method of its own (a name, loss weights and overrides), trained and
evaluated by the same stages as the main methods; a sweep's table gathers their recall
with the swept value as an extra column. Points that equal a main method (its own seed,
the split's full number of training images) reuse that method's results.
"""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from .evaluation import RECALL_COLUMNS
from .losses import LOSSES

SWEEPS = ("seeds", "recipes", "ablation", "shots")


def normalize_methods(methods: dict[str, dict]) -> dict[str, dict]:
    """Every method with a `losses` entry (the schema's default does not reach through $ref)."""
    return {name: {"losses": {}, **(c or {})} for name, c in methods.items()}


def trained(methods: dict[str, dict]) -> list[str]:
    return [m for m, c in methods.items() if c["losses"]]


def sweep_methods(methods: dict[str, dict], sweeps: dict) -> dict[str, dict]:
    """The methods the sweeps add, by name: '{m}-seed{s}' for every trained method and seed,
    the recipes and ablation entries, and '{shots_method}-shots{n}'."""
    methods = normalize_methods(methods)
    out = {}
    for m in trained(methods):
        for s in sweeps.get("seeds", []):
            out[f"{m}-seed{s}"] = {**methods[m], "seed": s}
    out |= normalize_methods(sweeps.get("recipes", {}))
    out |= normalize_methods(sweeps.get("ablation", {}))
    base = sweeps.get("shots_method")
    if sweeps.get("shots") and base not in methods:
        raise ValueError(f"sweeps.shots_method {base!r} is not a method in config.yaml (methods: {list(methods)})")
    for n in sweeps.get("shots", []):
        out[f"{base}-shots{n}"] = {**methods[base], "shots": n}
    clash = sorted(set(out) & set(methods))
    if clash:
        raise ValueError(f"sweep methods {clash} clash with methods of the same name in config.yaml; rename them")
    return out


def losses_label(method: dict) -> str:
    return "+".join(n for n in LOSSES if n in method["losses"]) or "none"  # not the config's key order


def sweep_points(sweep: str, methods: dict[str, dict], sweeps: dict, base_seed: int, n_train: int) -> list[tuple[str, dict]]:
    """(method whose recall.csv to read, the columns it adds) for each row group of a
    sweep's table. `base_seed`: the backbone's training seed; `n_train`: the split's."""
    methods = normalize_methods(methods)
    if sweep == "seeds":
        points = [(m, {"seed": None}) for m in methods if not methods[m]["losses"]]
        for m in trained(methods):
            own = methods[m].get("seed", base_seed)
            points += [(m if s == own else f"{m}-seed{s}", {"method": m, "seed": s}) for s in sweeps["seeds"]]
        return points
    if sweep == "recipes":
        return [(m, {}) for m in methods | normalize_methods(sweeps["recipes"])]
    if sweep == "ablation":
        everything = methods | normalize_methods(sweeps["ablation"])
        return [(m, {"losses": losses_label(c)}) for m, c in everything.items()]
    if sweep == "shots":
        base = sweeps["shots_method"]
        points = [(m, {"method": m, "shots": 0}) for m in methods if not methods[m]["losses"]]
        points += [(f"{base}-shots{n}", {"method": base, "shots": n}) for n in sorted(set(sweeps["shots"])) if n < n_train]
        return points + [(base, {"method": base, "shots": n_train})]
    raise ValueError(f"unknown sweep {sweep!r}; expected one of {SWEEPS}")


def sweep_table(points: list[tuple[Path, dict]]) -> pd.DataFrame:
    """The recall rows of each point's recall.csv, with the point's columns added (a
    column given as 'method' renames the method, e.g. 'ours-seed1' → 'ours')."""
    frames = []
    for path, columns in points:
        frames.append(pd.read_csv(path)[RECALL_COLUMNS].assign(**columns))
    extra = [k for k in dict.fromkeys(k for _, columns in points for k in columns) if k != "method"]
    df = pd.concat(frames, ignore_index=True)
    return df[["method", *extra, *RECALL_COLUMNS[1:]]]


def sweep_markdown(table: pd.DataFrame, key: list[str]) -> str:
    """One row per `key`, one column per condition; cells 'a / b / c' at the thresholds,
    as mean ± standard deviation (n) where several rows share a key (e.g. seeds)."""
    conditions = list(dict.fromkeys(table.condition))
    thresholds = list(dict.fromkeys(zip(table.threshold_m, table.threshold_deg)))
    head = " / ".join(f"{m:g} m, {d:g}°" for m, d in thresholds)

    def cell(sub):
        parts = []
        for t in thresholds:
            r = sub[(sub.threshold_m == t[0]) & (sub.threshold_deg == t[1])].recall.dropna()
            if r.empty:
                parts.append("–")
            elif len(r) == 1:
                parts.append(f"{r.iloc[0]:.1f}")
            else:
                parts.append(f"{r.mean():.1f} ± {r.std(ddof=1):.1f}")
        runs = len(sub) // len(thresholds)
        return " / ".join(parts) + (f" ({runs} runs)" if runs > 1 else "")

    n_queries = {c: int(table[table.condition == c].n_queries.iloc[0]) for c in conditions}
    lines = [f"Recall (%) at {head}; mean ± std where a row has several runs.", "",
             "| " + " | ".join(key) + " | " + " | ".join(f"{c} (n = {n_queries[c]})" for c in conditions) + " |",
             "|" + " --- |" * (len(key) + len(conditions))]
    for values, group in table.groupby(key, sort=False):
        cells = [cell(group[group.condition == c]) for c in conditions]
        lines.append("| " + " | ".join(map(str, values)) + " | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


SWEEP_KEYS = {"seeds": ["method"], "recipes": ["method"], "ablation": ["method", "losses"], "shots": ["method", "shots"]}


def shot_subset(train_names: list[str], shots: int, seed: int) -> list[str]:
    """The first `shots` of a seeded order of the training images: nested across numbers
    of shots (5 ⊂ 10 ⊂ 20), the same for every training seed, and keyed by name (an
    image's place does not depend on the others)."""
    from .splits import name_rank

    return sorted(train_names, key=lambda n: name_rank(n, "shots", seed))[:shots]
