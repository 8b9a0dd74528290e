"""Image pairs in hloc's text format: `name0 name1` per line."""
from __future__ import annotations

from pathlib import Path

from .files import atomic_write, token_lines


def write_pairs(pairs: list[tuple[str, str]], path: Path) -> Path:
    with atomic_write(path) as tmp:
        tmp.write_text("".join(f"{a} {b}\n" for a, b in pairs))
    return Path(path)


def read_pairs(path: Path, known: set[str] | None = None) -> list[tuple[str, str]]:
    """Read pairs; with `known`, names not in it are an error that lists them."""
    pairs = []
    for lineno, tokens in token_lines(path):
        if len(tokens) < 2:
            raise ValueError(f"{path}:{lineno}: expected 'name0 name1', got {' '.join(tokens)!r}")
        pairs.append((tokens[0], tokens[1]))
    if known is not None:
        unknown = sorted({n for p in pairs for n in p} - known)
        if unknown:
            raise ValueError(f"{path}: {len(unknown)} unknown image names: {', '.join(unknown[:5])}")
    return pairs
