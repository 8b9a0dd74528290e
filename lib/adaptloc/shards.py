"""Stages split into shards that a cluster runs as separate jobs, and gathered again.

A shard is named `{i}-of-{n}` (1-based) and takes the i-th of n contiguous chunks of the
stage's items (images to extract, pairs to match, queries to localize), so the chunks in
order are the unsharded list. Each shard file holds, as the root attribute `shard_items`,
its items in the order it wrote them; the gather writes every item again, through the same
writer and in the same order as the unsharded stage, with the unsharded root attributes:
sharded and unsharded outputs are the same bytes.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import h5py
import numpy as np

from . import logger
from .io.h5 import atomic_h5, open_h5, read_features, write_features, write_matches

SHARD = re.compile(r"^(?P<i>\d+)-of-(?P<n>\d+)$")
ITEMS_ATTR = "shard_items"


def shard_names(n: int) -> list[str]:
    return [f"{i}-of-{n}" for i in range(1, n + 1)]


def parse_shard(shard: str | None) -> tuple[int, int] | None:
    """'2-of-4' -> (2, 4); None -> None (unsharded)."""
    if shard is None:
        return None
    m = SHARD.match(shard)
    if not m or not 1 <= int(m["i"]) <= int(m["n"]):
        raise ValueError(f"shard {shard!r}: expected 'i-of-n' with 1 <= i <= n")
    return int(m["i"]), int(m["n"])


def chunk(items: list, shard: str | None) -> list:
    """The shard's contiguous chunk of `items` (all of them when unsharded)."""
    parsed = parse_shard(shard)
    if parsed is None:
        return list(items)
    i, n = parsed
    return list(items[(i - 1) * len(items) // n : i * len(items) // n])


def shard_attrs(shard: str | None, items: list) -> dict:
    """Root attributes a shard file carries beside the stage's own (none when unsharded)."""
    return {} if shard is None else {ITEMS_ATTR: [list(x) if isinstance(x, tuple) else x for x in items]}


def _stage_attrs(f: h5py.File) -> dict:
    """A shard's root attributes without the shard's own (set_attrs writes the version again)."""
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items() if k not in (ITEMS_ATTR, "adaptloc_version")}


def _items(f: h5py.File, path: Path) -> list:
    if ITEMS_ATTR not in f.attrs:
        raise ValueError(f"{path}: not a shard file (no {ITEMS_ATTR!r} attribute); delete it, it will be rebuilt")
    return json.loads(f.attrs[ITEMS_ATTR])


def gather_features(parts: list[Path], output: Path) -> Path:
    """Feature shards into one features file."""
    with open_h5(parts[0]) as f:
        attrs = _stage_attrs(f)
    total = 0
    for p in parts:
        with open_h5(p) as f:
            total += len(_items(f, p))
    with atomic_h5(output, attrs | {"num_images": total}) as out:
        for p in parts:
            with open_h5(p) as f:
                for name in _items(f, p):
                    write_features(out, name, read_features(f, name))
    logger.info("%d feature shards, %d images -> %s", len(parts), total, output)
    return Path(output)


def gather_matches(parts: list[Path], output: Path) -> Path:
    """Match shards into one matches file."""
    from .io.h5 import pair_key

    with open_h5(parts[0]) as f:
        attrs = _stage_attrs(f)
    n = 0
    with atomic_h5(output, attrs) as out:
        for p in parts:
            with open_h5(p) as f:
                for name0, name1 in _items(f, p):
                    g = f[pair_key(name0, name1)]
                    write_matches(out, name0, name1, g["matches0"][()], g["matching_scores0"][()])
                    n += 1
    logger.info("%d match shards, %d pairs -> %s", len(parts), n, output)
    return Path(output)


def gather_localization(parts: list[tuple[Path, Path]], poses: Path, log: Path) -> Path:
    """(poses, log) shards into one submission file and one localization log."""
    from .io.files import atomic_write
    from .localization import QUERY_RECORD, write_query_record

    with atomic_write(poses) as tmp:
        tmp.write_bytes(b"".join(Path(p).read_bytes() for p, _ in parts))
    with open_h5(parts[0][1]) as f:
        attrs = _stage_attrs(f)
    n = 0
    with atomic_h5(log, attrs) as out:
        for _, path in parts:
            with open_h5(path) as f:
                for name in _items(f, path):
                    write_query_record(out, name, {k: f[name][k][()] for k in QUERY_RECORD})
                    n += 1
    logger.info("%d localization shards, %d queries -> %s, %s", len(parts), n, poses, log)
    return Path(poses)
