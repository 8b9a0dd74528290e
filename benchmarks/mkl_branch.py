"""How much MKL's code path moves the matcher: the one library whose cap is not honoured
everywhere (MKL applies MKL_CBWR's instruction-set branches on Intel CPUs only; on AMD it
reports CNR:AUTO and picks its own path). On this machine the query matcher runs under
each MKL branch it honours (its own choice under the cap, COMPATIBLE: SSE2-level code, the
same on every x86-64 CPU) on the same pairs; the mutual nearest neighbours that differ
bound what another machine's MKL path can change there.

    python benchmarks/mkl_branch.py --features results/demo/features/pretrained-queries.h5 \\
        --db results/demo/features/xfeat-db.h5 --pairs results/demo/pairs/queries.txt [--num-pairs 300]

Writes benchmarks/mkl_branch.md.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
BRANCHES = ("AVX2", "COMPATIBLE")  # the cap's setting (CNR:AUTO on AMD), and the one every CPU honours

_RUN = """
import sys, json
from adaptloc.reproducibility import apply
from adaptloc.io.pairs import read_pairs
from adaptloc.matching import match_features
features, db, pairs, n, out = sys.argv[1:6]
chosen = [p for p in read_pairs(pairs)][: int(n)]
match_features(features, chosen, out, features_path1=db)
print(json.dumps(len(chosen)))
"""


def run(branch: str, features: Path, db: Path, pairs: Path, n: int, out: Path) -> None:
    env = os.environ | {"ADAPTLOC_CPU_ISA": "avx2", "MKL_CBWR": branch, "MKL_VERBOSE": "0"}
    from adaptloc.reproducibility import DEFAULT_THREADS, environment

    env |= {k: v for k, v in environment("avx2").items() if k != "MKL_CBWR"} | DEFAULT_THREADS
    r = subprocess.run([sys.executable, "-c", _RUN, str(features), str(db), str(pairs), str(n), str(out)], env=env,
                       capture_output=True, text=True)
    if r.returncode:
        sys.exit(f"MKL_CBWR={branch} failed:\n{r.stderr[-3000:]}")


def compare(a: Path, b: Path) -> dict:
    import h5py
    import numpy as np

    pairs = differing_pairs = matches = differing = 0
    with h5py.File(a) as fa, h5py.File(b) as fb:
        def visit(name, obj):
            nonlocal pairs, differing_pairs, matches, differing
            if isinstance(obj, h5py.Dataset) and name.endswith("matches0"):
                x, y = obj[()], fb[name][()]
                pairs += 1
                matches += int((x >= 0).sum())
                d = int(((x != y) & ((x >= 0) | (y >= 0))).sum())
                differing += d
                differing_pairs += d > 0
        fa.visititems(visit)
    return dict(pairs=pairs, differing_pairs=differing_pairs, matches=matches, differing=differing)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--features", type=Path, required=True)
    ap.add_argument("--db", type=Path, required=True)
    ap.add_argument("--pairs", type=Path, required=True)
    ap.add_argument("--num-pairs", type=int, default=300)
    args = ap.parse_args()
    from adaptloc.reproducibility import _cpu_field

    with tempfile.TemporaryDirectory() as tmp:
        outs = {b: Path(tmp) / f"{b}.h5" for b in BRANCHES}
        for b, out in outs.items():
            run(b, args.features, args.db, args.pairs, args.num_pairs, out)
        found = compare(outs["AVX2"], outs["COMPATIBLE"])
    cpu = _cpu_field("model name") or "unknown CPU"
    text = "\n".join([
        "# MKL's code path and the matcher", "",
        f"`python benchmarks/mkl_branch.py` on {cpu} ({_cpu_field('vendor_id')}): the query matcher (mutual nearest "
        f"neighbours, torch's matrix products in MKL) on the first {found['pairs']} pairs of `{args.pairs}`, under "
        "`MKL_CBWR=AVX2` (the cap; on an AMD CPU MKL reports `CNR:AUTO` and picks its own path) and `MKL_CBWR=COMPATIBLE` "
        "(SSE2-level code, the same on every x86-64 CPU).", "",
        "| pairs | pairs with any other match | mutual matches | matches that differ |",
        "| ---: | ---: | ---: | ---: |",
        f"| {found['pairs']} | {found['differing_pairs']} | {found['matches']} | {found['differing']} |", "",
        json.dumps(found), "",
    ])
    (HERE / "mkl_branch.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
