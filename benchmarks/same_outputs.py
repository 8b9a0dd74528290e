"""Are two results folders the same run? For a refactoring that must not change outputs.

Compares every file of A with the file of the same path in B: byte for byte; HDF5 files
also dataset by dataset and attribute by attribute, so that a file whose data are equal
but whose provenance attributes differ (a new attribute, a renamed path) is told apart from
one whose data changed. model.pt files are compared tensor by tensor. Wall-clock timings
(the localization log's `seconds`, the training log's `wall_time_s`) and the manifests'
file timestamps (`mtime_ns`: a dataset generated or copied again) are not data; logs,
Snakemake's own files and figures (PNG metadata) are skipped. A dataset folder compares
too (its images byte for byte).

    python benchmarks/same_outputs.py results/demo /elsewhere/results/demo
"""
import argparse
import sys
from pathlib import Path

import h5py
import numpy as np

SKIP_SUFFIXES = (".log", ".png")
SKIP_PARTS = ("logs", ".snakemake")
SKIP_NAMES = (".snakemake_timestamp",)
TIMINGS = ("seconds", "wall_time_s", "mtime_ns")


def h5_items(path: Path) -> tuple[dict, dict]:
    data, attrs = {}, {}
    with h5py.File(path, "r") as f:
        attrs["/"] = dict(f.attrs)
        def visit(name, obj):
            attrs[name] = dict(obj.attrs)
            if isinstance(obj, h5py.Dataset):
                data[name] = obj[()]
        f.visititems(visit)
    return data, attrs


def same_value(a, b) -> bool:
    try:
        return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=np.asarray(a).dtype.kind == "f")
    except TypeError:
        return bool(np.all(np.asarray(a) == np.asarray(b)))


def compare_h5(a: Path, b: Path) -> tuple[list[str], list[str]]:
    """(data differences, attribute differences, whether wall-clock timings differ)."""
    (da, aa), (db, ab) = h5_items(a), h5_items(b)
    data = [f"{k}: only in one" for k in set(da) ^ set(db)]
    changed = [k for k in set(da) & set(db) if not same_value(da[k], db[k])]
    data += [k for k in changed if k.split("/")[-1] not in TIMINGS]
    timings = any(k.split("/")[-1] in TIMINGS for k in changed)
    attrs = []
    for k in set(aa) | set(ab):
        x, y = aa.get(k, {}), ab.get(k, {})
        attrs += [f"{k}@{n}" for n in set(x) | set(y) if n not in x or n not in y or not same_value(x[n], y[n])]
    return sorted(data), sorted(attrs), timings


def compare_model(a: Path, b: Path) -> list[str]:
    import torch

    x, y = torch.load(a, weights_only=True), torch.load(b, weights_only=True)
    sa, sb = x.pop("state_dict"), y.pop("state_dict")
    tensors = [k for k in set(sa) | set(sb) if k not in sa or k not in sb or not torch.equal(sa[k], sb[k])]
    return tensors, sorted(k for k in set(x) | set(y) if x.get(k) != y.get(k))


def compare_csv_without_timings(a: Path, b: Path) -> bool:
    import pandas as pd

    x, y = pd.read_csv(a), pd.read_csv(b)
    drop = [c for c in TIMINGS if c in x.columns]
    return x.drop(columns=drop).equals(y.drop(columns=[c for c in TIMINGS if c in y.columns]))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    args = ap.parse_args()
    files = sorted(p.relative_to(args.a) for p in args.a.rglob("*") if p.is_file()
                   and p.suffix not in SKIP_SUFFIXES and p.name not in SKIP_NAMES
                   and not set(p.relative_to(args.a).parts) & set(SKIP_PARTS))
    identical, provenance, different, missing = [], [], [], []
    for rel in files:
        a, b = args.a / rel, args.b / rel
        if not b.exists():
            missing.append(str(rel))
        elif a.read_bytes() == b.read_bytes():
            identical.append(str(rel))
        elif a.suffix == ".h5":
            data, attrs, timings = compare_h5(a, b)
            why = ", ".join(data or attrs)[:300] or ("the same but for timings" if timings else "same data and attributes (layout: attribute order)")
            (different if data else provenance).append(f"{rel}: {why}")
        elif a.name == "model.pt":
            tensors, meta = compare_model(a, b)
            why = ", ".join(tensors) or (f"same weights; metadata differs in {meta}" if meta else "same weights and metadata")
            (different if tensors else provenance).append(f"{rel}: {why}")
        elif a.suffix == ".csv" and compare_csv_without_timings(a, b):
            provenance.append(f"{rel}: the same but for wall-clock timings or file timestamps")
        else:
            different.append(str(rel))
    print(f"{len(files)} files: {len(identical)} byte-identical, {len(provenance)} equal data with other provenance, "
          f"{len(different)} different, {len(missing)} missing in {args.b}")
    for title, rows in (("equal data, other provenance", provenance), ("DIFFERENT", different), ("missing", missing)):
        if rows:
            print(f"\n{title}:")
            print("\n".join(f"  {r}" for r in rows))
    sys.exit(1 if different or missing else 0)


if __name__ == "__main__":
    main()
